# seamap-server and the seamap CLI. Build from the repository root:
#   docker build -f deploy/Dockerfile -t seamap .
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p seamap-server -p seamap-client

FROM debian:bookworm-slim
# A fixed uid, so that a Kubernetes fsGroup / runAsUser can name it.
RUN useradd --system --uid 10001 --create-home --home-dir /var/lib/seamap seamap
COPY --from=build /src/target/release/seamap-server /src/target/release/seamap /usr/local/bin/
COPY deploy/config/seamap.toml /etc/seamap/seamap.toml
COPY deploy/rigs /usr/share/seamap/rigs
USER seamap
# The data directory (storage.data_dir in seamap.toml): mount a volume here.
VOLUME /var/lib/seamap
# gRPC, HTTP (health, metrics, JSON API), Zenoh.
EXPOSE 50051 8080 7447
HEALTHCHECK CMD ["seamap-server", "--config", "/etc/seamap/seamap.toml", "--check-config"]
ENTRYPOINT ["seamap-server", "--config", "/etc/seamap/seamap.toml"]
