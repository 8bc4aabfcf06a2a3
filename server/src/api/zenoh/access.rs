//! Who may do what over Zenoh, in Zenoh's own terms (docs/security.md): every peer that
//! connects logs in with Zenoh's user/password authentication (a dictionary file of
//! `user:password` lines), and Zenoh's access control, denying by default, lets each user
//! do in seamap's key space ([`keys`](super::keys)) what its seamap scopes allow. Seamap
//! checks no Zenoh message itself: a put, query or declaration a user's scopes do not
//! cover is dropped by Zenoh before it reaches seamap (or leaves it).

use std::collections::BTreeSet;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::ZenohError;
use crate::auth::Scope;

/// `[zenoh.auth]` in the configuration.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZenohAccessSettings {
    /// Zenoh's user/password dictionary: one `user:password` per line (e.g. a Kubernetes
    /// Secret mounted read-only), read by Zenoh when it starts.
    pub users_file: PathBuf,
    /// What each user may do; a user of the file not listed here may connect and do
    /// nothing.
    #[serde(default)]
    pub users: Vec<ZenohUserSetting>,
}

/// One Zenoh user's rights.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZenohUserSetting {
    /// The user name, as in the dictionary file.
    pub name: String,
    /// `admin`, `ingest:<sessions>`, `read:<sessions>`, as tokens have them.
    #[serde(default)]
    pub scopes: Vec<String>,
    /// ROS 2 domains whose topics (rmw_zenoh keys `<domain>/…`, `@ros2_lv/<domain>/…`)
    /// the user's link may carry both ways: a robot's router feeding bound vehicles.
    #[serde(default)]
    pub ros2_domains: Vec<u32>,
}

/// The highest ROS 2 domain id.
const MAX_ROS2_DOMAIN: u32 = 232;

/// Messages of one rule, seen from seamap's side: `ingress` comes from the user's peer,
/// `egress` goes to it.
struct Rule {
    flow: &'static str,
    messages: &'static [&'static str],
    keys: Vec<String>,
}

impl Rule {
    fn new(flow: &'static str, messages: &'static [&'static str], keys: Vec<String>) -> Self {
        Self { flow, messages, keys }
    }
}

impl ZenohAccessSettings {
    /// Checks the settings against the dictionary file (user names only: the passwords
    /// are Zenoh's to read).
    pub fn check(&self) -> Result<(), ZenohError> {
        self.subjects().map(|_| ())?;
        let dictionary = std::fs::read_to_string(&self.users_file).map_err(|e| {
            ZenohError(format!(
                "zenoh.auth.users_file {}: {e}",
                self.users_file.display()
            ))
        })?;
        let mut known = BTreeSet::new();
        for (n, line) in dictionary.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() {
                continue;
            }
            match line.split_once(':') {
                Some((user, password)) if !user.trim().is_empty() && !password.trim().is_empty() => {
                    known.insert(user.trim().to_owned());
                }
                _ => {
                    return Err(ZenohError(format!(
                        "zenoh.auth.users_file {} line {}: expected `user:password`",
                        self.users_file.display(),
                        n + 1
                    )));
                }
            }
        }
        for user in &self.users {
            if !known.contains(&user.name) {
                return Err(ZenohError(format!(
                    "zenoh.auth.users names {:?}, which {} does not hold",
                    user.name,
                    self.users_file.display()
                )));
            }
        }
        Ok(())
    }

    /// Sets Zenoh's authentication and access control in `config`.
    pub(super) fn apply(&self, config: &mut zenoh::Config) -> Result<(), ZenohError> {
        let fail = |what: &str, e: zenoh::Error| ZenohError(format!("{what}: {e}"));
        config
            .insert_json5(
                "transport/auth/usrpwd/dictionary_file",
                &json!(self.users_file.display().to_string()).to_string(),
            )
            .map_err(|e| fail("zenoh.auth.users_file", e))?;
        config
            .insert_json5("access_control", &self.access_control()?.to_string())
            .map_err(|e| fail("Zenoh access control from zenoh.auth.users", e))
    }

