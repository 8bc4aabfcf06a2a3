apiVersion: apps/v1
kind: Deployment
metadata:
  name: seamap
  labels:
    app: seamap
spec:
  # One replica: a session's map lives in one server (replicas behind Zenoh routers come
  # with persistence).
  replicas: 1
  selector:
    matchLabels:
      app: seamap
  template:
    metadata:
      labels:
        app: seamap
    spec:
      # Longer than the server's shutdown_grace_s (20), so SIGTERM ends it, not SIGKILL.
      terminationGracePeriodSeconds: 30
      containers:
        - name: seamap
          image: seamap:latest
          args: ["--config", "/etc/seamap/seamap.toml"]
          env:
            - name: SEAMAP_LOG
              value: "info"
          ports:
            - name: grpc
              containerPort: 50051
            - name: http
              containerPort: 8080
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
          volumeMounts:
            - name: config
              mountPath: /etc/seamap
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: seamap-config
