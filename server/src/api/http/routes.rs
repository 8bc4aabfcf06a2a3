//! The HTTP routes and their handlers.

use std::sync::Arc;

use axum::Json;
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde::Deserialize;
use serde_json::{Value, json};

use crate::api::http::error::{ApiError, JsonBody, no_route, wrong_method};
use crate::api::http::{AppState, json, metrics};
use crate::auth::{Caller, Need};
use crate::session::MappingSession;
use seamap_core::formats::{MapFormat, nav2_map};
use seamap_core::mapping::{GridRequest, MapEdit};
use seamap_proto::convert::nav_correction_from_wire;

pub(super) fn router(state: AppState) -> axum::Router {
    axum::Router::new()
        .route("/", get(super::viewer::index))
        .route("/viewer/{name}", get(super::viewer::asset))
        .route("/healthz", get(|| async { "ok\n" }))
        .route("/readyz", get(readyz))
        .route("/metrics", get(metrics_text))
        .route("/v1/sessions", get(list_sessions).post(create_session))
        .route("/v1/sessions/{id}", get(get_session).delete(delete_session))
        .route("/v1/sessions/{id}/close", post(close_session))
        .route("/v1/sessions/{id}/reset", post(reset_map))
        .route("/v1/sessions/{id}/clear_box", post(clear_box))
        .route("/v1/sessions/{id}/correct", post(correct_navigation))
        .route("/v1/sessions/{id}/vehicles", post(register_vehicle))
        .route("/v1/sessions/{id}/vehicles/{vehicle}/path", get(vehicle_path))
        .route("/v1/sessions/{id}/occupancy", post(occupancy))
        .route("/v1/sessions/{id}/box", post(voxels_in_box))
        .route("/v1/sessions/{id}/ray", post(ray))
        .route("/v1/sessions/{id}/clearance", post(clearance))
        .route("/v1/sessions/{id}/check_path", post(check_path))
        .route("/v1/sessions/{id}/statistics", get(statistics))
        .route("/v1/sessions/{id}/occupancy_grid", get(occupancy_grid))
        .route("/v1/sessions/{id}/export", get(export))
        .route("/v1/sessions/{id}/watch", get(super::watch::watch))
        .fallback(no_route)
        .method_not_allowed_fallback(wrong_method)
        .with_state(state)
}

/// Ready once every session in the data directory was recovered or found unrecoverable;
/// the unrecoverable ones are listed (with why) below `ready`, and the others serve.
async fn readyz(State(state): State<AppState>) -> Response {
    if state.readiness.is_ready() {
        let mut body = String::from("ready\n");
        for (id, reason) in state.registry.unrecoverable() {
            body.push_str(&format!("unrecoverable session {id:?}: {reason}\n"));
        }
        body.into_response()
    } else {
        (StatusCode::SERVICE_UNAVAILABLE, "starting\n").into_response()
    }
}

async fn metrics_text(State(state): State<AppState>, caller: Result<Caller, ApiError>) -> Response {
    if state.auth.metrics_need_token()
        && let Err(refused) = caller.and_then(|c| Ok(c.require(Need::Read("*"))?))
    {
        return refused.into_response();
    }
    (
        [(header::CONTENT_TYPE, "text/plain; version=0.0.4")],
        metrics::render(&state.registry),
    )
        .into_response()
}

fn session(state: &AppState, id: &str) -> Result<Arc<MappingSession>, ApiError> {
    Ok(state.registry.get(id)?)
}

/// The session, once the caller may read it.
fn readable(state: &AppState, caller: &Caller, id: &str) -> Result<Arc<MappingSession>, ApiError> {
    caller.require(Need::Read(id))?;
    session(state, id)
}

async fn session_json(session: &MappingSession) -> Value {
    json::session(&session.summary().await)
}

async fn list_sessions(State(state): State<AppState>, caller: Caller) -> Json<Value> {
    let mut sessions = Vec::new();
    for s in state.registry.list() {
        if caller.may(Need::Read(s.id())) {
            sessions.push(session_json(&s).await);
        }
    }
    Json(json!({ "sessions": sessions }))
}

async fn create_session(
    State(state): State<AppState>,
    caller: Caller,
    JsonBody(request): JsonBody<json::CreateSession>,
) -> Result<Response, ApiError> {
    caller.require(Need::Admin)?;
    let (id, spec) = request.into_spec()?;
    let session = state.registry.create(id.as_deref(), spec)?;
    Ok((StatusCode::CREATED, Json(session_json(&session).await)).into_response())
}