    /// Zenoh's `access_control` section: one subject per user, its scopes' rules, and
    /// deny for everything else (other users, links seamap opened, the admin space).
    pub fn access_control(&self) -> Result<Value, ZenohError> {
        let mut rules = Vec::new();
        let mut subjects = Vec::new();
        let mut policies = Vec::new();
        for (user, user_rules) in self.subjects()? {
            let subject = format!("user {user}");
            let mut ids = Vec::new();
            for (n, rule) in user_rules.into_iter().enumerate() {
                let id = format!("{subject} rule {n}");
                rules.push(json!({
                    "id": id,
                    "permission": "allow",
                    "flows": [rule.flow],
                    "messages": rule.messages,
                    "key_exprs": rule.keys,
                }));
                ids.push(id);
            }
            subjects.push(json!({ "id": subject, "usernames": [user] }));
            if !ids.is_empty() {
                policies.push(json!({ "rules": ids, "subjects": [subject] }));
            }
        }
        Ok(json!({
            "enabled": true,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        }))
    }

    /// Each user with the rules its scopes make.
    fn subjects(&self) -> Result<Vec<(&str, Vec<Rule>)>, ZenohError> {
        let mut names = BTreeSet::new();
        let mut subjects = Vec::new();
        for user in &self.users {
            let name = user.name.as_str();
            if name.is_empty() || name.contains(':') || name.chars().any(char::is_control) {
                return Err(ZenohError(format!(
                    "zenoh.auth.users: {name:?} is not a user name (non-empty, no ':' or control characters)"
                )));
            }
            if !names.insert(name) {
                return Err(ZenohError(format!("zenoh.auth.users names {name:?} twice")));
            }
            let mut rules = Vec::new();
            for text in &user.scopes {
                let scope: Scope = text
                    .parse()
                    .map_err(|e| ZenohError(format!("zenoh.auth.users {name:?}: {e}")))?;
                rules.extend(
                    scope_rules(&scope).map_err(|e| ZenohError(format!("zenoh.auth.users {name:?}: {e}")))?,
                );
            }
            for &domain in &user.ros2_domains {
                if domain > MAX_ROS2_DOMAIN {
                    return Err(ZenohError(format!(
                        "zenoh.auth.users {name:?}: ROS 2 domain {domain} is past {MAX_ROS2_DOMAIN}"
                    )));
                }
                let keys = vec![format!("{domain}/**"), format!("@ros2_lv/{domain}/**")];
                for flow in ["ingress", "egress"] {
                    rules.push(Rule::new(flow, ALL_MESSAGES, keys.clone()));
                }
            }
            if !user.scopes.is_empty() {
                // Seamap's own subscriber and queryables, declared to the user's peer so
                // that its puts and queries are routed here at all.
                rules.push(Rule::new(
                    "egress",
                    &["declare_subscriber", "declare_queryable"],
                    vec!["seamap/**".into()],
                ));
            }
            subjects.push((name, rules));
        }
        Ok(subjects)
    }
}

const ALL_MESSAGES: &[&str] = &[
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
];

/// What one scope allows, as rules on the key space.
fn scope_rules(scope: &Scope) -> Result<Vec<Rule>, String> {
    Ok(match scope {
        Scope::Admin => {
            let mut rules = ingest_rules("*");
            rules.extend(read_rules("*"));
            rules
        }
        Scope::Ingest(pattern) => ingest_rules(&key_chunk(&pattern.to_string())?),
        Scope::Read(pattern) => read_rules(&key_chunk(&pattern.to_string())?),
    })
}

/// A vehicle's: put its sensor items, hear its rejections, ask where to resume.
fn ingest_rules(sessions: &str) -> Vec<Rule> {
    let rejections = vec![format!("seamap/{sessions}/*/rejections")];
    let held = vec![format!("seamap/{sessions}/*/held")];
    vec![
        Rule::new("ingress", &["put"], vec![format!("seamap/{sessions}/*/**")]),
        Rule::new("ingress", &["declare_subscriber"], rejections.clone()),
        Rule::new("egress", &["put"], rejections),
        Rule::new("ingress", &["query"], held.clone()),
        Rule::new("egress", &["reply"], held),
    ]
}

/// A planner's: query and export maps, follow their updates.
fn read_rules(sessions: &str) -> Vec<Rule> {
    let queries = vec![format!("seamap/{sessions}/map/**")];
    let updates = vec![format!("seamap/{sessions}/map/updates")];
    vec![
        Rule::new("ingress", &["query"], queries.clone()),
        Rule::new("egress", &["reply"], queries),
        Rule::new("ingress", &["declare_subscriber"], updates.clone()),
        Rule::new("egress", &["put"], updates),
    ]
}

