//! TLS for the gRPC and HTTP transports (rustls with ring): the server's certificate chain
//! and key from PEM files, read again on SIGHUP (a failed reload keeps the old ones);
//! handshakes run beside the accept loop, each with a deadline, so a client that opens a
//! connection and says nothing holds no one up.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::{Arc, RwLock};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::mpsc;
use tokio_rustls::TlsAcceptor;
use tokio_rustls::rustls;
use tokio_rustls::rustls::pki_types::pem::PemObject;
use tokio_rustls::rustls::pki_types::{CertificateDer, PrivateKeyDer};
use tokio_rustls::server::TlsStream;

use crate::api::connection_limits::accept_with;

/// How long a client has to finish its TLS handshake.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// `[tls]`: the server's certificate chain and private key, PEM; optionally the CAs whose
/// client certificates identify callers (mTLS).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsSettings {
    /// The certificate chain, leaf first.
    pub cert_file: PathBuf,
    /// Its private key (PKCS#8, PKCS#1 or SEC1).
    pub key_file: PathBuf,
    /// CA certificates (PEM) that sign client certificates. With it, a client may present
    /// a certificate instead of a token (its subject CN is looked up in `auth.clients`);
    /// clients without one still connect and use tokens.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub client_ca_file: Option<PathBuf>,
}

/// Why the certificate or key could not be used.
#[derive(Debug, thiserror::Error)]
pub enum TlsError {
    /// A file could not be read, or holds no PEM item of the kind needed.
    #[error("{path}: {problem}")]
    File {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        problem: String,
    },
    /// rustls refused the pair (a key that does not match the certificate, say).
    #[error("the certificate and key: {0}")]
    Rustls(#[from] rustls::Error),
}

/// A transport's TLS configuration, swapped whole on reload.
#[derive(Debug, Clone)]
pub struct TlsConfig {
    settings: TlsSettings,
    alpn: Vec<Vec<u8>>,
    current: Arc<RwLock<Arc<rustls::ServerConfig>>>,
}

impl TlsConfig {
    /// Reads the certificate and key, offering the ALPN protocols given (`h2` for gRPC;
    /// `h2` and `http/1.1` for HTTP).
    pub fn load(settings: &TlsSettings, alpn: &[&[u8]]) -> Result<Self, TlsError> {
        let alpn: Vec<Vec<u8>> = alpn.iter().map(|p| p.to_vec()).collect();
        let config = server_config(settings, &alpn)?;
        Ok(Self {
            settings: settings.clone(),
            alpn,
            current: Arc::new(RwLock::new(Arc::new(config))),
        })
    }

    /// Reads the files again; new handshakes use them from now on. On error the old ones
    /// stay in use.
    pub fn reload(&self) -> Result<(), TlsError> {
        let config = server_config(&self.settings, &self.alpn)?;
        *self.current.write().expect("TLS config lock") = Arc::new(config);
        Ok(())
    }

