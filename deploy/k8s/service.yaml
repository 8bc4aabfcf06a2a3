apiVersion: v1
kind: Service
metadata:
  name: seamap
spec:
  selector:
    app: seamap
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
    - name: http
      port: 8080
      targetPort: http
