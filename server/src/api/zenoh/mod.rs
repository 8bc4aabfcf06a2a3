//! The Zenoh transport: vehicles publish the same protobuf messages the gRPC ingest
//! carries under `seamap/<session>/<vehicle>/…`, planners query `seamap/<session>/map/…`,
//! and deltas go out on `seamap/<session>/map/updates` (key space: [`keys`],
//! `docs/zenoh.md`). Ingest is reliable with blocking congestion control: a full session
//! queue stops the subscriber, which stops the publishers.

mod access;
mod ingest;
pub mod keys;
mod queries;
mod updates;

use std::path::PathBuf;
use std::sync::Arc;

use crate::api::tls::TlsSettings;
use crate::session::SessionRegistry;

pub use access::{ZenohAccessSettings, ZenohUserSetting};

/// How the server joins Zenoh.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ZenohSettings {
    /// `peer` or `client`.
    pub mode: String,
    /// Endpoints to connect to, e.g. `tcp/router:7447`.
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. `tcp/0.0.0.0:7447`.
    pub listen: Vec<String>,
    /// A Zenoh configuration file applied first.
    pub config_file: Option<PathBuf>,
    /// Multicast scouting for peers on the LAN.
    pub multicast_scouting: bool,
    /// Zenoh's own user/password authentication and access control, from seamap's
    /// scopes ([`ZenohAccessSettings`]).
    pub access: Option<ZenohAccessSettings>,
    /// The certificate and key `tls/` listen endpoints present (the server's, as gRPC
    /// and HTTP use; its `client_ca_file` is not used by Zenoh).
    pub tls: Option<TlsSettings>,
}

/// Zenoh could not be configured or opened.
#[derive(Debug, thiserror::Error)]
#[error("zenoh: {0}")]
pub struct ZenohError(String);

impl ZenohSettings {
    /// The Zenoh configuration these settings make.
    pub fn config(&self) -> Result<zenoh::Config, ZenohError> {
        let fail = |what: &str, e: zenoh::Error| ZenohError(format!("{what}: {e}"));
        let mut config = match &self.config_file {
            Some(path) => {
                zenoh::Config::from_file(path).map_err(|e| fail(&format!("reading {}", path.display()), e))?
            }
            None => zenoh::Config::default(),
        };
        config
            .insert_json5("mode", &json5(&self.mode))
            .map_err(|e| fail("mode", e))?;
        if !self.connect.is_empty() {
            config
                .insert_json5("connect/endpoints", &json5(&self.connect))
                .map_err(|e| fail("connect", e))?;
        }
        if !self.listen.is_empty() {
            config
                .insert_json5("listen/endpoints", &json5(&self.listen))
                .map_err(|e| fail("listen", e))?;
        }
        config
            .insert_json5("scouting/multicast/enabled", &json5(&self.multicast_scouting))
            .map_err(|e| fail("multicast scouting", e))?;
        if let Some(access) = &self.access {
            access.apply(&mut config)?;
        }
        if let Some(tls) = &self.tls {
            for (key, path) in [
                ("transport/link/tls/listen_certificate", &tls.cert_file),
                ("transport/link/tls/listen_private_key", &tls.key_file),
            ] {
                config
                    .insert_json5(key, &json5(&path.display().to_string()))
                    .map_err(|e| fail("TLS", e))?;
            }
        }
        Ok(config)
    }
}

/// A value as the JSON5 `insert_json5` takes.
fn json5(value: &impl serde::Serialize) -> String {
    serde_json::to_string(value).expect("strings, lists and booleans serialise")
}

/// A joined Zenoh session, ready to serve.
#[derive(Debug)]
pub struct ZenohTransport {
    session: zenoh::Session,
}

impl ZenohTransport {
    /// Joins Zenoh (binding the listen endpoints).
    pub async fn open(settings: &ZenohSettings) -> Result<Self, ZenohError> {
        let session = zenoh::open(settings.config()?)
            .await
            .map_err(|e| ZenohError(format!("opening a session: {e}")))?;
        tracing::info!(mode = %settings.mode, listen = ?settings.listen, connect = ?settings.connect, "Zenoh joined");
        Ok(Self { session })
    }

    /// Serves ingest, queries and updates until `shutdown` completes.
    pub async fn serve(
        self,
        registry: Arc<SessionRegistry>,
        max_item_bytes: usize,
        shutdown: impl Future<Output = ()> + Send,
    ) -> Result<(), ZenohError> {
        let session = self.session;
        let mut tasks = tokio::task::JoinSet::new();
        tasks.spawn(ingest::run(
            session.clone(),
            Arc::clone(&registry),
            max_item_bytes,
        ));
        let queryable = session
            .declare_queryable(keys::MAP_QUERIES)
            .with(zenoh::handlers::FifoChannel::new(64))
            .await
            .map_err(|e| ZenohError(format!("declaring {}: {e}", keys::MAP_QUERIES)))?;
        tasks.spawn(queries::run(queryable, Arc::clone(&registry)));
        let held = session
            .declare_queryable(keys::HELD_QUERIES)
            .with(zenoh::handlers::FifoChannel::new(64))
            .await
            .map_err(|e| ZenohError(format!("declaring {}: {e}", keys::HELD_QUERIES)))?;
        tasks.spawn(queries::run(held, Arc::clone(&registry)));
        tasks.spawn(updates::run(session.clone(), Arc::clone(&registry)));
        tasks.spawn(crate::api::ros2::run(session.clone(), registry, max_item_bytes));
        shutdown.await;
        tasks.abort_all();
        session
            .close()
            .await
            .map_err(|e| ZenohError(format!("closing: {e}")))
    }
}
