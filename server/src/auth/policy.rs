//! Who may do what: the configured tokens, each with its scopes, and the check every
//! transport makes before it calls a session.

use std::collections::HashMap;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::api_token::{TokenDigest, digest, parse_digest};
use super::scope::{Need, Scope};

/// `[auth]` in the configuration.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuthSettings {
    /// `tokens` (every call names a token) or `none` (anyone may do anything, on any
    /// address, with a warning). Unset: `tokens` when any token is configured; else no
    /// authentication, and the server listens on loopback addresses only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mode: Option<AuthMode>,
    /// The tokens, by digest (`seamap-server token create` prints the entry).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tokens: Vec<TokenSetting>,
    /// A file of more `[[tokens]]` entries (e.g. a Kubernetes Secret mounted read-only),
    /// read at start.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tokens_file: Option<std::path::PathBuf>,
    /// Whether `/metrics` needs a token (`read:*` or admin) when authentication is on.
    #[serde(default)]
    pub metrics_need_token: bool,
    /// Client certificates (mTLS, `tls.client_ca_file`) by their subject's common name,
    /// each with its scopes: a caller presenting one needs no token.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub clients: Vec<ClientSetting>,
}

/// One client certificate's holder: a name for logs, the certificate subject's common name
/// (CN) it is known by, its scopes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClientSetting {
    /// Who holds it (logged with what it does).
    pub name: String,
    /// The subject CN of its certificate, signed by a CA of `tls.client_ca_file`.
    pub common_name: String,
    /// `admin`, `ingest:<sessions>`, `read:<sessions>`.
    pub scopes: Vec<String>,
}

/// How callers are authenticated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AuthMode {
    /// Bearer tokens.
    Tokens,
    /// None: every caller may do everything.
    None,
}

/// One token: a name for logs, its SHA3-256 digest, its scopes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TokenSetting {
    /// Who holds it (logged with what it does; never secret).
    pub name: String,
    /// SHA3-256 of the token, 64 hex digits.
    pub sha3_256: String,
    /// `admin`, `ingest:<sessions>`, `read:<sessions>`.
    pub scopes: Vec<String>,
}

/// Why a caller was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AuthError {
    /// No token, or one the server does not know (gRPC `UNAUTHENTICATED`, HTTP 401).
    #[error("{0}")]
    Unauthenticated(&'static str),
    /// A known token without the scope the operation needs (`PERMISSION_DENIED`, 403).
    #[error("token {holder:?} lacks the scope this needs: {needed}")]
    PermissionDenied {
        /// The token's name.
        holder: String,
        /// The scope that would allow it, e.g. `ingest:dive-7`.
        needed: String,
    },
}

/// Why `[auth]` was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AuthSettingsError {
    /// A token entry is wrong.
    #[error("{origin}[{index}] ({name:?}): {problem}")]
    Token {
        /// `auth.tokens`, or the tokens file's `tokens`.
        origin: String,
        /// Its place in the list.
        index: usize,
        /// Its name.
        name: String,
        /// What is wrong.
        problem: String,
    },
    /// The tokens file could not be read.
    #[error("auth.tokens_file {path}: {problem}")]
    TokensFile {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        problem: String,
    },
}

/// The tokens file: `[[tokens]]` entries as in `[auth]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TokensFile {
    #[serde(default)]
    tokens: Vec<TokenSetting>,
}

/// A token's holder and scopes.
#[derive(Debug)]
struct Holder {
    name: String,
    scopes: Vec<Scope>,
}

/// The server's tokens, checked on every call.
#[derive(Debug)]
pub struct AuthPolicy {
    mode: AuthMode,
    holders: HashMap<TokenDigest, Arc<Holder>>,
    clients: HashMap<String, Arc<Holder>>,
    metrics_need_token: bool,
}

/// An authenticated caller (or anyone, with authentication off).
#[derive(Debug, Clone)]
pub struct Caller(Option<Arc<Holder>>);

const NO_TOKEN: &str = "this server needs a token: send `authorization: Bearer <token>`";
const UNKNOWN_TOKEN: &str = "the token is not one this server knows";
const UNKNOWN_CERTIFICATE: &str =
    "the client certificate's common name is not in auth.clients, and no token was sent";

/// Scopes as configured, at least one.
fn parse_scopes(scopes: &[String]) -> Result<Vec<Scope>, String> {
    let scopes = scopes
        .iter()
        .map(|s| s.parse::<Scope>().map_err(|e| e.to_string()))
        .collect::<Result<Vec<_>, _>>()?;
    if scopes.is_empty() {
        return Err("`scopes` is empty".into());
    }
    Ok(scopes)
}

