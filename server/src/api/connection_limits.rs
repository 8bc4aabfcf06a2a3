//! What one connection may hold of the gRPC and HTTP servers: request body and header
//! sizes, streams at once, and how long it may take to say anything or stay silent
//! (a slow-loris client that opens connections and never finishes a request).

use std::time::Duration;

use seamap_core::error::at_least_one;
use tokio::net::TcpStream;

/// Bounds on each gRPC or HTTP connection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConnectionLimits {
    /// Largest HTTP request body, bytes (`limits.http_max_body_bytes`; 413 past it).
    pub http_max_body_bytes: usize,
    /// Largest request header block, bytes (`limits.max_header_bytes`; HTTP/1 431,
    /// HTTP/2 the stream reset).
    pub max_header_bytes: usize,
    /// HTTP/2 streams (gRPC calls) open at once per connection
    /// (`limits.max_streams_per_connection`).
    pub max_streams_per_connection: u32,
    /// Time a client has from connecting (or from its last response) to send a request's
    /// headers, or the HTTP/2 preface (`limits.header_read_timeout_s`).
    #[serde(rename = "header_read_timeout_s", with = "crate::duration_serde::seconds")]
    pub header_read_timeout: Duration,
    /// Time an HTTP/2 connection may leave a keep-alive ping unanswered
    /// (`limits.idle_timeout_s`); pings go every `idle_timeout / 2`.
    #[serde(rename = "idle_timeout_s", with = "crate::duration_serde::seconds")]
    pub idle_timeout: Duration,
}

impl Default for ConnectionLimits {
    fn default() -> Self {
        Self {
            http_max_body_bytes: 2 << 20,
            max_header_bytes: 16 << 10,
            max_streams_per_connection: 128,
            header_read_timeout: Duration::from_secs(10),
            idle_timeout: Duration::from_secs(60),
        }
    }
}

impl ConnectionLimits {
    /// Refuses bounds no connection could work within, naming the key.
    pub fn validate(&self) -> Result<(), seamap_core::FieldError> {
        let refuse = |field, reason: String| Err(seamap_core::FieldError::new("setting", field, reason));
        at_least_one("setting", "http_max_body_bytes", self.http_max_body_bytes)?;
        at_least_one(
            "setting",
            "max_streams_per_connection",
            self.max_streams_per_connection as usize,
        )?;
        if !(1024..=1 << 20).contains(&self.max_header_bytes) {
            return refuse(
                "max_header_bytes",
                format!("must be between 1024 and 1048576, got {}", self.max_header_bytes),
            );
        }
        for (field, value) in [
            ("header_read_timeout_s", self.header_read_timeout),
            ("idle_timeout_s", self.idle_timeout),
        ] {
            if !(Duration::from_millis(100)..=Duration::from_secs(86400)).contains(&value) {
                return refuse(
                    field,
                    format!(
                        "must be between 0.1 and 86400 seconds, got {}",
                        value.as_secs_f64()
                    ),
                );
            }
        }
        Ok(())
    }
}

/// The HTTP/2 client preface every gRPC connection starts with.
const PREFACE: &[u8] = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n";

/// Waits until a plaintext connection has sent its HTTP/2 preface, without consuming it;
/// `false` when it did not within `timeout`, or sent something else.
pub(crate) async fn preface_within(stream: &TcpStream, timeout: Duration) -> bool {
    let wait = async {
        let mut buf = [0_u8; PREFACE.len()];
        loop {
            let n = stream.peek(&mut buf).await?;
            if n == 0 || buf[..n] != PREFACE[..n] {
                return Ok::<_, std::io::Error>(false);
            }
            if n == PREFACE.len() {
                return Ok(true);
            }
            // Part of it: wait for more to arrive rather than spin on the same bytes.
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    };
    matches!(tokio::time::timeout(timeout, wait).await, Ok(Ok(true)))
}

/// Accepts connections on `listener` and readies each with `prepare` (a TLS handshake, a
/// wait for the preface) on its own task, so that one slow client delays no other; the
/// ready ones come out of the receiver, the rest are dropped.
pub(crate) fn accept_with<Io, Prepare, Ready>(
    listener: tokio::net::TcpListener,
    what: &'static str,
    prepare: Prepare,
) -> tokio::sync::mpsc::Receiver<(Io, std::net::SocketAddr)>
where
    Io: Send + 'static,
    Prepare: Fn(TcpStream, std::net::SocketAddr) -> Ready + Send + 'static,
    Ready: Future<Output = Option<Io>> + Send + 'static,
{
    let (sender, receiver) = tokio::sync::mpsc::channel(64);
    tokio::spawn(async move {
        loop {
            let (tcp, peer) = match listener.accept().await {
                Ok(accepted) => accepted,
                Err(error) => {
                    // Out of file descriptors and the like: wait rather than spin.
                    tracing::warn!(%error, "accepting a {what} connection");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            };
            if sender.is_closed() {
                return;
            }
            // No Nagle: a query's answer must not wait for the peer's delayed ACK (40 ms).
            let _ = tcp.set_nodelay(true);
            let (ready, sender) = (prepare(tcp, peer), sender.clone());
            tokio::spawn(async move {
                if let Some(io) = ready.await {
                    let _ = sender.send((io, peer)).await;
                }
            });
        }
    });
    receiver
}

/// Plaintext gRPC connections on `listener` that sent the HTTP/2 preface in time.
pub(crate) fn grpc_plaintext(
    listener: tokio::net::TcpListener,
    limits: ConnectionLimits,
) -> tokio::sync::mpsc::Receiver<(TcpStream, std::net::SocketAddr)> {
    accept_with(listener, "gRPC", move |tcp, peer| async move {
        if preface_within(&tcp, limits.header_read_timeout).await {
            Some(tcp)
        } else {
            tracing::debug!(%peer, "no HTTP/2 preface in time; connection closed");
            None
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_read_from_the_file_keys_and_impossible_ones_are_refused_by_name() {
        let limits: ConnectionLimits =
            toml::from_str("header_read_timeout_s = 2.5\nidle_timeout_s = 30").unwrap();
        assert_eq!(limits.header_read_timeout, Duration::from_millis(2500));
        assert_eq!(limits.idle_timeout, Duration::from_secs(30));
        ConnectionLimits::default().validate().unwrap();
        for (text, field) in [
            ("max_header_bytes = 100", "max_header_bytes"),
            ("header_read_timeout_s = 0.01", "header_read_timeout_s"),
            ("idle_timeout_s = 100000", "idle_timeout_s"),
            ("max_streams_per_connection = 0", "max_streams_per_connection"),
        ] {
            let error = toml::from_str::<ConnectionLimits>(text)
                .unwrap()
                .validate()
                .unwrap_err();
            assert_eq!(error.field, field, "{text}");
        }
    }
}
