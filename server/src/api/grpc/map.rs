//! `seamap.v1.Map`: queries, exports in chunks, and the stream of deltas.

use std::pin::Pin;
use std::sync::Arc;

use nalgebra::Vector3;
use seamap_proto::v1;
use tokio::sync::mpsc;
use tokio_stream::Stream;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status};

use crate::api::grpc::status::{invalid, session_status};
use crate::session::{MappingSession, SessionRegistry};
use crate::wire::{
    delta_to_wire, export_format_from_wire, map_stats_to_wire, point_from_wire, points_from_columns,
    ray_to_wire, state_filter_from_wire, voxel_columns,
};

/// Bytes per export chunk.
pub const EXPORT_CHUNK: usize = 64 * 1024;

/// The Map service over a registry.
#[derive(Debug, Clone)]
pub struct MapService {
    registry: Arc<SessionRegistry>,
}

impl MapService {
    /// Answers for the registry's sessions.
    pub fn new(registry: Arc<SessionRegistry>) -> Self {
        Self { registry }
    }

    fn session(&self, id: &str) -> Result<Arc<MappingSession>, Status> {
        self.registry.get(id).map_err(session_status)
    }
}

type Chunks = Pin<Box<dyn Stream<Item = Result<v1::ExportChunk, Status>> + Send>>;
type Deltas = Pin<Box<dyn Stream<Item = Result<v1::MapDelta, Status>> + Send>>;

#[tonic::async_trait]
impl v1::map_server::Map for MapService {
    async fn occupancy_at(
        &self,
        request: Request<v1::OccupancyRequest>,
    ) -> Result<Response<v1::OccupancyResponse>, Status> {
        let request = request.into_inner();
        let session = self.session(&request.session_id)?;
        let points = points_from_columns("xyz_m", &request.xyz_m).map_err(invalid)?;
        let answer = session.occupancy_at(points.clone()).await.map_err(invalid)?;
        Ok(Response::new(v1::OccupancyResponse {
            map_version: answer.version,
            voxels: Some(voxel_columns(points.iter().zip(&answer.value))),
        }))
    }

    async fn voxels_in_box(
        &self,
        request: Request<v1::BoxRequest>,
    ) -> Result<Response<v1::BoxResponse>, Status> {
        let request = request.into_inner();
        let session = self.session(&request.session_id)?;
        let filter = state_filter_from_wire(request.occupied, request.free, request.unknown);
        let (min, max) = (
            point_from_wire(request.min.as_ref()),
            point_from_wire(request.max.as_ref()),
        );
        let answer = session.voxels_in_box(min, max, filter).await.map_err(invalid)?;
        Ok(Response::new(v1::BoxResponse {
            map_version: answer.version,
            voxels: Some(voxel_columns(
                answer.value.iter().map(|v| (&v.centre, &v.estimate)),
            )),
        }))
    }

    async fn first_occupied_along_ray(
        &self,
        request: Request<v1::RayRequest>,
    ) -> Result<Response<v1::RayResponse>, Status> {
        let request = request.into_inner();
        let session = self.session(&request.session_id)?;
        let origin = point_from_wire(request.origin.as_ref());
        let direction: Vector3<f64> = point_from_wire(request.direction.as_ref()).coords;
        let answer = session
            .first_occupied_along_ray(origin, direction, request.max_range_m)
            .await
            .map_err(invalid)?;
        Ok(Response::new(ray_to_wire(&answer.value, answer.version)))
    }

    async fn statistics(
        &self,
        request: Request<v1::StatisticsRequest>,
    ) -> Result<Response<v1::MapStatistics>, Status> {
        let session = self.session(&request.into_inner().session_id)?;
        let (stats, resolution) = session.statistics().await;
        Ok(Response::new(map_stats_to_wire(&stats, resolution)))
    }

    type ExportStream = Chunks;

    async fn export(
        &self,
        request: Request<v1::ExportRequest>,
    ) -> Result<Response<Self::ExportStream>, Status> {
        let request = request.into_inner();
        let session = self.session(&request.session_id)?;
        let format = export_format_from_wire(request.format).map_err(invalid)?;
        let file = session.export(format).await;
        let (version, total) = (file.version, file.value.len() as u64);
        let chunks: Vec<_> = file
            .value
            .chunks(EXPORT_CHUNK)
            .map(|data| {
                Ok(v1::ExportChunk {
                    map_version: version,
                    total_bytes: total,
                    data: data.to_vec(),
                })
            })
            .collect();
        Ok(Response::new(Box::pin(tokio_stream::iter(chunks))))
    }

    type WatchStream = Deltas;

    async fn watch(&self, request: Request<v1::WatchRequest>) -> Result<Response<Self::WatchStream>, Status> {
        let request = request.into_inner();
        let session = self.session(&request.session_id)?;
        let mut watch = session.watch(request.from_version).await;
        let (deltas, receiver) = mpsc::channel(4);
        tokio::spawn(async move {
            while let Some(delta) = watch.next().await {
                if deltas.send(Ok(delta_to_wire(&delta))).await.is_err() {
                    return; // the watcher went away
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(receiver))))
    }
}