impl AuthPolicy {
    /// The policy `[auth]` describes.
    pub fn new(settings: &AuthSettings) -> Result<Self, AuthSettingsError> {
        let mut lists = vec![("auth.tokens".to_owned(), settings.tokens.clone())];
        if let Some(path) = &settings.tokens_file {
            let error = |problem: String| AuthSettingsError::TokensFile {
                path: path.clone(),
                problem,
            };
            let text = std::fs::read_to_string(path).map_err(|e| error(e.to_string()))?;
            let file: TokensFile = toml::from_str(&text).map_err(|e| error(e.to_string()))?;
            lists.push((format!("{}: tokens", path.display()), file.tokens));
        }
        let mut holders = HashMap::new();
        for (origin, tokens) in &lists {
            Self::add(&mut holders, origin, tokens)?;
        }
        let mut clients = HashMap::new();
        for (index, client) in settings.clients.iter().enumerate() {
            let error = |problem: String| AuthSettingsError::Token {
                origin: "auth.clients".to_owned(),
                index,
                name: client.name.clone(),
                problem,
            };
            if client.common_name.is_empty() {
                return Err(error("`common_name` is empty".into()));
            }
            let holder = Arc::new(Holder {
                name: client.name.clone(),
                scopes: parse_scopes(&client.scopes).map_err(error)?,
            });
            if clients.insert(client.common_name.clone(), holder).is_some() {
                return Err(error("the same common_name is listed twice".into()));
            }
        }
        let mode = settings
            .mode
            .unwrap_or(if holders.is_empty() && clients.is_empty() {
                AuthMode::None
            } else {
                AuthMode::Tokens
            });
        Ok(Self {
            mode,
            holders,
            clients,
            metrics_need_token: settings.metrics_need_token,
        })
    }

    fn add(
        holders: &mut HashMap<TokenDigest, Arc<Holder>>,
        origin: &str,
        tokens: &[TokenSetting],
    ) -> Result<(), AuthSettingsError> {
        for (index, token) in tokens.iter().enumerate() {
            let error = |problem: String| AuthSettingsError::Token {
                origin: origin.to_owned(),
                index,
                name: token.name.clone(),
                problem,
            };
            let digest = parse_digest(&token.sha3_256)
                .ok_or_else(|| error("`sha3_256` must be 64 hex digits".into()))?;
            let holder = Arc::new(Holder {
                name: token.name.clone(),
                scopes: parse_scopes(&token.scopes).map_err(error)?,
            });
            if holders.insert(digest, holder).is_some() {
                return Err(error("the same token is listed twice".into()));
            }
        }
        Ok(())
    }

    /// Anyone may do anything (tests, `--demo`, loopback-only servers).
    pub fn open() -> Self {
        Self {
            mode: AuthMode::None,
            holders: HashMap::new(),
            clients: HashMap::new(),
            metrics_need_token: false,
        }
    }

    /// Whether callers must name a token.
    pub fn is_on(&self) -> bool {
        self.mode == AuthMode::Tokens
    }

    /// Whether `/metrics` needs a token.
    pub fn metrics_need_token(&self) -> bool {
        self.is_on() && self.metrics_need_token
    }

    /// The caller an `authorization` header's value names (`Bearer <token>`), or `None`
    /// for no header.
    pub fn caller(&self, authorization: Option<&[u8]>) -> Result<Caller, AuthError> {
        self.caller_with_certificate(authorization, None)
    }

    /// [`Self::caller`] over a TLS connection whose client presented a certificate (a CA
    /// of `tls.client_ca_file` signed it) with this subject common name: without a token,
    /// the certificate's entry in `auth.clients` names the caller. A token, when sent,
    /// takes precedence.
    pub fn caller_with_certificate(
        &self,
        authorization: Option<&[u8]>,
        client_common_name: Option<&str>,
    ) -> Result<Caller, AuthError> {
        if !self.is_on() {
            return Ok(Caller(None));
        }
        let Some(value) = authorization else {
            return match client_common_name {
                None => Err(AuthError::Unauthenticated(NO_TOKEN)),
                Some(cn) => self
                    .clients
                    .get(cn)
                    .map(|h| Caller(Some(Arc::clone(h))))
                    .ok_or(AuthError::Unauthenticated(UNKNOWN_CERTIFICATE)),
            };
        };
        let token = std::str::from_utf8(value)
            .ok()
            .and_then(|v| v.strip_prefix("Bearer ").or_else(|| v.strip_prefix("bearer ")))
            .map(str::trim)
            .ok_or(AuthError::Unauthenticated(NO_TOKEN))?;
        // Looked up by digest: the secret is never compared byte by byte.
        self.holders
            .get(&digest(token))
            .map(|h| Caller(Some(Arc::clone(h))))
            .ok_or(AuthError::Unauthenticated(UNKNOWN_TOKEN))
    }
}

impl Caller {
    /// A caller allowed everything: for in-process use, and transports whose callers are
    /// authorised by other means (Zenoh's own access control).
    pub fn anyone() -> Self {
        Caller(None)
    }

    /// Whether the caller may do what `need` asks.
    pub fn may(&self, need: Need<'_>) -> bool {
        match &self.0 {
            None => true,
            Some(holder) => holder.scopes.iter().any(|s| s.allows(need)),
        }
    }

