//! `builtin_interfaces/msg/Time` and `std_msgs/msg/Header`.

use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds within the second, `0..1e9`.
    pub nanosec: u32,
}

impl Time {
    pub(crate) fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let sec = r.i32("sec")?;
        let nanosec = r.u32("nanosec")?;
        if nanosec >= 1_000_000_000 {
            return Err(CdrError::new(
                "nanosec",
                format_args!("must be below 1e9, got {nanosec}"),
            ));
        }
        Ok(Self { sec, nanosec })
    }

    pub(crate) fn write(&self, w: &mut CdrWriter) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }

    /// Nanoseconds since the epoch.
    pub fn as_nanos(&self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }

    /// The time from nanoseconds since the epoch (`None` beyond `i32` seconds).
    pub fn from_nanos(ns: i64) -> Option<Self> {
        Some(Self {
            sec: i32::try_from(ns.div_euclid(1_000_000_000)).ok()?,
            nanosec: ns.rem_euclid(1_000_000_000) as u32,
        })
    }

    /// Seconds as `f64`, seamap's stamps.
    pub fn as_seconds(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// A header's time for data stamped `stamp` (seconds): zero, as ROS writes an unset
    /// stamp, for none (an empty map) or one no `Time` holds.
    pub fn of_data(stamp: Option<f64>) -> Self {
        stamp.and_then(Self::from_seconds).unwrap_or_default()
    }

    /// The time of seamap's stamp in seconds, to the nearest nanosecond (`None` if it is
    /// not finite or beyond `i32` seconds).
    pub fn from_seconds(seconds: f64) -> Option<Self> {
        if !seconds.is_finite() {
            return None;
        }
        let whole = seconds.floor();
        let mut sec = i32::try_from(whole as i64).ok()?;
        let mut nanosec = ((seconds - whole) * 1e9).round() as u32;
        if nanosec >= 1_000_000_000 {
            sec = sec.checked_add(1)?;
            nanosec -= 1_000_000_000;
        }
        Some(Self { sec, nanosec })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_become_a_time_to_the_nearest_nanosecond() {
        let t = |sec, nanosec| Some(Time { sec, nanosec });
        assert_eq!(Time::from_seconds(12.25), t(12, 250_000_000));
        assert_eq!(Time::from_seconds(-0.5), t(-1, 500_000_000));
        assert_eq!(Time::from_seconds(2.999_999_999_9), t(3, 0));
        assert_eq!(Time::from_seconds(f64::NAN), None);
        assert_eq!(Time::from_seconds(1e12), None);
        // A ROS stamp comes back within f64's precision at epoch times (~0.2 µs).
        let stamp = Time {
            sec: 1_718_000_000,
            nanosec: 250_000_123,
        };
        let back = Time::from_seconds(stamp.as_seconds()).unwrap();
        assert!((back.as_nanos() - stamp.as_nanos()).abs() < 300, "{back:?}");
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Header {
    /// The measurement's time.
    pub stamp: Time,
    /// The frame the data is expressed in.
    pub frame_id: String,
}

impl Header {
    pub(crate) fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        r.nested("header", |r| {
            Ok(Self {
                stamp: r.nested("stamp", Time::read)?,
                frame_id: r.string("frame_id")?,
            })
        })
    }

    pub(crate) fn write(&self, w: &mut CdrWriter) {
        self.stamp.write(w);
        w.string(&self.frame_id);
    }
}
