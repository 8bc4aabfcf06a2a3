//! The service in the test's own process: a registry and its gRPC and HTTP transports on
//! `127.0.0.1:0`, their addresses read back from the bound listeners (no port guessed),
//! stopped when dropped. For tests that look inside (the registry, its sessions) while
//! they call through real transports; crashes and signals need the real binary
//! ([`crate::ServerProcess`]).

use std::net::SocketAddr;
use std::sync::Arc;

use seamap_server::api::connection_limits::ConnectionLimits;
use seamap_server::api::http::Readiness;
use seamap_server::auth::{AuthPolicy, AuthSettings};
use seamap_server::session::{ServiceSettings, SessionRegistry};
use tokio::net::TcpListener;
use tokio::sync::watch;

/// A running in-process service.
#[derive(Debug)]
pub struct InProcessService {
    /// Its sessions.
    pub registry: Arc<SessionRegistry>,
    /// Where its gRPC transport listens.
    pub grpc: SocketAddr,
    /// Where its HTTP transport listens.
    pub http: SocketAddr,
    stop: watch::Sender<bool>,
}

impl InProcessService {
    /// Starts one with `settings`, in memory, without authentication (inside a tokio
    /// runtime).
    pub async fn start(settings: ServiceSettings) -> Self {
        let max_item_bytes = settings.ingest.max_item_bytes;
        let registry = Arc::new(SessionRegistry::new(settings));
        let auth = Arc::new(AuthPolicy::new(&AuthSettings::default()).expect("no tokens is a policy"));
        let (stop, stopping) = watch::channel(false);
        let stopped = move || {
            let mut stopping = stopping.clone();
            async move {
                let _ = stopping.wait_for(|stop| *stop).await;
            }
        };
        let bind = || async { TcpListener::bind("127.0.0.1:0").await.expect("a loopback port") };
        let (grpc_listener, http_listener) = (bind().await, bind().await);
        let (grpc, http) = (
            grpc_listener.local_addr().unwrap(),
            http_listener.local_addr().unwrap(),
        );
        tokio::spawn(seamap_server::api::grpc::serve(
            grpc_listener,
            None,
            ConnectionLimits::default(),
            Arc::clone(&registry),
            Arc::clone(&auth),
            max_item_bytes,
            stopped(),
        ));
        let readiness = Arc::new(Readiness::default());
        readiness.set_ready();
        tokio::spawn(seamap_server::api::http::serve(
            http_listener,
            None,
            ConnectionLimits::default(),
            Arc::clone(&registry),
            readiness,
            auth,
            stopped(),
        ));
        Self {
            registry,
            grpc,
            http,
            stop,
        }
    }

    /// The gRPC URL, e.g. `http://127.0.0.1:41234`.
    pub fn grpc_url(&self) -> String {
        format!("http://{}", self.grpc)
    }
}

impl Drop for InProcessService {
    fn drop(&mut self) {
        self.registry.shut_down();
        let _ = self.stop.send(true);
    }
}
