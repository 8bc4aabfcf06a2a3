//! The channels the Foxglove server offers a caller: per session it may read,
//!
//! | topic                                   | schema                    | from                          |
//! |-----------------------------------------|---------------------------|-------------------------------|
//! | `/<session>/voxels`                     | `foxglove.SceneUpdate`    | the occupied voxels as cubes  |
//! | `/<session>/occupied`                   | `foxglove.PointCloud`     | their centres and probability |
//! | `/<session>/tf`                         | `foxglove.FrameTransform` | each vehicle's newest pose    |
//! | `/<session>/<vehicle>/sonar/horizontal` | `foxglove.RawImage`       | the newest horizontal ping    |
//! | `/<session>/<vehicle>/sonar/vertical`   | `foxglove.RawImage`       | the newest vertical ping      |
//!
//! A topic keeps its channel id for the server's life, on every connection (the protocol
//! lets clients cache schemas by id).

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use seamap_core::formats::foxglove_messages::FoxgloveSchema;
use seamap_core::sensors::SonarRole;

use crate::api::foxglove::protocol::Channel;
use crate::auth::{Caller, Need};
use crate::session::SessionRegistry;

/// What a channel carries.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub(super) enum Source {
    Voxels {
        session: Arc<str>,
    },
    Occupied {
        session: Arc<str>,
    },
    Poses {
        session: Arc<str>,
    },
    Sonar {
        session: Arc<str>,
        vehicle: Arc<str>,
        role: SonarRole,
    },
}

impl Source {
    pub(super) fn session(&self) -> &Arc<str> {
        match self {
            Self::Voxels { session }
            | Self::Occupied { session }
            | Self::Poses { session }
            | Self::Sonar { session, .. } => session,
        }
    }

    fn topic(&self) -> String {
        match self {
            Self::Voxels { session } => format!("/{session}/voxels"),
            Self::Occupied { session } => format!("/{session}/occupied"),
            Self::Poses { session } => format!("/{session}/tf"),
            Self::Sonar {
                session,
                vehicle,
                role,
            } => {
                let role = match role {
                    SonarRole::Horizontal => "horizontal",
                    SonarRole::Vertical => "vertical",
                };
                format!("/{session}/{vehicle}/sonar/{role}")
            }
        }
    }

    pub(super) fn schema(&self) -> FoxgloveSchema {
        match self {
            Self::Voxels { .. } => FoxgloveSchema::SceneUpdate,
            Self::Occupied { .. } => FoxgloveSchema::PointCloud,
            Self::Poses { .. } => FoxgloveSchema::FrameTransform,
            Self::Sonar { .. } => FoxgloveSchema::RawImage,
        }
    }
}

/// A session's map frame, the root of its transforms.
pub(super) fn map_frame(session: &str) -> String {
    format!("{session}/map")
}

/// A vehicle's frame.
pub(super) fn vehicle_frame(session: &str, vehicle: &str) -> String {
    format!("{session}/{vehicle}")
}

/// A schema's JSON Schema as text, made once for the server's life.
fn schema_text(schema: FoxgloveSchema) -> &'static str {
    static SCENE_UPDATE: OnceLock<String> = OnceLock::new();
    static POINT_CLOUD: OnceLock<String> = OnceLock::new();
    static FRAME_TRANSFORM: OnceLock<String> = OnceLock::new();
    static RAW_IMAGE: OnceLock<String> = OnceLock::new();
    let text = match schema {
        FoxgloveSchema::SceneUpdate => &SCENE_UPDATE,
        FoxgloveSchema::PointCloud => &POINT_CLOUD,
        FoxgloveSchema::FrameTransform => &FRAME_TRANSFORM,
        FoxgloveSchema::RawImage => &RAW_IMAGE,
    };
    text.get_or_init(|| schema.json_schema().to_string())
}

/// Channel ids by topic, shared by every connection.
#[derive(Debug, Default)]
pub(super) struct ChannelIds(Mutex<HashMap<String, u32>>);

impl ChannelIds {
    fn id(&self, topic: &str) -> u32 {
        let mut ids = self.0.lock().expect("channel ids lock");
        let next = u32::try_from(ids.len()).unwrap_or(u32::MAX);
        *ids.entry(topic.to_owned()).or_insert(next)
    }
}

/// The channels `caller` may see now, with what each carries, by id.
pub(super) fn visible(
    registry: &SessionRegistry,
    caller: &Caller,
    ids: &ChannelIds,
) -> HashMap<u32, (Channel, Source)> {
    let mut channels = HashMap::new();
    for session in registry.list() {
        if !caller.may(Need::Read(session.id())) {
            continue;
        }
        let id: Arc<str> = session.id().into();
        let mut sources = vec![
            Source::Voxels {
                session: Arc::clone(&id),
            },
            Source::Occupied {
                session: Arc::clone(&id),
            },
            Source::Poses {
                session: Arc::clone(&id),
            },
        ];
        for vehicle in session.vehicle_ids() {
            for role in [SonarRole::Horizontal, SonarRole::Vertical] {
                sources.push(Source::Sonar {
                    session: Arc::clone(&id),
                    vehicle: Arc::clone(&vehicle),
                    role,
                });
            }
        }
        for source in sources {
            let topic = source.topic();
            let schema = source.schema();
            let channel = Channel {
                id: ids.id(&topic),
                topic,
                encoding: "json",
                schema_name: schema.name(),
                schema: schema_text(schema),
                schema_encoding: "jsonschema",
            };
            channels.insert(channel.id, (channel, source));
        }
    }
    channels
}