    fn acceptor(&self) -> TlsAcceptor {
        TlsAcceptor::from(Arc::clone(&self.current.read().expect("TLS config lock")))
    }
}

fn read_pem<T>(
    path: &Path,
    what: &str,
    parse: impl FnOnce(&Path) -> Result<T, String>,
) -> Result<T, TlsError> {
    parse(path).map_err(|problem| TlsError::File {
        path: path.to_owned(),
        problem: format!("{what}: {problem}"),
    })
}

fn server_config(settings: &TlsSettings, alpn: &[Vec<u8>]) -> Result<rustls::ServerConfig, TlsError> {
    let chain: Vec<CertificateDer<'static>> = read_pem(&settings.cert_file, "certificate chain", |path| {
        let chain = CertificateDer::pem_file_iter(path)
            .map_err(|e| e.to_string())?
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| e.to_string())?;
        if chain.is_empty() {
            return Err("no CERTIFICATE in the file".into());
        }
        Ok(chain)
    })?;
    let key = read_pem(&settings.key_file, "private key", |path| {
        PrivateKeyDer::from_pem_file(path).map_err(|e| e.to_string())
    })?;
    // ring, as tonic's TLS uses it; rustls deprecates it for lacking post-quantum key
    // exchange, which aws-lc-rs would add at the cost of a CMake build.
    #[allow(deprecated)]
    let mut provider = rustls::crypto::ring::default_provider();
    // AES-128-GCM first, in the server's order: TLS 1.3's mandatory suite, 128-bit
    // security, and cheaper than AES-256-GCM on the bulk of the data (sonar pings of
    // hundreds of kilobytes); clients without it get the rest of ring's defaults.
    provider.cipher_suites.sort_by_key(|suite| {
        !matches!(
            suite.suite(),
            rustls::CipherSuite::TLS13_AES_128_GCM_SHA256
                | rustls::CipherSuite::TLS_ECDHE_ECDSA_WITH_AES_128_GCM_SHA256
                | rustls::CipherSuite::TLS_ECDHE_RSA_WITH_AES_128_GCM_SHA256
        )
    });
    let provider = Arc::new(provider);
    let builder = rustls::ServerConfig::builder_with_provider(Arc::clone(&provider))
        .with_safe_default_protocol_versions()?;
    let builder = match &settings.client_ca_file {
        None => builder.with_no_client_auth(),
        Some(path) => {
            let mut roots = rustls::RootCertStore::empty();
            read_pem(path, "client CA certificates", |path| {
                for cert in CertificateDer::pem_file_iter(path).map_err(|e| e.to_string())? {
                    roots
                        .add(cert.map_err(|e| e.to_string())?)
                        .map_err(|e| e.to_string())?;
                }
                if roots.is_empty() {
                    return Err("no CERTIFICATE in the file".into());
                }
                Ok(())
            })?;
            let verifier =
                rustls::server::WebPkiClientVerifier::builder_with_provider(roots.into(), provider)
                    .allow_unauthenticated()
                    .build()
                    .map_err(|e| TlsError::File {
                        path: path.clone(),
                        problem: e.to_string(),
                    })?;
            builder.with_client_cert_verifier(verifier)
        }
    };
    let mut config = builder.with_single_cert(chain, key)?;
    config.ignore_client_order = true;
    config.alpn_protocols = alpn.to_vec();
    Ok(config)
}

/// The subject common name of the certificate the client presented (verified against
/// `tls.client_ca_file` during the handshake), if it presented one.
pub fn client_common_name(certificates: Option<&[CertificateDer<'_>]>) -> Option<String> {
    let leaf = certificates?.first()?;
    let (_, certificate) = x509_parser::parse_x509_certificate(leaf.as_ref()).ok()?;
    let cn = certificate.subject().iter_common_name().next()?;
    cn.as_str().ok().map(str::to_owned)
}

/// A connection's client certificate, where it may have one.
pub trait PeerCertificate {
    /// Its subject common name ([`client_common_name`]).
    fn client_common_name(&self) -> Option<String>;
}

impl PeerCertificate for TcpStream {
    fn client_common_name(&self) -> Option<String> {
        None
    }
}

impl PeerCertificate for TlsStream<TcpStream> {
    fn client_common_name(&self) -> Option<String> {
        client_common_name(self.get_ref().1.peer_certificates())
    }
}

/// TLS connections accepted on `listener`, in the order their handshakes finish. A
/// handshake that fails or takes longer than [`HANDSHAKE_TIMEOUT`] drops its connection
/// (logged at debug). Ends when the receiver is dropped.
pub fn incoming(listener: TcpListener, tls: TlsConfig) -> mpsc::Receiver<(TlsStream<TcpStream>, SocketAddr)> {
    accept_with(listener, "TLS", move |tcp, peer| {
        let acceptor = tls.acceptor();
        async move {
            match tokio::time::timeout(HANDSHAKE_TIMEOUT, acceptor.accept(tcp)).await {
                Ok(Ok(stream)) => Some(stream),
                Ok(Err(error)) => {
                    tracing::debug!(%peer, %error, "TLS handshake failed");
                    None
                }
                Err(_) => {
                    tracing::debug!(%peer, "TLS handshake timed out");
                    None
                }
            }
        }
    })
}
