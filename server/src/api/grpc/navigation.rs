//! `seamap.v1.Navigation`: corrections of a vehicle's navigation, re-integrated into its
//! session's map.

use std::sync::Arc;

use seamap_proto::v1;
use tonic::{Request, Response, Status};

use crate::api::grpc::status::{auth_status, caller, session_status};
use crate::api::map_requests;
use crate::auth::{AuthPolicy, Need};
use crate::session::SessionRegistry;

/// The Navigation service over a registry.
#[derive(Debug, Clone)]
pub struct NavigationService {
    registry: Arc<SessionRegistry>,
    auth: Arc<AuthPolicy>,
}

impl NavigationService {
    /// Answers for the registry's sessions, to the callers `auth` allows.
    pub fn new(registry: Arc<SessionRegistry>, auth: Arc<AuthPolicy>) -> Self {
        Self { registry, auth }
    }
}

#[tonic::async_trait]
impl v1::navigation_server::Navigation for NavigationService {
    async fn correct_navigation(
        &self,
        request: Request<v1::CorrectNavigationRequest>,
    ) -> Result<Response<v1::CorrectNavigationResponse>, Status> {
        let id = &request.get_ref().session_id;
        caller(&self.auth, &request)?
            .require(Need::Ingest(id))
            .map_err(auth_status)?;
        let session = self.registry.get(id).map_err(session_status)?;
        let answer = map_requests::correct_navigation(&session, request.get_ref())
            .await
            .map_err(session_status)?;
        Ok(Response::new(answer))
    }
}
