//! Durations as the configuration file writes them: a number of milliseconds (`…_ms`) or
//! of seconds (`…_s`), for `#[serde(with = …)]` on settings that hold a [`Duration`].

use std::time::Duration;

use serde::{Deserialize, Deserializer, Serializer};

/// Whole milliseconds.
pub(crate) mod millis {
    use super::*;

    pub(crate) fn serialize<S: Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u64(u64::try_from(d.as_millis()).unwrap_or(u64::MAX))
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Duration, D::Error> {
        u64::deserialize(d).map(Duration::from_millis)
    }
}

/// Seconds, fractions allowed; negative, infinite or NaN values are refused here, as
/// no duration can hold them.
pub(crate) mod seconds {
    use super::*;

    pub(crate) fn serialize<S: Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(d.as_secs_f64())
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Duration, D::Error> {
        let seconds = f64::deserialize(d)?;
        Duration::try_from_secs_f64(seconds).map_err(|_| {
            serde::de::Error::custom(format_args!(
                "{seconds} is not a number of seconds (finite, at least 0)"
            ))
        })
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use serde::{Deserialize, Serialize};

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Both {
        #[serde(with = "super::millis")]
        window_ms: Duration,
        #[serde(with = "super::seconds")]
        grace_s: Duration,
    }

    #[test]
    fn durations_read_back_as_written() {
        let both = Both {
            window_ms: Duration::from_millis(10),
            grace_s: Duration::from_millis(2500),
        };
        let text = toml::to_string(&both).unwrap();
        assert_eq!(text, "window_ms = 10\ngrace_s = 2.5\n");
        assert_eq!(toml::from_str::<Both>(&text).unwrap(), both);
        // Whole seconds may be written as integers.
        let read: Both = toml::from_str("window_ms = 1\ngrace_s = 3").unwrap();
        assert_eq!(read.grace_s, Duration::from_secs(3));
    }

    #[test]
    fn impossible_durations_are_refused() {
        for text in [
            "window_ms = -1\ngrace_s = 1",
            "window_ms = 1\ngrace_s = -0.5",
            "window_ms = 1\ngrace_s = nan",
        ] {
            assert!(toml::from_str::<Both>(text).is_err(), "{text}");
        }
    }
}
