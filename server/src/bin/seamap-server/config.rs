//! The server's settings file: each section a library settings type (its defaults and
//! validation are there), gathered here with the listeners; then the environment's and
//! the flags' values on top ([`ServerConfig::resolve`]). `seamap-server --print-config`
//! shows the result.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use anyhow::Context;
use seamap_segmentation::OnnxSettings;
use seamap_server::api::connection_limits::ConnectionLimits;
use seamap_server::api::tls::TlsSettings;
use seamap_server::api::zenoh::{ZenohAccessSettings, ZenohMode, ZenohSettings};
use seamap_server::auth::{AuthMode, AuthPolicy, AuthSettings};
use seamap_server::session::{
    CorrectionSettings, IngestSettings, PlannerSettings, ResourceLimits, ServiceSettings,
};
use seamap_server::storage::StorageSettings;
use serde::{Deserialize, Serialize};

use crate::args::Args;

/// Every key of the configuration file, for `--help`.
pub const CONFIG_KEYS: &str = "\
Configuration file keys (defaults in brackets; `--print-config` prints the effective file):
  log                       log filter [info]
  auth.mode                 tokens or none [tokens if any token is listed; else none, loopback only]
  auth.tokens               [[auth.tokens]] name, sha3_256, scopes (`seamap-server token create`)
  auth.tokens_file          a file of [[tokens]] entries, read at start (a mounted secret) [none]
  auth.metrics_need_token   /metrics needs a read:* or admin token [false]
  auth.clients              [[auth.clients]] name, common_name, scopes: callers by client certificate [[]]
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
  correction.move_tolerance_m  a keyframe corrected by less stays where it is mapped, metres [0.002]
  correction.move_tolerance_deg  … and turned by less, degrees [0.05]
  correction.max_keyframe_bytes  keyframe points a session keeps for re-integration [1073741824]
  onnx.runtime_library      libonnxruntime.so.<version> for segmentation [ORT_DYLIB_PATH]
  onnx.execution_provider   cpu, cuda or tensorrt [cpu]
  onnx.intra_op_threads     threads inside one model call [1]
  onnx.workers              frames a session segments at once (model instances) [1]
  onnx.queue                frames waiting for segmentation per session [2]";

/// Everything the server is configured with: the transports' listeners here, and each
/// other section a library settings type with its own defaults and validation.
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
    /// Queues and how much the service takes in.
    pub ingest: IngestSettings,
    /// What one client can make the server hold.
    pub limits: LimitsConfig,
    /// Server-side segmentation.
    pub onnx: OnnxSettings,
    /// What planners ask.
    pub planner: PlannerSettings,
    /// How maps follow corrected navigation.
    pub correction: CorrectionSettings,
    /// Where sessions are kept.
    pub storage: StorageConfig,
    /// Who may do what.
    pub auth: AuthSettings,
    /// gRPC and HTTP over TLS.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tls: Option<TlsSettings>,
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

/// `[zenoh]`: whether, then how.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohConfig {
    /// Whether it is served.
    pub enabled: bool,
    /// How the server joins Zenoh.
    #[serde(flatten)]
    pub settings: ZenohSettings,
}

/// `[limits]`: the sessions' bounds and each connection's, in one section.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// What one client can make a session hold.
    #[serde(flatten)]
    pub resources: ResourceLimits,
    /// What one gRPC or HTTP connection may hold.
    #[serde(flatten)]
    pub connections: ConnectionLimits,
}

/// `[storage]`: where and whether sessions are kept, then how they are written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StorageConfig {
    /// The data directory.
    pub data_dir: PathBuf,
    /// Sessions in memory only.
    pub ephemeral: bool,
    /// How the sessions' logs and snapshots are written.
    #[serde(flatten)]
    pub settings: StorageSettings,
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
            ingest: IngestSettings::default(),
            limits: LimitsConfig::default(),
            onnx: OnnxSettings::default(),
            planner: PlannerSettings::default(),
            correction: CorrectionSettings::default(),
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
            settings: ZenohSettings::default(),
        }
    }
}

impl Default for StorageConfig {
    fn default() -> Self {
        Self {
            data_dir: PathBuf::from("./seamap-data"),
            ephemeral: false,
            settings: StorageSettings::default(),
        }
    }
}

