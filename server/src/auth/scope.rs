//! What a token may do: `admin`, `ingest:<sessions>` and `read:<sessions>`, where
//! `<sessions>` is a session id or a pattern with `*` (any run of characters).

use std::fmt;

/// One scope a token holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Scope {
    /// Create, close and delete sessions, register vehicles; and everything `ingest` and
    /// `read` allow, on every session.
    Admin,
    /// Stream sensor data into the sessions the pattern matches.
    Ingest(SessionPattern),
    /// Query, export and watch the maps of the sessions the pattern matches, and see them
    /// listed.
    Read(SessionPattern),
}

/// What one operation needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Need<'a> {
    /// `admin`.
    Admin,
    /// `ingest:<session>`.
    Ingest(&'a str),
    /// `read:<session>`.
    Read(&'a str),
}

impl fmt::Display for Need<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Need::Admin => f.write_str("admin"),
            Need::Ingest(session) => write!(f, "ingest:{}", seamap_core::error::shown(session)),
            Need::Read(session) => write!(f, "read:{}", seamap_core::error::shown(session)),
        }
    }
}

/// A session id, or a pattern where `*` stands for any run of characters (`*` alone:
/// every session; `dive-*`: every id starting `dive-`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SessionPattern(String);

impl SessionPattern {
    /// Whether the pattern matches the session id.
    pub fn matches(&self, session: &str) -> bool {
        glob_matches(self.0.as_bytes(), session.as_bytes())
    }
}

impl fmt::Display for SessionPattern {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// `*` matches any run of bytes; every other byte itself. Linear in practice: the last
/// `*` seen is the only backtracking point.
fn glob_matches(pattern: &[u8], text: &[u8]) -> bool {
    let (mut p, mut t) = (0, 0);
    let mut star: Option<(usize, usize)> = None;
    while t < text.len() {
        if p < pattern.len() && pattern[p] == b'*' {
            star = Some((p, t));
            p += 1;
        } else if p < pattern.len() && pattern[p] == text[t] {
            p += 1;
            t += 1;
        } else if let Some((sp, st)) = star {
            p = sp + 1;
            t = st + 1;
            star = Some((sp, st + 1));
        } else {
            return false;
        }
    }
    pattern[p..].iter().all(|&b| b == b'*')
}

impl Scope {
    /// Whether this scope allows what `need` asks.
    pub fn allows(&self, need: Need<'_>) -> bool {
        match (self, need) {
            (Scope::Admin, _) => true,
            (Scope::Ingest(pattern), Need::Ingest(session)) | (Scope::Read(pattern), Need::Read(session)) => {
                pattern.matches(session)
            }
            _ => false,
        }
    }
}

/// Why a scope's text was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "scope {scope:?}: {problem} (scopes are `admin`, `ingest:<sessions>` and `read:<sessions>`, `*` matching any characters)"
)]
pub struct ScopeError {
    scope: String,
    problem: &'static str,
}

impl std::str::FromStr for Scope {
    type Err = ScopeError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let error = |problem| ScopeError {
            scope: text.to_owned(),
            problem,
        };
        if text == "admin" {
            return Ok(Scope::Admin);
        }
        let (kind, pattern) = text.split_once(':').ok_or_else(|| error("unknown scope"))?;
        if pattern.is_empty() {
            return Err(error("the session pattern is empty"));
        }
        if pattern.len() > 128 || pattern.chars().any(char::is_control) {
            return Err(error(
                "the session pattern must be at most 128 characters, none of them control characters",
            ));
        }
        let pattern = SessionPattern(pattern.to_owned());
        match kind {
            "ingest" => Ok(Scope::Ingest(pattern)),
            "read" => Ok(Scope::Read(pattern)),
            _ => Err(error("unknown scope")),
        }
    }
}

impl fmt::Display for Scope {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Scope::Admin => f.write_str("admin"),
            Scope::Ingest(p) => write!(f, "ingest:{p}"),
            Scope::Read(p) => write!(f, "read:{p}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scope(text: &str) -> Scope {
        text.parse().unwrap()
    }

    #[test]
    fn scopes_allow_what_they_name_and_nothing_else() {
        assert!(scope("admin").allows(Need::Admin));
        assert!(scope("admin").allows(Need::Read("any")));
        assert!(scope("ingest:dive-*").allows(Need::Ingest("dive-7")));
        assert!(!scope("ingest:dive-*").allows(Need::Ingest("tank")));
        assert!(!scope("ingest:*").allows(Need::Read("dive-7")));
        assert!(!scope("read:*").allows(Need::Ingest("dive-7")));
        assert!(!scope("read:*").allows(Need::Admin));
        assert!(scope("read:tank").allows(Need::Read("tank")));
        assert!(!scope("read:tank").allows(Need::Read("tank2")));
        assert!(scope("read:*-a-*").allows(Need::Read("x-a-y")));
        assert!(!scope("read:*-a-*").allows(Need::Read("x-b-y")));
        assert_eq!(scope("ingest:dive-*").to_string(), "ingest:dive-*");
    }

    #[test]
    fn malformed_scopes_are_refused_by_name() {
        for bad in ["", "root", "read", "read:", "write:*", "ingest:\u{7}"] {
            let e = bad.parse::<Scope>().unwrap_err().to_string();
            assert!(e.contains(&format!("{bad:?}")), "{e}");
        }
    }

    #[test]
    fn patterns_match_like_shell_globs() {
        let m = |p: &str, t: &str| glob_matches(p.as_bytes(), t.as_bytes());
        assert!(m("*", "") && m("*", "abc") && m("a*c", "abbbc") && m("a*c", "ac"));
        assert!(!m("a*c", "ab") && !m("abc", "abcd") && !m("", "a"));
        assert!(m("**a", "ba") && m("*a*b*", "xaxxbx") && !m("*a*b", "xbxa"));
    }
}
