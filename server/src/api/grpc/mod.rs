//! The gRPC transport (tonic): `seamap.v1.Sessions`, `Ingest`, `Map` and `Navigation`, with the
//! standard health service and server reflection (v1 and v1alpha, so `grpcurl` works).

mod ingest;
mod map;
mod navigation;
mod sessions;
mod status;

use std::sync::Arc;

use seamap_proto::v1;
use tokio::net::TcpListener;

pub use ingest::IngestService;
pub use map::{EXPORT_CHUNK, MapService};
pub use navigation::NavigationService;
pub use sessions::SessionsService;

use crate::api::connection_limits::{ConnectionLimits, grpc_plaintext};
use crate::api::tls::TlsConfig;
use crate::auth::AuthPolicy;
use crate::session::SessionRegistry;
use tokio_stream::StreamExt;

/// Serves every seamap service on `listener` to the callers `auth` allows (health and
/// reflection to anyone), each connection bounded by `limits`, until `shutdown`
/// completes. Requests up to `max_message_bytes` are decoded (ingest items are checked
/// against their own limit). Clients' `grpc-timeout` deadlines are honoured.
pub async fn serve(
    listener: TcpListener,
    tls: Option<TlsConfig>,
    limits: ConnectionLimits,
    registry: Arc<SessionRegistry>,
    auth: Arc<AuthPolicy>,
    max_message_bytes: usize,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), tonic::transport::Error> {
    let (health, health_service) = tonic_health::server::health_reporter();
    health
        .set_serving::<v1::sessions_server::SessionsServer<SessionsService>>()
        .await;
    health
        .set_serving::<v1::ingest_server::IngestServer<IngestService>>()
        .await;
    health
        .set_serving::<v1::map_server::MapServer<MapService>>()
        .await;
    health
        .set_serving::<v1::navigation_server::NavigationServer<NavigationService>>()
        .await;
    let reflection_v1 = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(seamap_proto::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()
        .expect("the descriptor sets are valid");
    let reflection_v1alpha = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(seamap_proto::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1alpha()
        .expect("the descriptor sets are valid");
    let sessions = v1::sessions_server::SessionsServer::new(SessionsService::new(
        Arc::clone(&registry),
        Arc::clone(&auth),
    ));
    let ingest = v1::ingest_server::IngestServer::new(IngestService::new(
        Arc::clone(&registry),
        max_message_bytes,
        Arc::clone(&auth),
    ))
    .max_decoding_message_size(max_message_bytes + 1024);
    let navigation = v1::navigation_server::NavigationServer::new(NavigationService::new(
        Arc::clone(&registry),
        Arc::clone(&auth),
    ))
    .max_decoding_message_size(max_message_bytes);
    let map = v1::map_server::MapServer::new(MapService::new(registry, auth))
        .max_decoding_message_size(max_message_bytes);
    tracing::info!(address = %listener.local_addr().map_or_else(|e| e.to_string(), |a| a.to_string()), tls = tls.is_some(), "gRPC listening");
    let router = tonic::transport::Server::builder()
        .initial_stream_window_size(seamap_proto::STREAM_WINDOW)
        .initial_connection_window_size(2 * seamap_proto::STREAM_WINDOW)
        .max_concurrent_streams(limits.max_streams_per_connection)
        .http2_max_header_list_size(u32::try_from(limits.max_header_bytes).unwrap_or(u32::MAX))
        .http2_keepalive_interval(Some(limits.idle_timeout / 2))
        .http2_keepalive_timeout(Some(limits.idle_timeout / 2))
        .add_service(health_service)
        .add_service(reflection_v1)
        .add_service(reflection_v1alpha)
        .add_service(sessions)
        .add_service(ingest)
        .add_service(map)
        .add_service(navigation);
    match tls {
        None => {
            let incoming = tokio_stream::wrappers::ReceiverStream::new(grpc_plaintext(listener, limits))
                .map(|(stream, _)| Ok::<_, std::io::Error>(stream));
            router.serve_with_incoming_shutdown(incoming, shutdown).await
        }
        Some(tls) => {
            let incoming =
                tokio_stream::wrappers::ReceiverStream::new(crate::api::tls::incoming(listener, tls))
                    .map(|(stream, _)| Ok::<_, std::io::Error>(stream));
            router.serve_with_incoming_shutdown(incoming, shutdown).await
        }
    }
}