/// A session pattern as one chunk of a key expression: `*` alone is a chunk wildcard,
/// `*` within text is `$*`. Session ids hold letters, digits, `-` and `_` only, so a
/// pattern with any other character would match none; it is refused rather than
/// turned into a key expression that might mean something else.
fn key_chunk(pattern: &str) -> Result<String, String> {
    if let Some(bad) = pattern
        .chars()
        .find(|&c| !(c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '*'))
    {
        return Err(format!(
            "session pattern {pattern:?} holds {bad:?}; over Zenoh a pattern holds letters, digits, '-', '_' and '*'"
        ));
    }
    let mut chunk = String::new();
    let mut last_star = false;
    for c in pattern.chars() {
        if c == '*' {
            if !last_star {
                chunk.push_str("$*");
            }
            last_star = true;
        } else {
            chunk.push(c);
            last_star = false;
        }
    }
    Ok(if chunk == "$*" { "*".into() } else { chunk })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(users: &[(&str, &[&str], &[u32])]) -> ZenohAccessSettings {
        ZenohAccessSettings {
            users_file: "users.txt".into(),
            users: users
                .iter()
                .map(|(name, scopes, domains)| ZenohUserSetting {
                    name: (*name).into(),
                    scopes: scopes.iter().map(|s| (*s).into()).collect(),
                    ros2_domains: domains.to_vec(),
                })
                .collect(),
        }
    }

    #[test]
    fn patterns_become_one_key_chunk() {
        assert_eq!(key_chunk("*").unwrap(), "*");
        assert_eq!(key_chunk("**").unwrap(), "*");
        assert_eq!(key_chunk("dive-*").unwrap(), "dive-$*");
        assert_eq!(key_chunk("a**b*").unwrap(), "a$*b$*");
        assert_eq!(key_chunk("tank_1").unwrap(), "tank_1");
        for bad in ["a/b", "x#", "$*", "a?b", "s p"] {
            assert!(key_chunk(bad).unwrap_err().contains(&format!("{bad:?}")), "{bad}");
        }
    }

    #[test]
    fn scopes_become_rules_zenoh_accepts() {
        let access = settings(&[
            ("rov1", &["ingest:dive-*"], &[]),
            ("planner", &["read:*"], &[]),
            ("ops", &["admin"], &[]),
            ("robot", &[], &[0, 42]),
            ("idle", &[], &[]),
        ]);
        let mut config = zenoh::Config::default();
        access.apply(&mut config).unwrap();
        let acl = access.access_control().unwrap();
        assert_eq!(acl["default_permission"], "deny");
        assert_eq!(acl["subjects"].as_array().unwrap().len(), 5);
        // A user without rights has a subject (so it matches no other) and no policy.
        assert_eq!(acl["policies"].as_array().unwrap().len(), 4);
        let rules = acl["rules"].to_string();
        assert!(rules.contains("seamap/dive-$*/*/**"), "{rules}");
        assert!(rules.contains("seamap/*/map/updates"), "{rules}");
        assert!(rules.contains("@ros2_lv/42/**"), "{rules}");
    }

    #[test]
    fn bad_users_are_refused_by_name() {
        for (users, said) in [
            (settings(&[("rov1", &["write:*"], &[])]), "write:*"),
            (settings(&[("rov1", &["ingest:a/b"], &[])]), "a/b"),
            (settings(&[("rov1", &[], &[233])]), "233"),
            (settings(&[("rov1", &[], &[]), ("rov1", &[], &[])]), "twice"),
            (settings(&[("a:b", &[], &[])]), "a:b"),
        ] {
            let e = users.access_control().unwrap_err().to_string();
            assert!(e.contains(said), "{e}");
        }
    }

    #[test]
    fn the_dictionary_must_hold_every_user_listed() {
        let file = std::env::temp_dir().join(format!("seamap-zenoh-users-{}.txt", std::process::id()));
        std::fs::write(&file, "rov1:secret\n\nplanner : other\n").unwrap();
        let mut access = settings(&[("rov1", &["ingest:*"], &[]), ("planner", &["read:*"], &[])]);
        access.users_file = file.clone();
        access.check().unwrap();
        access.users.push(ZenohUserSetting {
            name: "rov2".into(),
            scopes: Vec::new(),
            ros2_domains: Vec::new(),
        });
        assert!(access.check().unwrap_err().to_string().contains("\"rov2\""));
        std::fs::write(&file, "rov1\n").unwrap();
        assert!(access.check().unwrap_err().to_string().contains("line 1"));
        std::fs::remove_file(&file).unwrap();
    }
}
