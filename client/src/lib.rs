//! seamap's Rust client: one [`SeamapClient`] over a gRPC channel for sessions, vehicles,
//! ingest, queries, exports and deltas; [`ingest`], the sending half of the ingest
//! protocol (numbering, pacing, acknowledgements); a Zenoh peer of one server
//! ([`zenoh_peer`]) and a minimal HTTP client ([`http`]). The `seamap` CLI is built on it,
//! and prints its errors through [`error_text`].
//!
//! What it may depend on: `seamap-proto`, `seamap-core`, `seamap-sim` (the CLI's `sim`,
//! `demo` and `eval`) and `seamap-segmentation` (local `eval --segmentation`), tonic,
//! zenoh; never `seamap-server` (a test checks the dependency tree), so a client builds
//! without the service.
//!
//! ```no_run
//! # async fn example() -> anyhow::Result<()> {
//! use seamap_core::geometry::Point;
//! let mut client = seamap_client::SeamapClient::connect("http://127.0.0.1:50051").await?;
//! let answer = client.occupancy_at("demo", &[Point::new(1.99, 0.0, -0.39)]).await?;
//! println!("map version {}: {:?}", answer.map_version, answer.voxels);
//! # Ok(()) }
//! ```

pub mod error_text;
pub mod http;
pub mod ingest;

use crate::ingest::{StreamOptions, StreamReport, stream_messages};
use anyhow::Context;
use seamap_core::geometry::Point;
use seamap_proto::v1;
use tonic::metadata::{AsciiMetadataValue, MetadataValue};
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Channel, Endpoint};

/// Adds `authorization: Bearer <token>` to every call (nothing without a token).
#[derive(Debug, Clone, Default)]
pub struct Bearer(Option<AsciiMetadataValue>);

impl Bearer {
    /// The header for `token` (`smk_…`, from `seamap-server token create`).
    pub fn new(token: &str) -> anyhow::Result<Self> {
        let value: AsciiMetadataValue = MetadataValue::try_from(format!("Bearer {}", token.trim()))
            .context("the token must be printable ASCII")?;
        Ok(Self(Some(value)))
    }
}

