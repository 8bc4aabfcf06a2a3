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

/// How the server joins Zenoh (the `[zenoh]` settings).
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohSettings {
    /// Peer or client.
    pub mode: ZenohMode,
    /// Endpoints to connect to, e.g. `tcp/router:7447`.
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. `tcp/0.0.0.0:7447`.
    pub listen: Vec<String>,
    /// A Zenoh configuration file applied first.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub config_file: Option<PathBuf>,
    /// Multicast scouting for peers on the LAN.
    pub multicast_scouting: bool,
    /// Zenoh's own user/password authentication and access control, from seamap's
    /// scopes ([`ZenohAccessSettings`]; `[zenoh.auth]`).
    #[serde(rename = "auth", skip_serializing_if = "Option::is_none")]
    pub access: Option<ZenohAccessSettings>,
    /// The certificate and key `tls/` listen endpoints present (the server's, as gRPC
    /// and HTTP use; its `client_ca_file` is not used by Zenoh). Not a key of its own:
    /// the server's `[tls]`.
    #[serde(skip)]
    pub tls: Option<TlsSettings>,
}

/// How the server takes part in Zenoh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ZenohMode {
    /// A peer: embedded, reached directly (the default).
    #[default]
    Peer,
    /// A client of a Zenoh router.
    Client,
}

impl ZenohMode {
    /// The name Zenoh's configuration uses.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Peer => "peer",
            Self::Client => "client",
        }
    }
}

impl std::fmt::Display for ZenohMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Zenoh could not be configured or opened.
#[derive(Debug, thiserror::Error)]
#[error("zenoh: {0}")]
pub struct ZenohError(String);

impl ZenohSettings {
    /// Refuses settings that cannot work or would not protect what they say (and reads
    /// `zenoh.auth`'s users file, which must exist).
    pub fn validate(&self) -> Result<(), ZenohError> {
        if let Some(endpoint) = self.listen.iter().find(|e| e.starts_with("tls/"))
            && self.tls.is_none()
        {
            return Err(ZenohError(format!(
                "zenoh.listen has {endpoint:?}: a tls/ endpoint presents the server's certificate (tls.cert_file, tls.key_file or --tls-cert, --tls-key)"
            )));
        }
        if let Some(access) = &self.access {
            // Access control denies what no user's rights allow, and links seamap opens
            // itself carry no login: they would carry nothing at all.
            if self.mode != ZenohMode::Peer || !self.connect.is_empty() || self.multicast_scouting {
                return Err(ZenohError(
                    "zenoh.auth makes seamap the peer others log in to: it needs zenoh.mode = \"peer\", no zenoh.connect and no multicast scouting (behind a router, the router's access control applies; docs/security.md)".into(),
                ));
            }
            access.check()?;
        }
        if self.mode == ZenohMode::Client {
            // A client opens no listener (Zenoh would ignore them without a word) and
            // reaches everything through the router it connects to.
            if let Some(endpoint) = self.listen.first() {
                return Err(ZenohError(format!(
                    "zenoh.listen has {endpoint:?} but zenoh.mode = \"client\": a client listens on nothing and reaches everyone through its router; drop zenoh.listen (vehicles connect to the router too) or use zenoh.mode = \"peer\""
                )));
            }
            if self.connect.is_empty() && !self.multicast_scouting && self.config_file.is_none() {
                return Err(ZenohError(
                    "zenoh.mode = \"client\" needs the router to connect to: zenoh.connect (--zenoh-connect), e.g. tcp/rov1.local:7447".into(),
                ));
            }
        }
        Ok(())
    }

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
            .insert_json5("mode", &json5(&self.mode.as_str()))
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

#[cfg(test)]
mod settings_tests {
    use super::*;

    #[test]
    fn settings_read_from_the_file_keys() {
        let settings: ZenohSettings =
            toml::from_str("mode = \"client\"\nconnect = [\"tcp/router:7447\"]").unwrap();
        assert_eq!(settings.mode, ZenohMode::Client);
        assert_eq!(settings.connect, ["tcp/router:7447"]);
        assert!(toml::from_str::<ZenohSettings>("mode = \"router\"").is_err());
        assert!(
            toml::from_str::<ZenohSettings>("tls = 1").is_err(),
            "tls is the server's [tls]"
        );
        settings.validate().unwrap();
    }

    #[test]
    fn settings_that_would_not_protect_what_they_say_are_refused() {
        let tls_without_certificate = ZenohSettings {
            listen: vec!["tls/0.0.0.0:7447".into()],
            ..ZenohSettings::default()
        };
        let error = tls_without_certificate.validate().unwrap_err().to_string();
        assert!(error.contains("tls/0.0.0.0:7447"), "{error}");
        let access_through_a_router = ZenohSettings {
            mode: ZenohMode::Client,
            access: Some(ZenohAccessSettings {
                users_file: "/nonexistent".into(),
                users: Vec::new(),
            }),
            ..ZenohSettings::default()
        };
        let error = access_through_a_router.validate().unwrap_err().to_string();
        assert!(error.contains("zenoh.mode = \"peer\""), "{error}");
    }

    #[test]
    fn a_client_without_a_router_or_with_listeners_is_refused() {
        let client = |connect: &[&str], listen: &[&str]| ZenohSettings {
            mode: ZenohMode::Client,
            connect: connect.iter().map(|e| e.to_string()).collect(),
            listen: listen.iter().map(|e| e.to_string()).collect(),
            ..ZenohSettings::default()
        };
        let error = client(&[], &[]).validate().unwrap_err().to_string();
        assert!(error.contains("zenoh.connect"), "{error}");
        let error = client(&["tcp/rov1:7447"], &["tcp/0.0.0.0:7447"])
            .validate()
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("\"tcp/0.0.0.0:7447\"") && error.contains("client"),
            "{error}"
        );
        client(&["tcp/rov1:7447"], &[]).validate().unwrap();
    }
}