    /// The same, refused with the scope that was needed.
    pub fn require(&self, need: Need<'_>) -> Result<(), AuthError> {
        if self.may(need) {
            return Ok(());
        }
        Err(AuthError::PermissionDenied {
            holder: self.name().to_owned(),
            needed: need.to_string(),
        })
    }

    /// The token's name, for logs (`anyone` with authentication off).
    pub fn name(&self) -> &str {
        self.0.as_ref().map_or("anyone", |h| h.name.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::super::api_token::generate;
    use super::*;

    fn policy(tokens: &[(&str, &[&str])]) -> (AuthPolicy, Vec<String>) {
        let mut secrets = Vec::new();
        let tokens = tokens
            .iter()
            .map(|(name, scopes)| {
                let (secret, digest) = generate().unwrap();
                secrets.push(secret);
                TokenSetting {
                    name: (*name).into(),
                    sha3_256: digest,
                    scopes: scopes.iter().map(|s| (*s).to_owned()).collect(),
                }
            })
            .collect();
        let settings = AuthSettings {
            tokens,
            ..AuthSettings::default()
        };
        (AuthPolicy::new(&settings).unwrap(), secrets)
    }

    #[test]
    fn callers_are_known_by_token_and_limited_to_their_scopes() {
        let (policy, secrets) = policy(&[("ops", &["admin"]), ("rov1", &["ingest:dive-*", "read:dive-*"])]);
        assert!(policy.is_on());
        let bearer = |s: &str| format!("Bearer {s}");
        let ops = policy.caller(Some(bearer(&secrets[0]).as_bytes())).unwrap();
        assert!(ops.may(Need::Admin) && ops.may(Need::Ingest("x")));
        let rov = policy.caller(Some(bearer(&secrets[1]).as_bytes())).unwrap();
        assert!(rov.may(Need::Ingest("dive-1")) && rov.may(Need::Read("dive-1")));
        let e = rov.require(Need::Ingest("tank")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "token \"rov1\" lacks the scope this needs: ingest:tank"
        );
        assert!(rov.require(Need::Admin).is_err());
        assert!(matches!(policy.caller(None), Err(AuthError::Unauthenticated(_))));
        assert!(matches!(
            policy.caller(Some(b"Bearer smk_0000")),
            Err(AuthError::Unauthenticated(UNKNOWN_TOKEN))
        ));
        assert!(matches!(
            policy.caller(Some(secrets[0].as_bytes())),
            Err(AuthError::Unauthenticated(NO_TOKEN))
        ));
        assert!(policy.caller(Some(&[0xff, 0xfe])).is_err());
    }

    #[test]
    fn a_tokens_file_adds_its_tokens() {
        let (secret, digest) = generate().unwrap();
        let path = std::env::temp_dir().join(format!("seamap-tokens-{}.toml", std::process::id()));
        std::fs::write(
            &path,
            format!("[[tokens]]\nname = \"rov1\"\nsha3_256 = \"{digest}\"\nscopes = [\"ingest:*\"]\n"),
        )
        .unwrap();
        let settings = AuthSettings {
            tokens_file: Some(path.clone()),
            ..AuthSettings::default()
        };
        let policy = AuthPolicy::new(&settings).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert!(policy.is_on());
        let caller = policy
            .caller(Some(format!("Bearer {secret}").as_bytes()))
            .unwrap();
        assert_eq!(caller.name(), "rov1");
        assert!(caller.may(Need::Ingest("s")) && !caller.may(Need::Read("s")));
    }

    #[test]
    fn without_tokens_anyone_may_and_bad_settings_are_named() {
        let open = AuthPolicy::new(&AuthSettings::default()).unwrap();
        assert!(!open.is_on());
        assert!(open.caller(None).unwrap().may(Need::Admin));
        let bad = AuthSettings {
            tokens: vec![TokenSetting {
                name: "x".into(),
                sha3_256: "00".into(),
                scopes: vec!["admin".into()],
            }],
            ..AuthSettings::default()
        };
        assert!(
            AuthPolicy::new(&bad)
                .unwrap_err()
                .to_string()
                .contains("auth.tokens[0] (\"x\"): `sha3_256`")
        );
        let missing = AuthSettings {
            tokens_file: Some("/nonexistent/tokens.toml".into()),
            ..AuthSettings::default()
        };
        let e = AuthPolicy::new(&missing).unwrap_err().to_string();
        assert!(
            e.starts_with("auth.tokens_file /nonexistent/tokens.toml: "),
            "{e}"
        );
        let mut bad_scope = bad.clone();
        bad_scope.tokens[0].sha3_256 = "0".repeat(64);
        bad_scope.tokens[0].scopes = vec!["write:*".into()];
        assert!(
            AuthPolicy::new(&bad_scope)
                .unwrap_err()
                .to_string()
                .contains("\"write:*\"")
        );
    }
}
