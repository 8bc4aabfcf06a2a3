//! Foxglove's WebSocket protocol, `foxglove.websocket.v1`: the JSON messages a server
//! sends (`serverInfo`, `status`, `advertise`, `unadvertise`), the binary Message Data
//! frame, and the two client requests this server takes (`subscribe`, `unsubscribe`).
//! Integers in binary frames are little-endian.

use serde::{Deserialize, Serialize};
use serde_json::json;

/// The subprotocol a client must offer.
pub(super) const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// Binary opcode of a Message Data frame.
const MESSAGE_DATA: u8 = 0x01;

/// A channel as `advertise` lists it: every one JSON-encoded, its schema a JSON Schema.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub(super) struct Channel {
    pub(super) id: u32,
    pub(super) topic: String,
    pub(super) encoding: &'static str,
    pub(super) schema_name: &'static str,
    pub(super) schema: &'static str,
    pub(super) schema_encoding: &'static str,
}

/// `status` levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Level {
    Warning = 1,
    Error = 2,
}

/// `serverInfo`: no optional capability (clients publish nothing, there are no
/// parameters, services or time messages).
pub(super) fn server_info(session_id: &str) -> String {
    json!({
        "op": "serverInfo",
        "name": concat!("seamap ", env!("CARGO_PKG_VERSION")),
        "capabilities": [],
        "metadata": {},
        "sessionId": session_id,
    })
    .to_string()
}

pub(super) fn advertise(channels: &[&Channel]) -> String {
    json!({ "op": "advertise", "channels": channels }).to_string()
}

pub(super) fn unadvertise(channel_ids: &[u32]) -> String {
    json!({ "op": "unadvertise", "channelIds": channel_ids }).to_string()
}

pub(super) fn status(level: Level, message: &str) -> String {
    json!({ "op": "status", "level": level as u8, "message": message }).to_string()
}

/// A Message Data frame: opcode, subscription id, receive time (ns), payload.
pub(super) fn message_data(subscription_id: u32, receive_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut frame = Vec::with_capacity(13 + payload.len());
    frame.push(MESSAGE_DATA);
    frame.extend_from_slice(&subscription_id.to_le_bytes());
    frame.extend_from_slice(&receive_ns.to_le_bytes());
    frame.extend_from_slice(payload);
    frame
}

/// One subscription a client asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "camelCase", deny_unknown_fields)]
pub(super) struct Subscription {
    pub(super) id: u32,
    pub(super) channel_id: u32,
}

/// What a client asks.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(tag = "op", rename_all = "camelCase", rename_all_fields = "camelCase")]
pub(super) enum Request {
    Subscribe { subscriptions: Vec<Subscription> },
    Unsubscribe { subscription_ids: Vec<u32> },
}

/// Why a client's text message was not taken.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub(super) enum ProtocolError {
    #[error("not a JSON object with an \"op\": {0}")]
    NotJson(String),
    #[error("op {0:?} needs a capability this server does not offer (it takes subscribe and unsubscribe)")]
    Unsupported(String),
    #[error("{op}: {problem}")]
    Malformed { op: String, problem: String },
}

/// A client's text message.
pub(super) fn parse_request(text: &str) -> Result<Request, ProtocolError> {
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| ProtocolError::NotJson(e.to_string()))?;
    let Some(op) = value.get("op").and_then(serde_json::Value::as_str) else {
        return Err(ProtocolError::NotJson("no \"op\" string".into()));
    };
    let op = op.to_owned();
    if !matches!(op.as_str(), "subscribe" | "unsubscribe") {
        return Err(ProtocolError::Unsupported(op));
    }
    serde_json::from_value(value).map_err(|e| ProtocolError::Malformed {
        op,
        problem: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_parse_and_bad_ones_are_named() {
        assert_eq!(
            parse_request(
                r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":3},{"id":1,"channelId":5}]}"#
            ),
            Ok(Request::Subscribe {
                subscriptions: vec![
                    Subscription { id: 0, channel_id: 3 },
                    Subscription { id: 1, channel_id: 5 }
                ]
            })
        );
        assert_eq!(
            parse_request(r#"{"op":"unsubscribe","subscriptionIds":[0,1]}"#),
            Ok(Request::Unsubscribe {
                subscription_ids: vec![0, 1]
            })
        );
        assert_eq!(
            parse_request(r#"{"op":"getParameters","parameterNames":[]}"#),
            Err(ProtocolError::Unsupported("getParameters".into()))
        );
        let error = parse_request(r#"{"op":"subscribe","subscriptions":[{"id":-1,"channelId":3}]}"#)
            .unwrap_err()
            .to_string();
        assert!(error.starts_with("subscribe: "), "{error}");
        assert!(matches!(parse_request("[1]"), Err(ProtocolError::NotJson(_))));
        assert!(matches!(parse_request("{"), Err(ProtocolError::NotJson(_))));
    }

    #[test]
    fn a_message_data_frame_is_laid_out_as_the_spec_says() {
        let frame = message_data(7, 0x0102_0304_0506_0708, b"{}");
        assert_eq!(frame[0], 0x01);
        assert_eq!(&frame[1..5], &7u32.to_le_bytes());
        assert_eq!(&frame[5..13], &0x0102_0304_0506_0708u64.to_le_bytes());
        assert_eq!(&frame[13..], b"{}");
    }
}
