//! `seamap.v1.Sessions`: create, inspect, close and delete sessions; register vehicles.

use std::sync::Arc;

use seamap_proto::v1;
use tonic::{Request, Response, Status};

use crate::api::grpc::status::{auth_status, caller, invalid, session_status};
use crate::api::registration::register_vehicle;
use crate::auth::{AuthPolicy, Need};
use crate::session::{MappingSession, SessionRegistry};
use seamap_proto::convert::{session_spec_from_wire, session_to_wire, transform_from_wire, vehicle_to_wire};

/// The Sessions service over a registry.
#[derive(Debug, Clone)]
pub struct SessionsService {
    registry: Arc<SessionRegistry>,
    auth: Arc<AuthPolicy>,
}

impl SessionsService {
    /// Serves the registry's sessions to the callers `auth` allows.
    pub fn new(registry: Arc<SessionRegistry>, auth: Arc<AuthPolicy>) -> Self {
        Self { registry, auth }
    }

    fn session(&self, id: &str) -> Result<Arc<MappingSession>, Status> {
        self.registry.get(id).map_err(session_status)
    }

    /// Refuses the request unless its caller may do what `need` asks.
    fn allow<T>(&self, request: &Request<T>, need: Need<'_>) -> Result<(), Status> {
        caller(&self.auth, request)?.require(need).map_err(auth_status)
    }
}

/// A session's info message.
pub(crate) async fn session_info(session: &MappingSession) -> v1::SessionInfo {
    session_to_wire(&session.summary().await)
}

#[tonic::async_trait]
impl v1::sessions_server::Sessions for SessionsService {
    async fn create_session(
        &self,
        request: Request<v1::CreateSessionRequest>,
    ) -> Result<Response<v1::SessionInfo>, Status> {
        self.allow(&request, Need::Admin)?;
        let request = request.into_inner();
        let spec = session_spec_from_wire(request.spec.as_ref()).map_err(invalid)?;
        let id = (!request.session_id.is_empty()).then_some(request.session_id.as_str());
        let session = self.registry.create(id, spec).map_err(session_status)?;
        Ok(Response::new(session_info(&session).await))
    }

    async fn get_session(
        &self,
        request: Request<v1::SessionRequest>,
    ) -> Result<Response<v1::SessionInfo>, Status> {
        self.allow(&request, Need::Read(&request.get_ref().session_id))?;
        let session = self.session(&request.into_inner().session_id)?;
        Ok(Response::new(session_info(&session).await))
    }

    async fn list_sessions(
        &self,
        request: Request<v1::ListSessionsRequest>,
    ) -> Result<Response<v1::ListSessionsResponse>, Status> {
        // Only the sessions the caller may read are listed.
        let caller = caller(&self.auth, &request)?;
        let mut sessions = Vec::new();
        for session in self.registry.list() {
            if caller.may(Need::Read(session.id())) {
                sessions.push(session_info(&session).await);
            }
        }
        Ok(Response::new(v1::ListSessionsResponse { sessions }))
    }

    async fn close_session(
        &self,
        request: Request<v1::SessionRequest>,
    ) -> Result<Response<v1::SessionInfo>, Status> {
        self.allow(&request, Need::Admin)?;
        let session = self.session(&request.into_inner().session_id)?;
        session.close().await.map_err(session_status)?;
        Ok(Response::new(session_info(&session).await))
    }

    async fn delete_session(
        &self,
        request: Request<v1::SessionRequest>,
    ) -> Result<Response<v1::DeleteSessionResponse>, Status> {
        self.allow(&request, Need::Admin)?;
        self.registry
            .delete(&request.into_inner().session_id)
            .map_err(session_status)?;
        Ok(Response::new(v1::DeleteSessionResponse {}))
    }

    type ExportRecordingStream = super::map::Chunks;

    async fn export_recording(
        &self,
        request: Request<v1::RecordingRequest>,
    ) -> Result<Response<Self::ExportRecordingStream>, Status> {
        self.allow(&request, Need::Read(&request.get_ref().session_id))?;
        let request = request.into_inner();
        let session = self.session(&request.session_id)?;
        let file = session
            .export_recording(&request.vehicle_id)
            .await
            .map_err(session_status)?;
        Ok(Response::new(super::map::chunked(session.map_version(), file)))
    }

    async fn register_vehicle(
        &self,
        request: Request<v1::RegisterVehicleRequest>,
    ) -> Result<Response<v1::VehicleInfo>, Status> {
        self.allow(&request, Need::Admin)?;
        let request = request.into_inner();
        let session = self.session(&request.session_id)?;
        let alignment =
            transform_from_wire(request.alignment.as_ref()).map_err(|e| invalid(e.within("alignment")))?;
        let vehicle = register_vehicle(
            &session,
            &request.vehicle_id,
            &request.rig_toml,
            alignment,
            &request.ros2_binding_toml,
        )
        .await
        .map_err(session_status)?;
        Ok(Response::new(vehicle_to_wire(&vehicle)))
    }
}
