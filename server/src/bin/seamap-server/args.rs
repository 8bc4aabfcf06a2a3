//! `seamap-server`'s flags and `SEAMAP_*` variables: each names the configuration key it
//! overrides; the keys, with their defaults, are listed after `--help` ([`CONFIG_KEYS`]).

use std::net::SocketAddr;
use std::path::PathBuf;

use clap::Parser;
use seamap_segmentation::ExecutionProvider;
use seamap_server::api::zenoh::ZenohMode;
use seamap_server::storage::FsyncPolicy;

use crate::config::CONFIG_KEYS;

/// seamap-server: opti-acoustic mapping for underwater vehicles, over gRPC, Zenoh and HTTP.
///
/// Settings come from the TOML file given with --config (see deploy/config/seamap.toml),
/// then from SEAMAP_* environment variables, then from these flags.
#[derive(Debug, Parser)]
#[command(version, about, long_about, after_long_help = CONFIG_KEYS)]
pub struct Args {
    /// TOML configuration file.
    #[arg(long, env = "SEAMAP_CONFIG", value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// gRPC address to listen on (grpc.listen).
    #[arg(long, env = "SEAMAP_GRPC_LISTEN", value_name = "ADDR")]
    pub grpc_listen: Option<SocketAddr>,
    /// Do not serve gRPC.
    #[arg(long, env = "SEAMAP_NO_GRPC")]
    pub no_grpc: bool,
    /// HTTP address to listen on: health, metrics, JSON API (http.listen).
    #[arg(long, env = "SEAMAP_HTTP_LISTEN", value_name = "ADDR")]
    pub http_listen: Option<SocketAddr>,
    /// Do not serve HTTP.
    #[arg(long, env = "SEAMAP_NO_HTTP")]
    pub no_http: bool,
    /// Serve Foxglove's WebSocket protocol on this address, e.g. 127.0.0.1:8765 (off by
    /// default; foxglove.listen).
    #[arg(long, env = "SEAMAP_FOXGLOVE", value_name = "ADDR")]
    pub foxglove: Option<SocketAddr>,
    /// Zenoh mode: peer (embedded) or client (through a router; zenoh.mode).
    #[arg(long, env = "SEAMAP_ZENOH_MODE", value_name = "MODE", value_parser = by_name::<ZenohMode>)]
    pub zenoh_mode: Option<ZenohMode>,
    /// Zenoh endpoints to connect to, e.g. tcp/router:7447 (repeat, or comma-separated).
    #[arg(
        long,
        env = "SEAMAP_ZENOH_CONNECT",
        value_name = "ENDPOINT",
        value_delimiter = ','
    )]
    pub zenoh_connect: Vec<String>,
    /// Zenoh endpoints to listen on, e.g. tcp/0.0.0.0:7447 (repeat, or comma-separated).
    #[arg(
        long,
        env = "SEAMAP_ZENOH_LISTEN",
        value_name = "ENDPOINT",
        value_delimiter = ','
    )]
    pub zenoh_listen: Vec<String>,
    /// A Zenoh configuration file (JSON5), for router deployments; the flags above apply on top.
    #[arg(long, env = "SEAMAP_ZENOH_CONFIG", value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Do not serve Zenoh.
    #[arg(long, env = "SEAMAP_NO_ZENOH")]
    pub no_zenoh: bool,
    /// Zenoh's user:password dictionary (zenoh.auth.users_file), e.g. a mounted secret:
    /// every Zenoh peer then logs in.
    #[arg(long, env = "SEAMAP_ZENOH_USERS_FILE", value_name = "FILE")]
    pub zenoh_users_file: Option<PathBuf>,
    /// Items a vehicle's queue holds before its senders are slowed (ingest.vehicle_queue).
    #[arg(long, env = "SEAMAP_VEHICLE_QUEUE", value_name = "N")]
    pub vehicle_queue: Option<usize>,
    /// Frame batches fused at once across sessions; 0 is one per core
    /// (ingest.fusion_workers).
    #[arg(long, env = "SEAMAP_FUSION_WORKERS", value_name = "N")]
    pub fusion_workers: Option<usize>,
    /// Largest ingest item accepted, bytes (ingest.max_item_bytes).
    #[arg(long, env = "SEAMAP_MAX_ITEM_BYTES", value_name = "BYTES")]
    pub max_item_bytes: Option<usize>,
    /// The ONNX Runtime library for server-side segmentation, libonnxruntime.so.<version>
    /// (onnx.runtime_library; without it, ORT_DYLIB_PATH).
    #[arg(long, env = "SEAMAP_ONNX_RUNTIME", value_name = "FILE")]
    pub onnx_runtime: Option<PathBuf>,
    /// Execution provider for segmentation models: cpu, cuda or tensorrt
    /// (onnx.execution_provider).
    #[arg(long, env = "SEAMAP_ONNX_PROVIDER", value_name = "PROVIDER", value_parser = by_name::<ExecutionProvider>)]
    pub onnx_provider: Option<ExecutionProvider>,
    /// Log filter, e.g. info or seamap=debug (log).
    #[arg(long, env = "SEAMAP_LOG", value_name = "FILTER")]
    pub log: Option<String>,
    /// Seconds a stopping server (SIGTERM, SIGINT) waits for open calls (shutdown_grace_s).
    #[arg(long, env = "SEAMAP_SHUTDOWN_GRACE", value_name = "SECONDS")]
    pub shutdown_grace: Option<f64>,
    /// Where sessions are kept so that they survive restarts (created on first start,
    /// held by one server at a time; storage.data_dir).
    #[arg(
        long,
        env = "SEAMAP_DATA_DIR",
        value_name = "DIR",
        conflicts_with = "ephemeral"
    )]
    pub data_dir: Option<PathBuf>,
    /// Keep sessions in memory only: a restart loses them (what --demo implies).
    #[arg(long, env = "SEAMAP_EPHEMERAL")]
    pub ephemeral: bool,
    /// When an accepted item counts as durable: always (after fsync), interval, none
    /// (storage.fsync).
    #[arg(long, env = "SEAMAP_FSYNC", value_name = "POLICY", value_parser = by_name::<FsyncPolicy>)]
    pub fsync: Option<FsyncPolicy>,
    /// Also run a simulated vehicle that streams a scene through the gRPC ingest path
    /// (in memory, unless --data-dir is given).
    #[arg(long)]
    pub demo: bool,
    /// The scene the demo vehicle streams.
    #[arg(long, default_value = "tank_single_disk", value_name = "SCENE")]
    pub demo_scene: String,
    /// Print the effective configuration as TOML and exit.
    #[arg(long)]
    pub print_config: bool,
    /// Check the configuration and exit.
    #[arg(long)]
    pub check_config: bool,
    /// Serve without authentication on any address (auth.mode = "none"): anyone who can
    /// reach a port may do anything. Without it, a server with no tokens listens on
    /// loopback addresses only.
    #[arg(long, env = "SEAMAP_INSECURE")]
    pub insecure: bool,
    /// Serve gRPC and HTTP over TLS with this certificate chain (PEM, leaf first;
    /// tls.cert_file); re-read on SIGHUP.
    #[arg(long, env = "SEAMAP_TLS_CERT", value_name = "FILE", requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// The certificate's private key (PEM; tls.key_file).
    #[arg(long, env = "SEAMAP_TLS_KEY", value_name = "FILE", requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// CA certificates (PEM) whose client certificates identify callers by their subject
    /// CN in auth.clients (mTLS; tls.client_ca_file).
    #[arg(long, env = "SEAMAP_TLS_CLIENT_CA", value_name = "FILE")]
    pub tls_client_ca: Option<PathBuf>,
    /// A file of `[[tokens]]` entries (auth.tokens_file), e.g. a mounted secret.
    #[arg(long, env = "SEAMAP_AUTH_TOKENS_FILE", value_name = "FILE")]
    pub auth_tokens_file: Option<PathBuf>,
    /// A subcommand instead of serving.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// What `seamap-server` does other than serve.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// API tokens.
    #[command(subcommand)]
    Token(TokenCommand),
}

/// `seamap-server token …`.
#[derive(Debug, clap::Subcommand)]
pub enum TokenCommand {
    /// Print a new token once, and the `[[auth.tokens]]` entry (its digest) to add to the
    /// configuration; the server never holds the token itself.
    Create {
        /// Who holds it (shown in logs and refusals).
        #[arg(long)]
        name: String,
        /// `admin`, `ingest:<sessions>` or `read:<sessions>` (`*` matches any
        /// characters); repeat for several.
        #[arg(long = "scope", required = true)]
        scopes: Vec<String>,
    },
}

/// A value of a settings enum by the name the configuration file gives it
/// (`--fsync interval`, `--zenoh-mode client`, `--onnx-provider cuda`).
fn by_name<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, String> {
    use serde::de::IntoDeserializer;
    T::deserialize(IntoDeserializer::<serde::de::value::Error>::into_deserializer(
        text,
    ))
    .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_name_enum_values_as_the_file_does() {
        assert_eq!(by_name::<FsyncPolicy>("none"), Ok(FsyncPolicy::Never));
        assert_eq!(
            by_name::<ExecutionProvider>("tensorrt"),
            Ok(ExecutionProvider::TensorRt)
        );
        assert_eq!(by_name::<ZenohMode>("client"), Ok(ZenohMode::Client));
        assert!(
            by_name::<FsyncPolicy>("sometimes")
                .unwrap_err()
                .contains("sometimes")
        );
    }
}
