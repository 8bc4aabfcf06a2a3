//! The navigation corrections a session is applying: a second correction of the same
//! vehicle over an overlapping range is refused (ABORTED) while the first is applied, so
//! that its sender learns the two would race rather than waiting behind it unknowingly.

use std::sync::Mutex;

use crate::session::SessionError;

/// Corrections being applied.
#[derive(Debug, Default)]
pub(super) struct CorrectionsInFlight {
    applying: Mutex<Applying>,
}

/// The last token given, and per correction being applied its token, vehicle and range.
#[derive(Debug, Default)]
struct Applying {
    last: u64,
    corrections: Vec<(u64, String, (f64, f64))>,
}

/// One correction being applied; dropping it ends it.
#[derive(Debug)]
pub(super) struct InFlight<'a> {
    table: &'a CorrectionsInFlight,
    token: u64,
}

impl CorrectionsInFlight {
    /// Marks a correction of `vehicle` over `range` as being applied, or refuses it when
    /// one over an overlapping range is.
    pub(super) fn begin(
        &self,
        vehicle: &str,
        (first, last): (f64, f64),
    ) -> Result<InFlight<'_>, SessionError> {
        let mut guard = self.applying.lock().expect("corrections lock");
        let Applying {
            last: next,
            corrections: applying,
        } = &mut *guard;
        if let Some((_, _, (a, b))) = applying
            .iter()
            .find(|(_, v, (a, b))| v == vehicle && *a <= last && first <= *b)
        {
            return Err(SessionError::Conflict(format!(
                "a correction of {vehicle:?} over [{a}, {b}] s is being applied; send this one (over [{first}, {last}] s) once it is done"
            )));
        }
        *next += 1;
        applying.push((*next, vehicle.to_owned(), (first, last)));
        Ok(InFlight {
            table: self,
            token: *next,
        })
    }
}

impl Drop for InFlight<'_> {
    fn drop(&mut self) {
        let mut guard = self.table.applying.lock().expect("corrections lock");
        guard.corrections.retain(|(token, _, _)| *token != self.token);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlapping_corrections_of_one_vehicle_are_refused_while_one_is_applied() {
        let table = CorrectionsInFlight::default();
        let first = table.begin("rov1", (10.0, 20.0)).unwrap();
        let error = table.begin("rov1", (19.0, f64::INFINITY)).unwrap_err();
        assert!(
            matches!(&error, SessionError::Conflict(m) if m.contains("[10, 20]")),
            "{error}"
        );
        let other_vehicle = table.begin("rov2", (10.0, 20.0)).unwrap();
        let later_range = table.begin("rov1", (20.5, 30.0)).unwrap();
        drop(first);
        table.begin("rov1", (0.0, 20.0)).unwrap();
        drop((other_vehicle, later_range));
    }
}
