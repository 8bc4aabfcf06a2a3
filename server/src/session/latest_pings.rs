//! The newest ping of each of a vehicle's sonars, as it came: what a live viewer shows
//! (Foxglove's sonar images). Pings are kept only while someone asks for them (a copy of
//! every ping would cost ingest a memory copy per ping that nobody reads), and behind an
//! `Arc`, so a reader takes one without a copy.

use std::sync::Arc;
use std::time::{Duration, Instant};

use seamap_core::sensors::{SonarPing, SonarRole};

/// How long one look keeps the pings coming.
const WANTED_FOR: Duration = Duration::from_secs(5);

/// A vehicle's newest pings.
#[derive(Debug, Clone, Default)]
pub struct LatestPings {
    horizontal: Option<Arc<SonarPing>>,
    vertical: Option<Arc<SonarPing>>,
    wanted_until: Option<Instant>,
}

impl LatestPings {
    /// The newest ping of the sonar kept, if any.
    pub fn get(&self, role: SonarRole) -> Option<Arc<SonarPing>> {
        match role {
            SonarRole::Horizontal => self.horizontal.clone(),
            SonarRole::Vertical => self.vertical.clone(),
        }
    }

    /// Someone looked: keep the pings for a while.
    pub(super) fn look(&mut self) {
        self.wanted_until = Some(Instant::now() + WANTED_FOR);
    }

    /// Whether pings are to be kept.
    pub(super) fn wanted(&self) -> bool {
        self.wanted_until.is_some_and(|until| Instant::now() < until)
    }

    /// A ping the vehicle's pipeline took.
    pub(super) fn set(&mut self, role: SonarRole, ping: Arc<SonarPing>) {
        match role {
            SonarRole::Horizontal => self.horizontal = Some(ping),
            SonarRole::Vertical => self.vertical = Some(ping),
        }
    }
}
