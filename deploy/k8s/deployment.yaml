apiVersion: apps/v1
kind: Deployment
metadata:
  name: seamap
  labels:
    app: seamap
spec:
  # One replica: a session's map lives in one server, whose data directory is a
  # ReadWriteOnce volume (replicas behind Zenoh routers come later).
  replicas: 1
  # The old pod lets go of the volume (and the data directory's lock) before the new one
  # starts.
  strategy:
    type: Recreate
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
      securityContext:
        # The image's seamap user; the volume is made writable for it.
        runAsUser: 10001
        fsGroup: 10001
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
              scheme: HTTPS
            periodSeconds: 5
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
              scheme: HTTPS
            periodSeconds: 10
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
          volumeMounts:
            - name: config
              mountPath: /etc/seamap
              readOnly: true
            # auth.tokens_file: the Secret's tokens.toml ([[tokens]] entries).
            - name: tokens
              mountPath: /etc/seamap/secrets
              readOnly: true
            # tls.cert_file and tls.key_file: the TLS Secret's tls.crt and tls.key.
            - name: tls
              mountPath: /etc/seamap/tls
              readOnly: true
            # storage.data_dir in the ConfigMap.
            - name: data
              mountPath: /var/lib/seamap
      volumes:
        - name: config
          configMap:
            name: seamap-config
        - name: tokens
          secret:
            secretName: seamap-tokens
        - name: tls
          secret:
            secretName: seamap-tls
        - name: data
          persistentVolumeClaim:
            claimName: seamap-data
