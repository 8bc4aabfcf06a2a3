//! Authentication and authorisation, the same for every transport: bearer tokens
//! (`authorization: Bearer smk_…`), each with scopes (`admin`, `ingest:<sessions>`,
//! `read:<sessions>`), checked before a session is called. See `docs/security.md`.

pub mod api_token;
mod policy;
mod scope;

pub use policy::{AuthError, AuthMode, AuthPolicy, AuthSettings, AuthSettingsError, Caller, TokenSetting};
pub use scope::{Need, Scope, ScopeError, SessionPattern};
