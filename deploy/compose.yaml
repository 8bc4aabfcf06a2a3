# The server behind a Zenoh router. From the repository root:
#   docker compose -f deploy/compose.yaml up
# Vehicles publish to the router (tcp/<host>:7447) or stream over gRPC (<host>:50051).
services:
  zenoh-router:
    image: eclipse/zenoh:1.10.2
    restart: unless-stopped
    ports:
      - "7447:7447"

  seamap:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    restart: unless-stopped
    depends_on:
      - zenoh-router
    command: ["--config", "/etc/seamap/seamap-routed.toml", "--log", "info"]
    environment:
      SEAMAP_ZENOH_CONNECT: "tcp/zenoh-router:7447"
    # Longer than the server's shutdown_grace_s (20): docker's default of 10 s would
    # SIGKILL it mid-shutdown (safe, but the restart then replays the log).
    stop_grace_period: 30s
    volumes:
      - ./config/seamap-routed.toml:/etc/seamap/seamap-routed.toml:ro
      # auth.tokens_file: [[tokens]] entries from `seamap-server token create`
      # (docs/security.md); create deploy/secrets/tokens.toml before `up`.
      - ./secrets/tokens.toml:/etc/seamap/secrets/tokens.toml:ro
      # tls.cert_file and tls.key_file (docs/security.md).
      - ./secrets/tls.crt:/etc/seamap/tls/tls.crt:ro
      - ./secrets/tls.key:/etc/seamap/tls/tls.key:ro
      # The data directory (storage.data_dir): sessions survive a container's replacement.
      - seamap-data:/var/lib/seamap
    ports:
      - "50051:50051"
      - "8080:8080"

volumes:
  seamap-data:
