//! The server's settings: a TOML file (`--config`), then environment variables, then
//! flags, each overriding the one before. `seamap-server --print-config` shows the result.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use seamap_segmentation::{ExecutionProvider, OnnxSettings};
use seamap_server::api::connection_limits::ConnectionLimits;
use seamap_server::api::tls::TlsSettings;
use seamap_server::api::zenoh::{ZenohAccessSettings, ZenohSettings};
use seamap_server::auth::{AuthMode, AuthPolicy, AuthSettings};
use seamap_server::session::{ResourceLimits, ServiceSettings};
use seamap_server::storage::FsyncPolicy;
use seamap_server::storage::StorageSettings;
use serde::{Deserialize, Serialize};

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
    /// gRPC address to listen on [default 127.0.0.1:50051].
    #[arg(long, env = "SEAMAP_GRPC_LISTEN", value_name = "ADDR")]
    pub grpc_listen: Option<SocketAddr>,
    /// Do not serve gRPC.
    #[arg(long, env = "SEAMAP_NO_GRPC")]
    pub no_grpc: bool,
    /// HTTP address to listen on (health, metrics, JSON API) [default 127.0.0.1:8080].
    #[arg(long, env = "SEAMAP_HTTP_LISTEN", value_name = "ADDR")]
    pub http_listen: Option<SocketAddr>,
    /// Do not serve HTTP.
    #[arg(long, env = "SEAMAP_NO_HTTP")]
    pub no_http: bool,
    /// Serve Foxglove's WebSocket protocol on this address, e.g. 127.0.0.1:8765 (off by
    /// default; foxglove.listen).
    #[arg(long, env = "SEAMAP_FOXGLOVE", value_name = "ADDR")]
    pub foxglove: Option<SocketAddr>,
    /// Zenoh mode: peer (embedded, the default) or client (through a router).
    #[arg(long, env = "SEAMAP_ZENOH_MODE", value_name = "MODE")]
    pub zenoh_mode: Option<String>,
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
    /// Items a vehicle's queue holds before its senders are slowed [default 64].
    #[arg(long, env = "SEAMAP_VEHICLE_QUEUE", value_name = "N")]
    pub vehicle_queue: Option<usize>,
    /// Frame batches fused at once across sessions; 0 is one per core [default 0].
    #[arg(long, env = "SEAMAP_FUSION_WORKERS", value_name = "N")]
    pub fusion_workers: Option<usize>,
    /// Largest ingest item accepted, bytes [default 16777216].
    #[arg(long, env = "SEAMAP_MAX_ITEM_BYTES", value_name = "BYTES")]
    pub max_item_bytes: Option<usize>,
    /// The ONNX Runtime library for server-side segmentation (libonnxruntime.so.<version>)
    /// [default: ORT_DYLIB_PATH].
    #[arg(long, env = "SEAMAP_ONNX_RUNTIME", value_name = "FILE")]
    pub onnx_runtime: Option<PathBuf>,
    /// Execution provider for segmentation models: cpu, cuda or tensorrt [default cpu].
    #[arg(long, env = "SEAMAP_ONNX_PROVIDER", value_name = "PROVIDER")]
    pub onnx_provider: Option<String>,
    /// Log filter, e.g. info or seamap=debug [default info].
    #[arg(long, env = "SEAMAP_LOG", value_name = "FILTER")]
    pub log: Option<String>,
    /// Seconds a stopping server (SIGTERM, SIGINT) waits for open calls [default 20].
    #[arg(long, env = "SEAMAP_SHUTDOWN_GRACE", value_name = "SECONDS")]
    pub shutdown_grace: Option<f64>,
    /// Where sessions are kept so that they survive restarts (created on first start,
    /// held by one server at a time) [default ./seamap-data].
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
    /// [default always].
    #[arg(long, env = "SEAMAP_FSYNC", value_name = "POLICY")]
    pub fsync: Option<String>,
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

/// Every key of the configuration file, for `--help`.
const CONFIG_KEYS: &str = "\
Configuration file keys (defaults in brackets; `--print-config` prints the effective file):
  log                       log filter [info]
  auth.mode                 tokens or none [tokens if any token is listed; else none, loopback only]
  auth.tokens               [[auth.tokens]] name, sha3_256, scopes (`seamap-server token create`)
  auth.tokens_file          a file of [[tokens]] entries, read at start (a mounted secret) [none]
  auth.metrics_need_token   /metrics needs a read:* or admin token [false]
  tls.cert_file             gRPC and HTTP over TLS: certificate chain, PEM, re-read on SIGHUP [none]
  tls.key_file              its private key, PEM [none]
  tls.client_ca_file        CAs of client certificates (mTLS; callers by CN in auth.clients) [none]
  shutdown_grace_s          seconds a stopping server waits for open calls [20]
  storage.data_dir          where sessions are kept [./seamap-data]
  storage.ephemeral         keep sessions in memory only [false]
  storage.fsync             always, interval or none [always]
  storage.fsync_interval_ms flush period of policy interval [1000]
  storage.commit_window_ms  how long one fsync waits for more items [10]
  storage.segment_bytes     log segment size [67108864]
  storage.snapshot_interval_s  snapshot when the last is this old and items came [30]
  storage.snapshot_log_bytes   … or when this many log bytes came [268435456]
  grpc.enabled              serve gRPC [true]
  grpc.listen               gRPC address [127.0.0.1:50051]
  http.enabled              serve HTTP [true]
  http.listen               HTTP address [127.0.0.1:8080]
  foxglove.enabled          serve Foxglove's WebSocket protocol [false]
  foxglove.listen           its address [127.0.0.1:8765]
  zenoh.enabled             serve Zenoh [true]
  zenoh.mode                peer or client [peer]
  zenoh.connect             endpoints to connect to [[]]
  zenoh.listen              endpoints to listen on [[]]
  zenoh.config_file         a Zenoh configuration file (JSON5) applied first [none]
  zenoh.multicast_scouting  find peers on the LAN by multicast [false]
  zenoh.auth.users_file     Zenoh's user:password dictionary; every peer logs in [none]
  zenoh.auth.users          [[zenoh.auth.users]] name, scopes, ros2_domains (Zenoh's access control) [[]]
  ingest.vehicle_queue      items a vehicle's queue holds before senders wait [64]
  ingest.map_queue          keyframes a session's map writer holds [16]
  ingest.fusion_workers     frame batches fused at once; 0 is one per core [0]
  ingest.max_item_bytes     largest ingest item, bytes [16777216]
  ingest.max_sessions       sessions at most [64]
  ingest.max_vehicles       vehicles per session at most [16]
  limits.max_camera_pixels  pixels of a rig's camera (8 bytes each of ray table) [8294400]
  limits.sync_max_items     messages per synchroniser stream of a vehicle [64]
  limits.sync_max_bytes     bytes a vehicle's synchroniser holds [268435456]
  limits.max_watchers       watchers of the server [256]
  limits.max_watchers_per_session  watchers of one session [32]
  limits.watch_backlog_bytes  bytes of deltas a watcher may leave unread [8388608]
  limits.max_map_bytes      voxel storage per session map [2147483648]
  limits.http_max_body_bytes  largest HTTP request body [2097152]
  limits.max_header_bytes   largest request header block [16384]
  limits.max_streams_per_connection  gRPC calls at once per connection [128]
  limits.header_read_timeout_s  seconds to send request headers / the preface [10]
  limits.idle_timeout_s     seconds an HTTP/2 keep-alive ping may go unanswered [60]
  planner.max_distance_m    how far clearance is known, metres (at most 126 voxels) [2]
  onnx.runtime_library      libonnxruntime.so.<version> for segmentation [ORT_DYLIB_PATH]
  onnx.execution_provider   cpu, cuda or tensorrt [cpu]
  onnx.intra_op_threads     threads inside one model call [1]
  onnx.workers              frames a session segments at once (model instances) [1]
  onnx.queue                frames waiting for segmentation per session [2]";

/// Everything the server is configured with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServerConfig {
    /// Log filter.
    pub log: String,
    /// Seconds a stopping server waits for its transports' open calls.
    pub shutdown_grace_s: f64,
    /// gRPC.
    pub grpc: Listener,
    /// HTTP.
    pub http: Listener,
    /// Foxglove's WebSocket protocol.
    pub foxglove: Listener,
    /// Zenoh.
    pub zenoh: ZenohConfig,
    /// Ingest limits.
    pub ingest: IngestConfig,
    /// What one client can make the server hold.
    pub limits: LimitsConfig,
    /// Server-side segmentation.
    pub onnx: OnnxConfig,
    /// What planners ask.
    pub planner: PlannerConfig,
    /// Where sessions are kept.
    pub storage: StorageConfig,
    /// Who may do what.
    pub auth: AuthSettings,
    /// gRPC and HTTP over TLS.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tls: Option<TlsSettings>,
}

/// Durable sessions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StorageConfig {
    /// The data directory.
    pub data_dir: PathBuf,
    /// Sessions in memory only.
    pub ephemeral: bool,
    /// `always`, `interval` or `none`.
    pub fsync: String,
    /// Flush period of policy `interval`, milliseconds.
    pub fsync_interval_ms: u64,
    /// How long one fsync waits for more items, milliseconds.
    pub commit_window_ms: u64,
    /// Log segment size, bytes.
    pub segment_bytes: u64,
    /// Snapshot when the last is this old (and items came), seconds.
    pub snapshot_interval_s: f64,
    /// Snapshot when this many log bytes came since the last.
    pub snapshot_log_bytes: u64,
}

impl Default for StorageConfig {
    fn default() -> Self {
        let s = StorageSettings::default();
        Self {
            data_dir: PathBuf::from("seamap-data"),
            ephemeral: false,
            fsync: "always".into(),
            fsync_interval_ms: 1000,
            commit_window_ms: s.commit_window.as_millis() as u64,
            segment_bytes: s.segment_bytes,
            snapshot_interval_s: s.snapshot_interval.as_secs_f64(),
            snapshot_log_bytes: s.snapshot_log_bytes,
        }
    }
}

impl StorageConfig {
    /// The storage settings; an unknown policy is an error.
    pub fn settings(&self) -> anyhow::Result<StorageSettings> {
        use std::time::Duration;
        let fsync = match self.fsync.as_str() {
            "always" => FsyncPolicy::Always,
            "interval" => FsyncPolicy::Interval(Duration::from_millis(self.fsync_interval_ms.max(1))),
            "none" => FsyncPolicy::Never,
            other => {
                anyhow::bail!("storage.fsync must be \"always\", \"interval\" or \"none\", got {other:?}")
            }
        };
        anyhow::ensure!(
            self.snapshot_interval_s.is_finite() && self.snapshot_interval_s > 0.0,
            "storage.snapshot_interval_s must be positive, got {}",
            self.snapshot_interval_s
        );
        anyhow::ensure!(
            self.segment_bytes >= 4096,
            "storage.segment_bytes must be at least 4096, got {}",
            self.segment_bytes
        );
        Ok(StorageSettings {
            fsync,
            commit_window: Duration::from_millis(self.commit_window_ms),
            segment_bytes: self.segment_bytes,
            snapshot_interval: Duration::from_secs_f64(self.snapshot_interval_s),
            snapshot_log_bytes: self.snapshot_log_bytes.max(1),
        })
    }
}

/// How segmentation models are run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OnnxConfig {
    /// The runtime library; `None` reads `ORT_DYLIB_PATH`.
    pub runtime_library: Option<PathBuf>,
    /// `cpu`, `cuda` or `tensorrt`.
    pub execution_provider: String,
    /// Threads inside one model call.
    pub intra_op_threads: usize,
    /// Model instances per session.
    pub workers: usize,
    /// Frames waiting per session.
    pub queue: usize,
}

impl Default for OnnxConfig {
    fn default() -> Self {
        let s = OnnxSettings::default();
        Self {
            runtime_library: None,
            execution_provider: "cpu".into(),
            intra_op_threads: s.intra_op_threads,
            workers: s.workers,
            queue: s.queue,
        }
    }
}

impl OnnxConfig {
    /// The segmentation settings; an unknown provider is an error.
    pub fn settings(&self) -> anyhow::Result<OnnxSettings> {
        Ok(OnnxSettings {
            library: self.runtime_library.clone(),
            provider: ExecutionProvider::parse(&self.execution_provider)
                .map_err(|e| anyhow::anyhow!("onnx.execution_provider: {e}"))?,
            intra_op_threads: self.intra_op_threads,
            workers: self.workers,
            queue: self.queue,
        })
    }
}

/// A transport that listens on an address.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Listener {
    /// Whether it is served.
    pub enabled: bool,
    /// Where.
    pub listen: SocketAddr,
}

/// Zenoh's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohConfig {
    /// Whether it is served.
    pub enabled: bool,
    /// `peer` or `client`.
    pub mode: String,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// Endpoints to listen on.
    pub listen: Vec<String>,
    /// A Zenoh configuration file.
    pub config_file: Option<PathBuf>,
    /// Multicast scouting for peers on the LAN.
    pub multicast_scouting: bool,
    /// Zenoh's own authentication and access control.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub auth: Option<ZenohAccessSettings>,
}

/// What planners ask of the maps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// How far the clearance field holds distances, metres.
    pub max_distance_m: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            max_distance_m: ServiceSettings::default().clearance_max_distance_m,
        }
    }
}

/// Queue lengths and limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IngestConfig {
    /// Items a vehicle's queue holds.
    pub vehicle_queue: usize,
    /// Keyframes a session's map writer holds.
    pub map_queue: usize,
    /// Frame batches fused at once; 0 is one per core.
    pub fusion_workers: usize,
    /// Largest ingest item, bytes.
    pub max_item_bytes: usize,
    /// Sessions at most.
    pub max_sessions: usize,
    /// Vehicles per session at most.
    pub max_vehicles: usize,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            log: "info".into(),
            shutdown_grace_s: 20.0,
            grpc: Listener {
                enabled: true,
                listen: ([127, 0, 0, 1], 50051).into(),
            },
            http: Listener {
                enabled: true,
                listen: ([127, 0, 0, 1], 8080).into(),
            },
            foxglove: Listener {
                enabled: false,
                listen: ([127, 0, 0, 1], 8765).into(),
            },
            zenoh: ZenohConfig::default(),
            ingest: IngestConfig::default(),
            limits: LimitsConfig::default(),
            onnx: OnnxConfig::default(),
            planner: PlannerConfig::default(),
            storage: StorageConfig::default(),
            auth: AuthSettings::default(),
            tls: None,
        }
    }
}

impl Default for ZenohConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            mode: "peer".into(),
            connect: Vec::new(),
            listen: Vec::new(),
            config_file: None,
            multicast_scouting: false,
            auth: None,
        }
    }
}

/// Resource bounds (docs/security.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// Pixels of a rig's camera at most.
    pub max_camera_pixels: usize,
    /// Messages per synchroniser stream of a vehicle.
    pub sync_max_items: usize,
    /// Bytes a vehicle's synchroniser holds.
    pub sync_max_bytes: usize,
    /// Watchers of the server.
    pub max_watchers: usize,
    /// Watchers of one session.
    pub max_watchers_per_session: usize,
    /// Bytes of deltas a watcher may leave unread.
    pub watch_backlog_bytes: usize,
    /// Bytes of voxel storage per session map.
    pub max_map_bytes: usize,
    /// Largest HTTP request body.
    pub http_max_body_bytes: usize,
    /// Largest request header block (HTTP and gRPC).
    pub max_header_bytes: usize,
    /// gRPC calls (HTTP/2 streams) open at once per connection.
    pub max_streams_per_connection: u32,
    /// Seconds a connection has to send a request's headers (HTTP) or its preface (gRPC).
    pub header_read_timeout_s: f64,
    /// Seconds an HTTP/2 connection may leave a keep-alive ping unanswered.
    pub idle_timeout_s: f64,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        let r = ResourceLimits::default();
        let c = ConnectionLimits::default();
        Self {
            max_camera_pixels: r.max_camera_pixels,
            sync_max_items: r.sync_max_items,
            sync_max_bytes: r.sync_max_bytes,
            max_watchers: r.max_watchers,
            max_watchers_per_session: r.max_watchers_per_session,
            watch_backlog_bytes: r.watch_backlog_bytes,
            max_map_bytes: r.max_map_bytes,
            http_max_body_bytes: c.http_max_body_bytes,
            max_header_bytes: c.max_header_bytes,
            max_streams_per_connection: c.max_streams_per_connection,
            header_read_timeout_s: c.header_read_timeout.as_secs_f64(),
            idle_timeout_s: c.idle_timeout.as_secs_f64(),
        }
    }
}

impl LimitsConfig {
    /// The sessions' bounds.
    pub fn resources(&self) -> ResourceLimits {
        ResourceLimits {
            max_camera_pixels: self.max_camera_pixels,
            sync_max_items: self.sync_max_items,
            sync_max_bytes: self.sync_max_bytes,
            max_watchers: self.max_watchers,
            max_watchers_per_session: self.max_watchers_per_session,
            watch_backlog_bytes: self.watch_backlog_bytes,
            max_map_bytes: self.max_map_bytes,
        }
    }

    /// Each gRPC and HTTP connection's bounds.
    pub fn connections(&self) -> ConnectionLimits {
        ConnectionLimits {
            http_max_body_bytes: self.http_max_body_bytes,
            max_header_bytes: self.max_header_bytes,
            max_streams_per_connection: self.max_streams_per_connection,
            header_read_timeout: Duration::from_secs_f64(self.header_read_timeout_s),
            idle_timeout: Duration::from_secs_f64(self.idle_timeout_s),
        }
    }

    fn validate(&self) -> anyhow::Result<()> {
        for (name, v) in [
            ("limits.max_camera_pixels", self.max_camera_pixels),
            ("limits.sync_max_items", self.sync_max_items),
            ("limits.sync_max_bytes", self.sync_max_bytes),
            ("limits.max_watchers", self.max_watchers),
            ("limits.max_watchers_per_session", self.max_watchers_per_session),
            ("limits.watch_backlog_bytes", self.watch_backlog_bytes),
            ("limits.max_map_bytes", self.max_map_bytes),
            ("limits.http_max_body_bytes", self.http_max_body_bytes),
            (
                "limits.max_streams_per_connection",
                self.max_streams_per_connection as usize,
            ),
        ] {
            anyhow::ensure!(v > 0, "{name} must be at least 1");
        }
        anyhow::ensure!(
            (1024..=1 << 20).contains(&self.max_header_bytes),
            "limits.max_header_bytes must be between 1024 and 1048576, got {}",
            self.max_header_bytes
        );
        for (name, v) in [
            ("limits.header_read_timeout_s", self.header_read_timeout_s),
            ("limits.idle_timeout_s", self.idle_timeout_s),
        ] {
            anyhow::ensure!(
                (0.1..=86400.0).contains(&v),
                "{name} must be between 0.1 and 86400 seconds, got {v}"
            );
        }
        Ok(())
    }
}

impl Default for IngestConfig {
    fn default() -> Self {
        let service = ServiceSettings::default();
        Self {
            vehicle_queue: service.vehicle_queue,
            map_queue: service.map_queue,
            fusion_workers: 0,
            max_item_bytes: 16 << 20,
            max_sessions: service.max_sessions,
            max_vehicles: service.max_vehicles,
        }
    }
}

impl ZenohConfig {
    /// The transport's settings; `tls/` listen endpoints present the server's certificate.
    pub fn settings(&self, tls: Option<&TlsSettings>) -> ZenohSettings {
        ZenohSettings {
            mode: self.mode.clone(),
            connect: self.connect.clone(),
            listen: self.listen.clone(),
            config_file: self.config_file.clone(),
            multicast_scouting: self.multicast_scouting,
            access: self.auth.clone(),
            tls: tls.cloned(),
        }
    }

    /// Refuses Zenoh settings that cannot work or would not protect what they say.
    fn validate(&self, tls: Option<&TlsSettings>) -> anyhow::Result<()> {
        anyhow::ensure!(
            ["peer", "client"].contains(&self.mode.as_str()),
            "zenoh.mode must be \"peer\" or \"client\", got {:?}",
            self.mode
        );
        if let Some(endpoint) = self.listen.iter().find(|e| e.starts_with("tls/")) {
            anyhow::ensure!(
                tls.is_some(),
                "zenoh.listen has {endpoint:?}: a tls/ endpoint presents the server's certificate (tls.cert_file, tls.key_file or --tls-cert, --tls-key)"
            );
        }
        if let Some(access) = &self.auth {
            // Access control denies what no user's rights allow, and links seamap opens
            // itself carry no login: they would carry nothing at all.
            anyhow::ensure!(
                self.mode == "peer" && self.connect.is_empty() && !self.multicast_scouting,
                "zenoh.auth makes seamap the peer others log in to: it needs zenoh.mode = \"peer\", no zenoh.connect and no multicast scouting (behind a router, the router's access control applies; docs/security.md)"
            );
            access.check()?;
        }
        Ok(())
    }
}

impl ServerConfig {
    /// The service settings these make.
    pub fn service_settings(&self) -> anyhow::Result<ServiceSettings> {
        let i = &self.ingest;
        Ok(ServiceSettings {
            vehicle_queue: i.vehicle_queue,
            map_queue: i.map_queue,
            fusion_workers: if i.fusion_workers == 0 {
                ServiceSettings::default().fusion_workers
            } else {
                i.fusion_workers
            },
            max_sessions: i.max_sessions,
            max_vehicles: i.max_vehicles,
            limits: self.limits.resources(),
            onnx: self.onnx.settings()?,
            clearance_max_distance_m: {
                let d = self.planner.max_distance_m;
                anyhow::ensure!(
                    d.is_finite() && d > 0.0,
                    "planner.max_distance_m is {d}: it must be a positive number of metres"
                );
                d
            },
        })
    }
}

impl ServerConfig {
    /// Reads a configuration file.
    pub fn from_file(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        toml::from_str(&text).with_context(|| format!("in {}", path.display()))
    }

    /// The file's settings (or the defaults) with the environment's and the flags' on top.
    pub fn resolve(args: &Args) -> anyhow::Result<Self> {
        let mut c = match &args.config {
            Some(path) => Self::from_file(path)?,
            None => Self::default(),
        };
        if let Some(a) = args.grpc_listen {
            c.grpc.listen = a;
        }
        if args.no_grpc {
            c.grpc.enabled = false;
        }
        if let Some(a) = args.http_listen {
            c.http.listen = a;
        }
        if args.no_http {
            c.http.enabled = false;
        }
        if let Some(a) = args.foxglove {
            c.foxglove = Listener {
                enabled: true,
                listen: a,
            };
        }
        if let Some(m) = &args.zenoh_mode {
            c.zenoh.mode = m.clone();
        }
        if !args.zenoh_connect.is_empty() {
            c.zenoh.connect = args.zenoh_connect.clone();
        }
        if !args.zenoh_listen.is_empty() {
            c.zenoh.listen = args.zenoh_listen.clone();
        }
        if let Some(f) = &args.zenoh_config {
            c.zenoh.config_file = Some(f.clone());
        }
        if args.no_zenoh {
            c.zenoh.enabled = false;
        }
        if let Some(file) = &args.zenoh_users_file {
            match &mut c.zenoh.auth {
                Some(auth) => auth.users_file = file.clone(),
                None => {
                    c.zenoh.auth = Some(ZenohAccessSettings {
                        users_file: file.clone(),
                        users: Vec::new(),
                    });
                }
            }
        }
        let i = &mut c.ingest;
        for (arg, slot) in [
            (args.vehicle_queue, &mut i.vehicle_queue),
            (args.fusion_workers, &mut i.fusion_workers),
            (args.max_item_bytes, &mut i.max_item_bytes),
        ] {
            if let Some(v) = arg {
                *slot = v;
            }
        }
        if let Some(l) = &args.log {
            c.log = l.clone();
        }
        if let Some(g) = args.shutdown_grace {
            c.shutdown_grace_s = g;
        }
        if let Some(r) = &args.onnx_runtime {
            c.onnx.runtime_library = Some(r.clone());
        }
        if let Some(p) = &args.onnx_provider {
            c.onnx.execution_provider = p.clone();
        }
        if let Some(d) = &args.data_dir {
            c.storage.data_dir = d.clone();
            c.storage.ephemeral = false;
        }
        // The demo is a try-out: in memory unless a data directory was asked for.
        if args.ephemeral || (args.demo && args.data_dir.is_none()) {
            c.storage.ephemeral = true;
        }
        if let Some(f) = &args.fsync {
            c.storage.fsync = f.clone();
        }
        if args.insecure {
            c.auth.mode = Some(AuthMode::None);
        }
        if let (Some(cert_file), Some(key_file)) = (&args.tls_cert, &args.tls_key) {
            c.tls = Some(TlsSettings {
                cert_file: cert_file.clone(),
                key_file: key_file.clone(),
                client_ca_file: c.tls.as_ref().and_then(|t| t.client_ca_file.clone()),
            });
        }
        if let Some(ca) = &args.tls_client_ca {
            let tls = c.tls.as_mut().context(
                "--tls-client-ca needs the server's certificate and key (--tls-cert, --tls-key or [tls])",
            )?;
            tls.client_ca_file = Some(ca.clone());
        }
        if let Some(f) = &args.auth_tokens_file {
            c.auth.tokens_file = Some(f.clone());
        }
        // A Zenoh peer listens on every interface unless told otherwise: keep it on
        // loopback until Zenoh's own access control is configured or --insecure says so.
        if c.zenoh.listen.is_empty()
            && c.zenoh.mode == "peer"
            && c.zenoh.config_file.is_none()
            && c.auth.mode != Some(AuthMode::None)
        {
            c.zenoh.listen = vec!["tcp/127.0.0.1:0".into()];
        }
        c.validate()?;
        Ok(c)
    }

    /// Refuses settings that cannot work, naming them.
    pub fn validate(&self) -> anyhow::Result<()> {
        let i = &self.ingest;
        for (name, v) in [
            ("ingest.vehicle_queue", i.vehicle_queue),
            ("ingest.map_queue", i.map_queue),
            ("ingest.max_item_bytes", i.max_item_bytes),
            ("ingest.max_sessions", i.max_sessions),
            ("ingest.max_vehicles", i.max_vehicles),
            ("onnx.intra_op_threads", self.onnx.intra_op_threads),
            ("onnx.workers", self.onnx.workers),
            ("onnx.queue", self.onnx.queue),
        ] {
            anyhow::ensure!(v > 0, "{name} must be at least 1");
        }
        anyhow::ensure!(
            (0.0..=3600.0).contains(&self.shutdown_grace_s),
            "shutdown_grace_s must be between 0 and 3600 seconds, got {}",
            self.shutdown_grace_s
        );
        self.limits.validate()?;
        self.onnx.settings()?;
        self.storage.settings()?;
        self.check_exposure(&AuthPolicy::new(&self.auth)?)?;
        if let Some(tls) = &self.tls {
            seamap_server::api::tls::TlsConfig::load(tls, &[b"h2"]).context("tls")?;
        }
        if self.zenoh.enabled {
            self.zenoh.validate(self.tls.as_ref())?;
        }
        tracing_subscriber::EnvFilter::try_new(&self.log)
            .with_context(|| format!("log filter {:?}", self.log))?;
        Ok(())
    }
}

impl ServerConfig {
    /// Secure by default: without authentication, every transport listens on loopback
    /// addresses only, unless `auth.mode = "none"` (`--insecure`) says otherwise. Zenoh is
    /// authorised by Zenoh itself (user/password and access control from `zenoh.auth`, or
    /// the operator's own `zenoh.config_file`), so without either it too stays on loopback
    /// unless `--insecure`.
    fn check_exposure(&self, auth: &AuthPolicy) -> anyhow::Result<()> {
        if self.auth.mode == Some(AuthMode::None) {
            return Ok(());
        }
        let advice =
            "configure tokens ([auth], docs/security.md), listen on a loopback address, or pass --insecure";
        if !auth.is_on() {
            for (name, listener) in [
                ("grpc", &self.grpc),
                ("http", &self.http),
                ("foxglove", &self.foxglove),
            ] {
                anyhow::ensure!(
                    !listener.enabled || listener.listen.ip().is_loopback(),
                    "{name}.listen is {} with authentication off: {advice}",
                    listener.listen
                );
            }
        }
        if self.zenoh.enabled && self.zenoh.config_file.is_none() && self.zenoh.auth.is_none() {
            for endpoint in &self.zenoh.listen {
                anyhow::ensure!(
                    endpoint_is_loopback(endpoint),
                    "zenoh.listen has {endpoint:?}: Zenoh's access is Zenoh's own (zenoh.auth, or a zenoh.config_file of your own; docs/security.md); without it listen on a loopback address, or pass --insecure"
                );
            }
        }
        Ok(())
    }
}

/// Whether a Zenoh endpoint (`tcp/127.0.0.1:7447`, `tcp/[::1]:7447`, `tcp/localhost:0`)
/// names a loopback address.
fn endpoint_is_loopback(endpoint: &str) -> bool {
    let address = endpoint.split_once('/').map_or(endpoint, |(_, a)| a);
    let address = address.split('#').next().unwrap_or(address);
    let host = match address.rsplit_once(':') {
        Some((host, _)) => host.trim_start_matches('[').trim_end_matches(']'),
        None => address,
    };
    host == "localhost" || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

#[cfg(test)]
mod exposure_tests {
    #[test]
    fn loopback_endpoints_are_told_apart() {
        for e in [
            "tcp/127.0.0.1:7447",
            "tcp/[::1]:7447",
            "tcp/localhost:0",
            "udp/127.0.0.2:1",
        ] {
            assert!(super::endpoint_is_loopback(e), "{e}");
        }
        for e in [
            "tcp/0.0.0.0:7447",
            "tcp/[::]:7447",
            "tcp/192.168.2.2:7447",
            "tcp/robot:7447",
        ] {
            assert!(!super::endpoint_is_loopback(e), "{e}");
        }
    }
}
