//! `seamap.v1.Ingest`: the bidirectional sensor stream with acknowledgements.

use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;

use seamap_proto::v1;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tokio_stream::{Stream, StreamExt};
use tonic::{Request, Response, Status, Streaming};

use crate::api::grpc::status::caller;
use crate::api::{IngestStream, Progress};
use crate::auth::AuthPolicy;
use crate::session::SessionRegistry;
use seamap_proto::convert::refusal_reason_to_wire;

/// How often progress is sent while items complete.
const PROGRESS_EVERY: Duration = Duration::from_millis(20);

/// The Ingest service over a registry.
#[derive(Debug, Clone)]
pub struct IngestService {
    registry: Arc<SessionRegistry>,
    max_item_bytes: usize,
    auth: Arc<AuthPolicy>,
}

impl IngestService {
    /// Takes streams into the registry's sessions, refusing items over `max_item_bytes`
    /// and items for sessions the stream's token may not stream into.
    pub fn new(registry: Arc<SessionRegistry>, max_item_bytes: usize, auth: Arc<AuthPolicy>) -> Self {
        Self {
            registry,
            max_item_bytes,
            auth,
        }
    }
}

type Responses = Pin<Box<dyn Stream<Item = Result<v1::IngestResponse, Status>> + Send>>;

#[tonic::async_trait]
impl v1::ingest_server::Ingest for IngestService {
    type StreamStream = Responses;

    async fn stream(
        &self,
        request: Request<Streaming<v1::IngestRequest>>,
    ) -> Result<Response<Self::StreamStream>, Status> {
        let caller = caller(&self.auth, &request)?;
        let inbound = request.into_inner();
        let (responses, receiver) = mpsc::channel(16);
        let stream = IngestStream::new(Arc::clone(&self.registry), self.max_item_bytes, caller);
        let limit = self.max_item_bytes;
        tokio::spawn(run(stream, inbound, responses, self.registry.stopping(), limit));
        Ok(Response::new(Box::pin(ReceiverStream::new(receiver))))
    }
}

/// Serves one stream until the client ends its side, or the server stops: then the items
/// in flight are finished and the client gets its final answer.
async fn run(
    mut stream: IngestStream,
    mut inbound: Streaming<v1::IngestRequest>,
    responses: mpsc::Sender<Result<v1::IngestResponse, Status>>,
    mut stopping: tokio::sync::watch::Receiver<bool>,
    max_item_bytes: usize,
) {
    let mut tick = tokio::time::interval(PROGRESS_EVERY);
    loop {
        tokio::select! {
            item = inbound.next(), if stream.has_room() => match item {
                Some(Ok(request)) => stream.offer(request).await,
                Some(Err(status)) => {
                    // A request that could not be read (over the gRPC message limit, or
                    // cut off) ends the call with a status that says so, never with OK.
                    tracing::debug!(%status, "ingest stream ended: a request could not be read");
                    let _ = responses.send(Err(unreadable(&status, max_item_bytes))).await;
                    return;
                }
                None => break,
            },
            _ = stream.collect(), if stream.in_flight() > 0 => {}
            () = stopped(&mut stopping) => break,
            _ = tick.tick() => {
                if let Some(progress) = stream.progress()
                    && responses.send(Ok(progress_to_wire(progress))).await.is_err()
                {
                    return; // the client stopped listening
                }
            }
        }
    }
    if let Some(progress) = stream.progress() {
        let _ = responses.send(Ok(progress_to_wire(progress))).await;
    }
    let last = stream.finish().await;
    let _ = responses.send(Ok(progress_to_wire(last))).await;
}

/// The status that ends a stream whose next request could not be read.
fn unreadable(status: &Status, max_item_bytes: usize) -> Status {
    match status.code() {
        tonic::Code::OutOfRange | tonic::Code::ResourceExhausted => Status::resource_exhausted(format!(
            "an ingest request is larger than this server's gRPC limit ({} bytes: ingest.max_item_bytes + 1024); send items of at most {max_item_bytes} bytes ({})",
            max_item_bytes + 1024,
            status.message()
        )),
        _ => Status::new(
            status.code(),
            format!("the ingest stream broke: {}", status.message()),
        ),
    }
}

async fn stopped(stopping: &mut tokio::sync::watch::Receiver<bool>) {
    let _ = stopping.wait_for(|stop| *stop).await;
}

fn progress_to_wire(p: Progress) -> v1::IngestResponse {
    v1::IngestResponse {
        acked_through: p.acked_through,
        accepted: p.accepted,
        rejected: p.rejected,
        keyframes: p.keyframes,
        rejections: p
            .rejections
            .into_iter()
            .map(|r| v1::Rejection {
                sequence: r.sequence,
                vehicle_id: r.vehicle_id,
                reason: refusal_reason_to_wire(r.refusal.reason) as i32,
                message: r.refusal.message,
            })
            .collect(),
        r#final: p.last,
        map_version: p.map_version,
        duplicates: p.duplicates,
    }
}
