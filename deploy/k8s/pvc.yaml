# The server's data directory (docs/storage.md): sessions, logs and snapshots. Size it
# from docs/storage.md's figures for the data rate of your vehicles.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: seamap-data
  labels:
    app: seamap
spec:
  accessModes:
    - ReadWriteOnce
  resources:
    requests:
      storage: 50Gi
