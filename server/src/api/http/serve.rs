//! The HTTP server's connections: hyper with seamap's connection limits (axum::serve sets
//! neither a header-read timeout nor a header size), HTTP/1 and HTTP/2, drained on stop.

use std::net::SocketAddr;

use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use hyper_util::server::conn::auto;
use hyper_util::server::graceful::GracefulShutdown;
use hyper_util::service::TowerToHyperService;
use tokio::io::{AsyncRead, AsyncWrite};
use tokio::sync::mpsc;

use crate::api::connection_limits::ConnectionLimits;
use crate::api::tls::PeerCertificate;

/// The subject CN of the client certificate a connection presented, for the handlers.
#[derive(Debug, Clone)]
pub(super) struct ClientCommonName(pub(super) Option<String>);

/// Serves `router` on each connection `incoming` yields until `shutdown` completes, then
/// lets open requests finish.
pub(super) async fn serve_connections<Io>(
    mut incoming: mpsc::Receiver<(Io, SocketAddr)>,
    router: axum::Router,
    limits: ConnectionLimits,
    shutdown: impl Future<Output = ()>,
) where
    Io: AsyncRead + AsyncWrite + PeerCertificate + Unpin + Send + 'static,
{
    let mut builder = auto::Builder::new(TokioExecutor::new());
    builder
        .http1()
        .timer(TokioTimer::new())
        .header_read_timeout(limits.header_read_timeout)
        // hyper's floor for its read buffer, which bounds a request's header block.
        .max_buf_size(limits.max_header_bytes.max(8192));
    builder
        .http2()
        .timer(TokioTimer::new())
        .max_header_list_size(u32::try_from(limits.max_header_bytes).unwrap_or(u32::MAX))
        .max_concurrent_streams(limits.max_streams_per_connection)
        .keep_alive_interval(limits.idle_timeout / 2)
        .keep_alive_timeout(limits.idle_timeout / 2);
    let graceful = GracefulShutdown::new();
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let (io, peer) = tokio::select! {
            accepted = incoming.recv() => match accepted {
                Some(accepted) => accepted,
                None => break,
            },
            () = &mut shutdown => break,
        };
        let identity = ClientCommonName(io.client_common_name());
        let service = TowerToHyperService::new(router.clone().layer(axum::Extension(identity)));
        let connection = builder
            .serve_connection_with_upgrades(TokioIo::new(io), service)
            .into_owned();
        let connection = graceful.watch(connection);
        tokio::spawn(async move {
            if let Err(error) = connection.await {
                tracing::debug!(%peer, %error, "HTTP connection ended");
            }
        });
    }
    drop(incoming);
    graceful.shutdown().await;
}
