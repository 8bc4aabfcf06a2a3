//! Zenoh queryables: the Map service's requests under `seamap/<session>/map/…`, and each
//! vehicle's `seamap/<session>/<vehicle>/held` (where a publisher resumes).

use std::sync::Arc;

use prost::Message;
use zenoh::handlers::FifoChannelHandler;
use zenoh::query::{Query, Queryable};

use crate::api::map_requests;
use crate::api::zenoh::keys;
use crate::api::zenoh::keys::MapQuery;
use crate::session::SessionRegistry;
use seamap_core::error::FieldError;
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
    Ok(match kind {
        MapQuery::Occupancy => {
            encoded(map_requests::occupancy(&session, &request(&payload, "OccupancyRequest")?).await)?
        }
        MapQuery::Box => {
            encoded(map_requests::voxels_in_box(&session, &request(&payload, "BoxRequest")?).await)?
        }
        MapQuery::Ray => encoded(map_requests::ray(&session, &request(&payload, "RayRequest")?).await)?,
        MapQuery::Statistics => map_requests::statistics(&session).await.encode_to_vec(),
        MapQuery::Clearance => {
            encoded(map_requests::clearance(&session, &request(&payload, "ClearanceRequest")?).await)?
        }
        MapQuery::CheckPath => {
            encoded(map_requests::check_path(&session, &request(&payload, "PathCheckRequest")?).await)?
        }
        MapQuery::OccupancyGrid => {
            let asked = request(&payload, "OccupancyGridRequest")?;
            encoded(map_requests::occupancy_grid(&session, &asked).await)?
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

/// The payload as the request message `what` names.
fn request<M: Message + Default>(payload: &[u8], what: &str) -> Result<M, String> {
    M::decode(payload).map_err(|e| format!("the payload is not a {what}: {e}"))
}

/// A Map request's answer encoded, or the text of its refusal.
fn encoded<M: Message>(answer: Result<M, FieldError>) -> Result<Vec<u8>, String> {
    answer.map(|m| m.encode_to_vec()).map_err(|e| e.to_string())
}