impl ServerConfig {
    /// The service settings these make.
    pub fn service_settings(&self) -> ServiceSettings {
        ServiceSettings {
            ingest: self.ingest.clone(),
            limits: self.limits.resources,
            onnx: self.onnx.clone(),
            planner: self.planner.clone(),
            correction: self.correction.clone(),
        }
    }

    /// How the server joins Zenoh: `tls/` listen endpoints present the server's
    /// certificate.
    pub fn zenoh_settings(&self) -> ZenohSettings {
        ZenohSettings {
            tls: self.tls.clone(),
            ..self.zenoh.settings.clone()
        }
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
        let z = &mut c.zenoh.settings;
        if let Some(m) = args.zenoh_mode {
            z.mode = m;
        }
        if !args.zenoh_connect.is_empty() {
            z.connect = args.zenoh_connect.clone();
        }
        if !args.zenoh_listen.is_empty() {
            z.listen = args.zenoh_listen.clone();
        }
        if let Some(f) = &args.zenoh_config {
            z.config_file = Some(f.clone());
        }
        if let Some(file) = &args.zenoh_users_file {
            match &mut z.access {
                Some(auth) => auth.users_file = file.clone(),
                None => {
                    z.access = Some(ZenohAccessSettings {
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
        if args.no_zenoh {
            c.zenoh.enabled = false;
        }
        if let Some(p) = args.onnx_provider {
            c.onnx.execution_provider = p;
        }
        if let Some(d) = &args.data_dir {
            c.storage.data_dir = d.clone();
            c.storage.ephemeral = false;
        }
        // The demo is a try-out: in memory unless a data directory was asked for.
        if args.ephemeral || (args.demo && args.data_dir.is_none()) {
            c.storage.ephemeral = true;
        }
        if let Some(f) = args.fsync {
            c.storage.settings.fsync = f;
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
        let z = &mut c.zenoh.settings;
        if z.listen.is_empty()
            && z.mode == ZenohMode::Peer
            && z.config_file.is_none()
            && c.auth.mode != Some(AuthMode::None)
        {
            z.listen = vec!["tcp/127.0.0.1:0".into()];
        }
        c.validate()?;
        Ok(c)
    }

    /// Refuses settings that cannot work, naming them.
    pub fn validate(&self) -> anyhow::Result<()> {
        anyhow::ensure!(
            (0.0..=3600.0).contains(&self.shutdown_grace_s),
            "shutdown_grace_s must be between 0 and 3600 seconds, got {}",
            self.shutdown_grace_s
        );
        self.service_settings().validate()?;
        self.limits
            .connections
            .validate()
            .map_err(|e| e.within("limits"))?;
        self.storage
            .settings
            .validate()
            .map_err(|e| e.within("storage"))?;
        self.check_exposure(&AuthPolicy::new(&self.auth)?)?;
        if let Some(tls) = &self.tls {
            seamap_server::api::tls::TlsConfig::load(tls, &[b"h2"]).context("tls")?;
        }
        if self.zenoh.enabled {
            self.zenoh_settings().validate()?;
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
        let zenoh = &self.zenoh.settings;
        if self.zenoh.enabled && zenoh.config_file.is_none() && zenoh.access.is_none() {
            for endpoint in &zenoh.listen {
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

#[cfg(test)]
mod tests {
    use super::*;
    use seamap_server::storage::FsyncPolicy;

    /// Keys a default configuration leaves out (they have no value until one is given).
    const OPTIONAL_KEYS: &[&str] = &[
        "auth.mode",
        "auth.tokens",
        "auth.tokens_file",
        "auth.clients",
        "tls.cert_file",
        "tls.key_file",
        "tls.client_ca_file",
        "zenoh.config_file",
        "zenoh.auth.users_file",
        "zenoh.auth.users",
        "onnx.runtime_library",
    ];

    /// Every key and value of a TOML table, as dotted paths.
    fn leaves(prefix: &str, table: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
        for (key, value) in table {
            let path = format!("{prefix}{key}");
            match value {
                toml::Value::Table(inner) => leaves(&format!("{path}."), inner, out),
                other => out.push((path, other.clone())),
            }
        }
    }

    /// A value as `--help` writes a default: `info`, `20`, `[]`.
    fn shown(value: &toml::Value) -> String {
        match value {
            toml::Value::String(s) => s.clone(),
            toml::Value::Float(f) => f.to_string(),
            toml::Value::Array(items) => {
                format!("[{}]", items.iter().map(shown).collect::<Vec<_>>().join(", "))
            }
            other => other.to_string(),
        }
    }

    /// The documented keys and the bracketed default each ends with.
    fn documented() -> Vec<(String, String)> {
        CONFIG_KEYS
            .lines()
            .skip(1)
            .map(|line| {
                let key = line.split_whitespace().next().unwrap().to_owned();
                let default = line
                    .rfind(" [")
                    .map(|i| line[i + 2..line.len() - 1].to_owned())
                    .unwrap_or_default();
                (key, default)
            })
            .collect()
    }

    /// The key list of `--help` names every key of the file with its true default, and no
    /// key the file does not have: a setting added to a library type without its line
    /// here fails this test.
    #[test]
    fn the_key_list_names_every_key_with_its_default() {
        let printed: toml::Table =
            toml::from_str(&toml::to_string(&ServerConfig::default()).unwrap()).unwrap();
        let mut keys = Vec::new();
        leaves("", &printed, &mut keys);
        let documented = documented();
        for (key, value) in &keys {
            let Some((_, default)) = documented.iter().find(|(k, _)| k == key) else {
                panic!("CONFIG_KEYS does not list {key}");
            };
            assert_eq!(default, &shown(value), "the default of {key}");
        }
        for (key, _) in &documented {
            assert!(
                keys.iter().any(|(k, _)| k == key) || OPTIONAL_KEYS.contains(&key.as_str()),
                "CONFIG_KEYS lists {key}, which the configuration has not"
            );
        }
        assert!(keys.len() >= 40, "{keys:?}");
    }

    /// Each optional key is one the file accepts.
    #[test]
    fn the_optional_keys_are_keys_of_the_file() {
        let file = r#"
            [auth]
            mode = "none"
            tokens_file = "/t"
            tokens = []
            clients = []
            [tls]
            cert_file = "/c"
            key_file = "/k"
            client_ca_file = "/ca"
            [zenoh]
            config_file = "/z"
            [zenoh.auth]
            users_file = "/u"
            users = []
            [onnx]
            runtime_library = "/lib"
        "#;
        let config: ServerConfig = toml::from_str(file).unwrap();
        let mut keys = Vec::new();
        leaves("", &toml::from_str(file).unwrap(), &mut keys);
        assert_eq!(keys.len(), OPTIONAL_KEYS.len());
        for key in OPTIONAL_KEYS {
            assert!(keys.iter().any(|(k, _)| k == key), "{key}");
        }
        assert_eq!(config.onnx.runtime_library, Some(PathBuf::from("/lib")));
    }

    /// Unknown keys are refused by name in every section, also those that gather two
    /// library types (`[limits]`, `[storage]`, `[zenoh]`).
    #[test]
    fn an_unknown_key_is_refused_by_name_in_every_section() {
        for (section, key) in [
            ("", "logs"),
            ("limits", "max_watcher"),
            ("storage", "fsync_ms"),
            ("zenoh", "moe"),
            ("ingest", "queue"),
            ("onnx", "provider"),
        ] {
            let text = if section.is_empty() {
                format!("{key} = 1\n")
            } else {
                format!("[{section}]\n{key} = 1\n")
            };
            let error = toml::from_str::<ServerConfig>(&text).unwrap_err().to_string();
            assert!(error.contains(key), "[{section}] {key}: {error}");
        }
        let config: ServerConfig = toml::from_str(
            "[limits]\nmax_watchers = 5\nidle_timeout_s = 7\n[storage]\nephemeral = true\nfsync = \"none\"\n[zenoh]\nenabled = false\nmode = \"client\"\n",
        )
        .unwrap();
        assert_eq!(config.limits.resources.max_watchers, 5);
        assert_eq!(config.limits.connections.idle_timeout.as_secs(), 7);
        assert!(config.storage.ephemeral && config.storage.settings.fsync == FsyncPolicy::Never);
        assert!(!config.zenoh.enabled && config.zenoh.settings.mode == ZenohMode::Client);
    }

    /// The printed configuration reads back as itself.
    #[test]
    fn the_printed_configuration_reads_back() {
        let config = ServerConfig::default();
        let printed = toml::to_string(&config).unwrap();
        assert_eq!(toml::from_str::<ServerConfig>(&printed).unwrap(), config);
    }
}