impl tonic::service::Interceptor for Bearer {
    fn call(&mut self, mut request: tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> {
        if let Some(value) = &self.0 {
            request.metadata_mut().insert("authorization", value.clone());
        }
        Ok(request)
    }
}

/// A channel whose calls carry the client's token.
pub type AuthChannel = InterceptedService<Channel, Bearer>;

/// How a Zenoh peer logs in to the endpoint it connects to (docs/security.md): Zenoh's
/// own user and password, and for a `tls/` endpoint the CAs to trust.
#[derive(Debug, Clone, Default)]
pub struct ZenohLogin {
    /// User and password, as in the server's `zenoh.auth.users_file`.
    pub user: Option<(String, String)>,
    /// Certificate authorities (PEM) for a `tls/` endpoint's certificate.
    pub ca: Option<std::path::PathBuf>,
}

/// A Zenoh peer that connects to a server's endpoint (e.g. `tcp/127.0.0.1:7447`) only.
pub async fn zenoh_peer(endpoint: &str, login: &ZenohLogin) -> anyhow::Result<zenoh::Session> {
    let mut config = zenoh::Config::default();
    let fail = |e| anyhow::anyhow!("Zenoh configuration for {endpoint}: {e}");
    let json = |value: &str| serde_json::Value::from(value).to_string();
    config.insert_json5("mode", r#""peer""#).map_err(fail)?;
    config
        .insert_json5("connect/endpoints", &serde_json::to_string(&[endpoint])?)
        .map_err(fail)?;
    config
        .insert_json5("scouting/multicast/enabled", "false")
        .map_err(fail)?;
    if let Some((user, password)) = &login.user {
        config
            .insert_json5("transport/auth/usrpwd/user", &json(user))
            .map_err(fail)?;
        config
            .insert_json5("transport/auth/usrpwd/password", &json(password))
            .map_err(fail)?;
    }
    if let Some(ca) = &login.ca {
        config
            .insert_json5(
                "transport/link/tls/root_ca_certificate",
                &json(&ca.display().to_string()),
            )
            .map_err(fail)?;
    }
    zenoh::open(config)
        .await
        .map_err(|e| anyhow::anyhow!("joining Zenoh at {endpoint}: {e}"))
}

/// The largest answer accepted (exports come in chunks; boxes of many voxels may be big).
const MAX_ANSWER_BYTES: usize = 256 << 20;

/// A connection to a seamap server.
#[derive(Debug, Clone)]
pub struct SeamapClient {
    channel: Channel,
    bearer: Bearer,
}

impl SeamapClient {
    /// Connects to a server's gRPC address, e.g. `http://127.0.0.1:50051`.
    pub async fn connect(url: &str) -> anyhow::Result<Self> {
        Self::connect_with(url, None).await
    }

    /// Connects over TLS (`https://host:port`), trusting the certificate authorities in
    /// `ca_pem` (PEM) for the server's certificate.
    pub async fn connect_tls(url: &str, ca_pem: &[u8]) -> anyhow::Result<Self> {
        let tls = tonic::transport::ClientTlsConfig::new()
            .ca_certificate(tonic::transport::Certificate::from_pem(ca_pem));
        Self::connect_with(url, Some(tls)).await
    }

    async fn connect_with(url: &str, tls: Option<tonic::transport::ClientTlsConfig>) -> anyhow::Result<Self> {
        let window = seamap_proto::STREAM_WINDOW;
        let mut endpoint =
            Endpoint::from_shared(url.to_owned()).with_context(|| format!("server URL {url:?}"))?;
        if let Some(tls) = tls {
            endpoint = endpoint
                .tls_config(tls)
                .with_context(|| format!("TLS for {url}"))?;
        }
        let channel = endpoint
            .initial_stream_window_size(window)
            .initial_connection_window_size(2 * window)
            .connect()
            .await
            .with_context(|| format!("connecting to {url}"))?;
        Ok(Self {
            channel,
            bearer: Bearer::default(),
        })
    }

    /// The same connection, its calls carrying `authorization: Bearer <token>` (a server
    /// with authentication on refuses calls without one: docs/security.md).
    pub fn with_token(self, token: &str) -> anyhow::Result<Self> {
        Ok(Self {
            bearer: Bearer::new(token)?,
            ..self
        })
    }

    /// The channel with the client's token, for generated clients of services this type
    /// does not wrap (`IngestClient::new(client.channel())`).
    pub fn channel(&self) -> AuthChannel {
        InterceptedService::new(self.channel.clone(), self.bearer.clone())
    }

    fn sessions(&self) -> v1::sessions_client::SessionsClient<AuthChannel> {
        v1::sessions_client::SessionsClient::new(self.channel())
    }

    fn map(&self) -> v1::map_client::MapClient<AuthChannel> {
        v1::map_client::MapClient::new(self.channel()).max_decoding_message_size(MAX_ANSWER_BYTES)
    }

    /// Creates a session; an empty id lets the server choose.
    pub async fn create_session(
        &mut self,
        session_id: &str,
        spec: v1::SessionSpec,
    ) -> anyhow::Result<v1::SessionInfo> {
        let request = v1::CreateSessionRequest {
            session_id: session_id.into(),
            spec: Some(spec),
        };
        Ok(self.sessions().create_session(request).await?.into_inner())
    }

    /// Every session.
    pub async fn list_sessions(&mut self) -> anyhow::Result<Vec<v1::SessionInfo>> {
        let request = v1::ListSessionsRequest {};
        Ok(self
            .sessions()
            .list_sessions(request)
            .await?
            .into_inner()
            .sessions)
    }

    /// One session.
    pub async fn get_session(&mut self, session_id: &str) -> anyhow::Result<v1::SessionInfo> {
        let request = v1::SessionRequest {
            session_id: session_id.into(),
        };
        Ok(self.sessions().get_session(request).await?.into_inner())
    }

    /// Closes a session to ingest; what its vehicles buffered is mapped first.
    pub async fn close_session(&mut self, session_id: &str) -> anyhow::Result<v1::SessionInfo> {
        let request = v1::SessionRequest {
            session_id: session_id.into(),
        };
        Ok(self.sessions().close_session(request).await?.into_inner())
    }

    /// Deletes a session and its map.
    pub async fn delete_session(&mut self, session_id: &str) -> anyhow::Result<()> {
        let request = v1::SessionRequest {
            session_id: session_id.into(),
        };
        self.sessions().delete_session(request).await?;
        Ok(())
    }

    /// One vehicle's items in a session that keeps its raw data, as an `SMREC001`
    /// recording's bytes.
    pub async fn export_recording(&mut self, session_id: &str, vehicle_id: &str) -> anyhow::Result<Vec<u8>> {
        let request = v1::RecordingRequest {
            session_id: session_id.into(),
            vehicle_id: vehicle_id.into(),
        };
        let mut chunks = self.sessions().export_recording(request).await?.into_inner();
        let mut bytes = Vec::new();
        while let Some(chunk) = chunks.message().await? {
            bytes.extend_from_slice(&chunk.data);
        }
        Ok(bytes)
    }

    /// Registers a vehicle with its rig file's text and `T_map_odom`.
    pub async fn register_vehicle(
        &mut self,
        session_id: &str,
        vehicle_id: &str,
        rig_toml: &str,
        alignment: Option<v1::Transform>,
    ) -> anyhow::Result<v1::VehicleInfo> {
        self.register(v1::RegisterVehicleRequest {
            session_id: session_id.into(),
            vehicle_id: vehicle_id.into(),
            rig_toml: rig_toml.into(),
            alignment,
            ros2_binding_toml: String::new(),
        })
        .await
    }

    /// Registers a vehicle as the request says (its ROS 2 binding too).
    pub async fn register(&mut self, request: v1::RegisterVehicleRequest) -> anyhow::Result<v1::VehicleInfo> {
        Ok(self.sessions().register_vehicle(request).await?.into_inner())
    }

    /// Streams sensor messages into a session and waits for the final acknowledgement.
    pub async fn stream<I>(
        &self,
        session_id: &str,
        messages: I,
        options: impl Into<StreamOptions>,
        progress: impl FnMut(&v1::IngestResponse),
    ) -> anyhow::Result<StreamReport>
    where
        I: IntoIterator<Item = v1::SensorMessage> + Send + 'static,
        I::IntoIter: Send,
    {
        Ok(stream_messages(self.channel(), session_id, messages, options.into(), progress).await?)
    }

    /// The estimate at each point.
    pub async fn occupancy_at(
        &mut self,
        session_id: &str,
        points: &[Point],
    ) -> anyhow::Result<v1::OccupancyResponse> {
        let request = v1::OccupancyRequest {
            session_id: session_id.into(),
            xyz_m: points.iter().flat_map(|p| [p.x, p.y, p.z]).collect(),
        };
        Ok(self.map().occupancy_at(request).await?.into_inner())
    }

    /// The voxels with data in a box, of the states asked for (none: occupied).
    pub async fn voxels_in_box(&mut self, request: v1::BoxRequest) -> anyhow::Result<v1::BoxResponse> {
        Ok(self.map().voxels_in_box(request).await?.into_inner())
    }

    /// The first occupied voxel along a ray.
    pub async fn first_occupied_along_ray(
        &mut self,
        request: v1::RayRequest,
    ) -> anyhow::Result<v1::RayResponse> {
        Ok(self.map().first_occupied_along_ray(request).await?.into_inner())
    }

    /// Applies a map edit (forgets the whole map or a box of it); the map's version then
    /// and how many voxels were forgotten.
    pub async fn edit_map(
        &mut self,
        session_id: &str,
        edit: v1::MapEdit,
    ) -> anyhow::Result<v1::EditMapResponse> {
        let request = v1::EditMapRequest {
            session_id: session_id.into(),
            edit: Some(edit),
        };
        Ok(self.map().edit_map(request).await?.into_inner())
    }

    /// Applies a vehicle's navigation correction (a corrected trajectory, or a new
    /// `T_map_odom` from a time on); how many keyframes moved and the map's version once
    /// they all are (docs/corrections.md).
    pub async fn correct_navigation(
        &mut self,
        session_id: &str,
        correction: v1::NavigationCorrection,
    ) -> anyhow::Result<v1::CorrectNavigationResponse> {
        let request = v1::CorrectNavigationRequest {
            session_id: session_id.into(),
            correction: Some(correction),
        };
        let mut navigation = v1::navigation_client::NavigationClient::new(self.channel())
            .max_decoding_message_size(MAX_ANSWER_BYTES);
        Ok(navigation.correct_navigation(request).await?.into_inner())
    }

    /// Each point's clearance: the distance from its voxel's centre to the nearest
    /// obstacle's (docs/planning.md).
    pub async fn clearance(
        &mut self,
        session_id: &str,
        points: &[Point],
        obstacles: v1::Obstacles,
    ) -> anyhow::Result<v1::ClearanceResponse> {
        let request = v1::ClearanceRequest {
            session_id: session_id.into(),
            xyz_m: points.iter().flat_map(|p| [p.x, p.y, p.z]).collect(),
            obstacles: obstacles as i32,
        };
        Ok(self.map().clearance(request).await?.into_inner())
    }

    /// Whether the tube of `radius` metres around the polyline `waypoints` is free.
    pub async fn check_path(
        &mut self,
        session_id: &str,
        waypoints: &[Point],
        radius: f64,
        obstacles: v1::Obstacles,
    ) -> anyhow::Result<v1::PathCheckResponse> {
        let request = v1::PathCheckRequest {
            session_id: session_id.into(),
            waypoints_xyz_m: waypoints.iter().flat_map(|p| [p.x, p.y, p.z]).collect(),
            radius_m: radius,
            obstacles: obstacles as i32,
        };
        Ok(self.map().check_path(request).await?.into_inner())
    }

    /// A depth band's 2-D occupancy grid.
    pub async fn occupancy_grid(
        &mut self,
        request: v1::OccupancyGridRequest,
    ) -> anyhow::Result<v1::OccupancyGrid> {
        Ok(self.map().get_occupancy_grid(request).await?.into_inner())
    }

    /// Counts and bounds of a session's map.
    pub async fn statistics(&mut self, session_id: &str) -> anyhow::Result<v1::MapStatistics> {
        let request = v1::StatisticsRequest {
            session_id: session_id.into(),
        };
        Ok(self.map().statistics(request).await?.into_inner())
    }

    /// A session's map as a file: its map version and bytes.
    pub async fn export(
        &mut self,
        session_id: &str,
        format: v1::ExportFormat,
    ) -> anyhow::Result<(u64, Vec<u8>)> {
        let request = v1::ExportRequest {
            session_id: session_id.into(),
            format: format as i32,
        };
        let mut chunks = self.map().export(request).await?.into_inner();
        let (mut version, mut bytes) = (0, Vec::new());
        while let Some(chunk) = chunks.message().await? {
            version = chunk.map_version;
            if bytes.is_empty() {
                bytes.reserve(usize::try_from(chunk.total_bytes).unwrap_or(0));
            }
            bytes.extend_from_slice(&chunk.data);
        }
        Ok((version, bytes))
    }

    /// The session's changes after `from_version` (0: the whole map first).
    pub async fn watch(
        &mut self,
        session_id: &str,
        from_version: u64,
    ) -> anyhow::Result<tonic::Streaming<v1::MapDelta>> {
        let request = v1::WatchRequest {
            session_id: session_id.into(),
            from_version,
            ..Default::default()
        };
        Ok(self.map().watch(request).await?.into_inner())
    }

    /// The session's changes with those of its clearance field to `obstacles`: the whole
    /// map and field first, then each delta with the field's changes.
    pub async fn watch_clearance(
        &mut self,
        session_id: &str,
        obstacles: v1::Obstacles,
    ) -> anyhow::Result<tonic::Streaming<v1::MapDelta>> {
        let request = v1::WatchRequest {
            session_id: session_id.into(),
            clearance: true,
            clearance_obstacles: obstacles as i32,
            ..Default::default()
        };
        Ok(self.map().watch(request).await?.into_inner())
    }
}