async fn get_session(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let session = readable(&state, &caller, &id)?;
    Ok(Json(session_json(&session).await))
}

async fn close_session(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    // No fields, but a JSON request all the same: a plain-text form post cannot close.
    JsonBody(_): JsonBody<serde::de::IgnoredAny>,
) -> Result<Json<Value>, ApiError> {
    caller.require(Need::Admin)?;
    let session = session(&state, &id)?;
    session.close().await?;
    Ok(Json(session_json(&session).await))
}

async fn reset_map(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    JsonBody(_): JsonBody<serde::de::IgnoredAny>,
) -> Result<Json<Value>, ApiError> {
    edit_map(&state, &caller, &id, MapEdit::Reset).await
}

async fn clear_box(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    JsonBody(request): JsonBody<json::ClearBox>,
) -> Result<Json<Value>, ApiError> {
    let edit = MapEdit::ClearBox {
        min: json::point(request.min),
        max: json::point(request.max),
    };
    edit_map(&state, &caller, &id, edit).await
}

/// Applies a vehicle's navigation correction for a caller that may write into the
/// session; answers once it is applied.
async fn correct_navigation(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    JsonBody(request): JsonBody<json::CorrectionJson>,
) -> Result<Json<Value>, ApiError> {
    caller.require(Need::Ingest(&id))?;
    let (vehicle_id, correction) = nav_correction_from_wire(Some(&request.to_wire()?))?;
    let report = session(&state, &id)?
        .correct_navigation(&vehicle_id, correction)
        .await?;
    Ok(Json(json!({
        "moved": report.moved,
        "map_version": report.map_version,
    })))
}

/// Applies an edit for a caller that may write into the session.
async fn edit_map(
    state: &AppState,
    caller: &Caller,
    id: &str,
    edit: MapEdit,
) -> Result<Json<Value>, ApiError> {
    caller.require(Need::Ingest(id))?;
    let report = session(state, id)?.edit_map(edit).await?;
    Ok(Json(json!({
        "map_version": report.version,
        "forgotten": report.changed.len(),
    })))
}

async fn delete_session(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    caller.require(Need::Admin)?;
    state.registry.delete(&id)?;
    Ok(StatusCode::NO_CONTENT)
}

async fn register_vehicle(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    JsonBody(request): JsonBody<json::RegisterVehicle>,
) -> Result<Response, ApiError> {
    caller.require(Need::Admin)?;
    let session = session(&state, &id)?;
    let alignment = request.alignment.transform().map_err(|e| e.within("alignment"))?;
    crate::api::registration::register_vehicle(
        &session,
        &request.vehicle_id,
        &request.rig_toml,
        alignment,
        &request.ros2_binding_toml,
    )
    .await?;
    Ok((StatusCode::CREATED, Json(session_json(&session).await)).into_response())
}

async fn occupancy(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    JsonBody(request): JsonBody<json::OccupancyQuery>,
) -> Result<Json<Value>, ApiError> {
    let session = readable(&state, &caller, &id)?;
    let points: Vec<_> = request.points.into_iter().map(json::point).collect();
    let answer = session.occupancy_at(points).await?;
    let estimates: Vec<Value> = answer.value.iter().map(json::estimate).collect();
    Ok(Json(
        json!({ "map_version": answer.version, "estimates": estimates }),
    ))
}

async fn voxels_in_box(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    JsonBody(request): JsonBody<json::BoxQueryJson>,
) -> Result<Json<Value>, ApiError> {
    let session = readable(&state, &caller, &id)?;
    let filter = request.filter()?;
    let answer = session
        .voxels_in_box(json::point(request.min), json::point(request.max), filter)
        .await?;
    let voxels: Vec<Value> = answer
        .value
        .iter()
        .map(|v| json::voxel(&v.centre, &v.estimate))
        .collect();
    Ok(Json(json!({ "map_version": answer.version, "voxels": voxels })))
}

async fn ray(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    JsonBody(request): JsonBody<json::RayQueryJson>,
) -> Result<Json<Value>, ApiError> {
    let session = readable(&state, &caller, &id)?;
    let answer = session
        .first_occupied_along_ray(
            json::point(request.origin),
            json::point(request.direction).coords,
            request.max_range_m,
        )
        .await?;
    Ok(Json(json::ray(&answer.value, answer.version)))
}

async fn clearance(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    JsonBody(request): JsonBody<json::ClearanceQuery>,
) -> Result<Json<Value>, ApiError> {
    let session = readable(&state, &caller, &id)?;
    let points: Vec<_> = request.points.into_iter().map(json::point).collect();
    let answer = session.clearance(points, request.obstacles.into()).await?;
    Ok(Json(json!({
        "map_version": answer.version,
        "max_distance_m": answer.value.max_distance,
        "clearances": answer.value.points.iter().map(json::clearance).collect::<Vec<Value>>(),
    })))
}

