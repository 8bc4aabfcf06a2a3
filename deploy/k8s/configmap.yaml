apiVersion: v1
kind: ConfigMap
metadata:
  name: seamap-config
data:
  seamap.toml: |
    # As deploy/config/seamap-routed.toml, with the router's in-cluster name.
    log = "info"

    [grpc]
    enabled = true
    listen = "0.0.0.0:50051"

    [http]
    enabled = true
    listen = "0.0.0.0:8080"

    [zenoh]
    enabled = true
    mode = "client"
    connect = ["tcp/zenoh-router:7447"]
    listen = []
    multicast_scouting = false

    [auth]
    # The tokens file comes from the Secret seamap-tokens (deployment.yaml):
    #   kubectl create secret generic seamap-tokens --from-file=tokens.toml
    tokens_file = "/etc/seamap/secrets/tokens.toml"

    [tls]
    # From the kubernetes.io/tls Secret seamap-tls (deployment.yaml):
    #   kubectl create secret tls seamap-tls --cert=server.pem --key=server.key
    cert_file = "/etc/seamap/tls/tls.crt"
    key_file = "/etc/seamap/tls/tls.key"

    [ingest]
    vehicle_queue = 64
    map_queue = 16
    fusion_workers = 0
    max_item_bytes = 16777216
    max_sessions = 64
    max_vehicles = 16
    [storage]
    # Sessions, their vehicles and maps survive restarts here (see docs/storage.md).
    data_dir = "/var/lib/seamap"
    fsync = "always"          # always (nothing acknowledged is lost), interval or none
    commit_window_ms = 10     # one fsync covers the items of this window
    segment_bytes = 67108864  # log segment size
    snapshot_interval_s = 30
    snapshot_log_bytes = 268435456
