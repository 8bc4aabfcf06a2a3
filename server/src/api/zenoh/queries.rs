//! Zenoh queryables: the Map service's requests under `seamap/<session>/map/…`, and each
//! vehicle's `seamap/<session>/<vehicle>/held` (where a publisher resumes).

use std::sync::Arc;

use prost::Message;
use seamap_proto::v1;
use zenoh::handlers::FifoChannelHandler;
use zenoh::query::{Query, Queryable};

use crate::api::map_requests;
use crate::api::zenoh::keys;
use crate::api::zenoh::keys::MapQuery;
use crate::session::SessionRegistry;
use seamap_core::formats::MapFormat;
use seamap_proto::convert::{export_format_to_wire, held_stamps_to_wire};

/// Answers queries until the queryable closes, each in its own task.
pub(super) async fn run(queryable: Queryable<FifoChannelHandler<Query>>, registry: Arc<SessionRegistry>) {
    while let Ok(query) = queryable.recv_async().await {
        let registry = Arc::clone(&registry);
        tokio::spawn(async move {
            let key = query.key_expr().as_str().to_owned();
            let answer = answer(&registry, &key, &query).await;
            let sent = match answer {
                Ok(bytes) => query.reply(query.key_expr().clone(), bytes).await,
                Err(message) => query.reply_err(message.into_bytes()).await,
            };
            if let Err(error) = sent {
                tracing::debug!(key, %error, "could not answer a Zenoh query");
            }
        });
    }
}

/// The encoded answer, or what was wrong.
async fn answer(registry: &SessionRegistry, key: &str, query: &Query) -> Result<Vec<u8>, String> {
    if let Some((session_id, vehicle_id)) = keys::parse_held(key) {
        let session = registry.get(session_id).map_err(|e| e.to_string())?;
        let vehicle = session.vehicle(vehicle_id).map_err(|e| e.to_string())?;
        return Ok(held_stamps_to_wire(&vehicle.held).encode_to_vec());
    }
    let Some((session_id, kind)) = keys::parse_map_query(key) else {
        return Err(format!(
            "{} is not a map query: ask seamap/<session>/map/{{occupancy,box,ray,statistics,clearance,check_path,occupancy_grid,export/<format>}}, without wildcards",
            seamap_core::error::shown(key)
        ));
    };
    let session = registry.get(session_id).map_err(|e| e.to_string())?;
    let payload = query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default();
    let undecodable = |what: &str, e: prost::DecodeError| format!("the payload is not a {what}: {e}");
    Ok(match kind {
        MapQuery::Occupancy => {
            let request = v1::OccupancyRequest::decode(payload.as_slice())
                .map_err(|e| undecodable("OccupancyRequest", e))?;
            map_requests::occupancy(&session, &request)
                .await
                .map_err(|e| e.to_string())?
                .encode_to_vec()
        }
        MapQuery::Box => {
            let request =
                v1::BoxRequest::decode(payload.as_slice()).map_err(|e| undecodable("BoxRequest", e))?;
            map_requests::voxels_in_box(&session, &request)
                .await
                .map_err(|e| e.to_string())?
                .encode_to_vec()
        }
        MapQuery::Ray => {
            let request =
                v1::RayRequest::decode(payload.as_slice()).map_err(|e| undecodable("RayRequest", e))?;
            map_requests::ray(&session, &request)
                .await
                .map_err(|e| e.to_string())?
                .encode_to_vec()
        }
        MapQuery::Statistics => map_requests::statistics(&session).await.encode_to_vec(),
        MapQuery::Clearance => {
            let request = v1::ClearanceRequest::decode(payload.as_slice())
                .map_err(|e| undecodable("ClearanceRequest", e))?;
            map_requests::clearance(&session, &request)
                .await
                .map_err(|e| e.to_string())?
                .encode_to_vec()
        }
        MapQuery::CheckPath => {
            let request = v1::PathCheckRequest::decode(payload.as_slice())
                .map_err(|e| undecodable("PathCheckRequest", e))?;
            map_requests::check_path(&session, &request)
                .await
                .map_err(|e| e.to_string())?
                .encode_to_vec()
        }
        MapQuery::OccupancyGrid => {
            let request = v1::OccupancyGridRequest::decode(payload.as_slice())
                .map_err(|e| undecodable("OccupancyGridRequest", e))?;
            map_requests::occupancy_grid(&session, &request)
                .await
                .map_err(|e| e.to_string())?
                .encode_to_vec()
        }
        MapQuery::Export(extension) => {
            let format = MapFormat::from_extension(extension)
                .ok_or_else(|| format!("export format {extension:?} is not one of ply, bt, pcd, smap"))?;
            map_requests::export(&session, export_format_to_wire(format) as i32)
                .await
                .map_err(|e| e.to_string())?
                .1
        }
    })
}