async fn check_path(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    JsonBody(request): JsonBody<json::PathCheckQuery>,
) -> Result<Json<Value>, ApiError> {
    let session = readable(&state, &caller, &id)?;
    let waypoints: Vec<_> = request.waypoints.into_iter().map(json::point).collect();
    let answer = session
        .check_path(waypoints, request.radius_m, request.obstacles.into())
        .await?;
    Ok(Json(json::path_check(&answer.value, answer.version)))
}

async fn vehicle_path(
    State(state): State<AppState>,
    caller: Caller,
    Path((id, vehicle)): Path<(String, String)>,
) -> Result<Json<Value>, ApiError> {
    let (rig, path) = readable(&state, &caller, &id)?.vehicle_path(&vehicle)?;
    Ok(Json(json::vehicle_path(&vehicle, &rig, &path)))
}

async fn statistics(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let (stats, resolution) = readable(&state, &caller, &id)?.statistics().await;
    Ok(Json(json::statistics(&stats, resolution)))
}

#[derive(Debug, Deserialize)]
struct ExportParams {
    format: String,
}

async fn export(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    Query(params): Query<ExportParams>,
) -> Result<Response, ApiError> {
    let session = readable(&state, &caller, &id)?;
    let format = MapFormat::from_extension(&params.format).ok_or_else(|| {
        ApiError::bad_request(format_args!(
            "format {:?} is not one of ply, bt, pcd, smap, mcap",
            params.format
        ))
    })?;
    let file = session.export(format).await;
    let disposition = format!("attachment; filename=\"{id}.{}\"", format.extension());
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_owned()),
            (header::CONTENT_DISPOSITION, disposition),
            (
                header::HeaderName::from_static("x-map-version"),
                file.version.to_string(),
            ),
        ],
        file.value,
    )
        .into_response())
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GridParams {
    z_min: f64,
    z_max: f64,
    resolution: Option<f64>,
    /// `x_min,y_min,x_max,y_max`, metres.
    area: Option<String>,
    /// `json` (the default), `pgm`, `png` or `yaml`.
    format: Option<String>,
    /// The image the YAML names [map.pgm].
    image: Option<String>,
}

async fn occupancy_grid(
    State(state): State<AppState>,
    caller: Caller,
    Path(id): Path<String>,
    Query(params): Query<GridParams>,
) -> Result<Response, ApiError> {
    let session = readable(&state, &caller, &id)?;
    let area = match &params.area {
        None => None,
        Some(text) => {
            let v: Vec<f64> = text
                .split(',')
                .map(|n| n.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| ApiError::bad_request("area: four numbers x_min,y_min,x_max,y_max"))?;
            let area: [f64; 4] = v
                .try_into()
                .map_err(|_| ApiError::bad_request("area: four numbers x_min,y_min,x_max,y_max"))?;
            Some(area)
        }
    };
    let request = GridRequest {
        z_min: params.z_min,
        z_max: params.z_max,
        resolution: params.resolution,
        area,
    };
    let grid = session.occupancy_grid(request).await?;
    let version = (
        header::HeaderName::from_static("x-map-version"),
        grid.version.to_string(),
    );
    let image = |content_type: &str, bytes: Vec<u8>| {
        (
            [(header::CONTENT_TYPE, content_type.to_owned()), version.clone()],
            bytes,
        )
            .into_response()
    };
    Ok(match params.format.as_deref().unwrap_or("json") {
        "json" => Json(json::occupancy_grid(&grid.value, grid.version)).into_response(),
        "pgm" => {
            let mut bytes = Vec::new();
            nav2_map::write_pgm(&mut bytes, &grid.value).expect("writing into memory");
            image("image/x-portable-graymap", bytes)
        }
        "png" => {
            let mut bytes = Vec::new();
            // A grid has at least one cell, so the encoder has nothing to refuse.
            nav2_map::write_png(&mut bytes, &grid.value).expect("a grid's PNG in memory");
            image("image/png", bytes)
        }
        "yaml" => {
            let name = params.image.as_deref().unwrap_or("map.pgm");
            image("application/yaml", nav2_map::yaml(&grid.value, name).into_bytes())
        }
        other => {
            return Err(ApiError::bad_request(format_args!(
                "format {other:?} is not one of json, pgm, png, yaml"
            )));
        }
    })
}
