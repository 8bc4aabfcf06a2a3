//! Sonar pings on the wire.

use crate::v1;

use crate::convert::{u16s_from_le, u16s_to_le};
use seamap_core::error::FieldError;
use seamap_core::sensors::{RangeAxis, Samples, SonarPing, SonarRole};

const WHAT: &str = "sonar ping";

/// A ping and the sonar it came from, as a wire message.
pub fn sonar_ping_to_wire(role: SonarRole, ping: &SonarPing) -> v1::SonarPing {
    v1::SonarPing {
        stamp_s: ping.stamp(),
        role: match role {
            SonarRole::Horizontal => v1::SonarRole::Horizontal,
            SonarRole::Vertical => v1::SonarRole::Vertical,
        } as i32,
        range_count: ping.range_count() as u32,
        beam_count: ping.beam_count() as u32,
        bearings_rad: ping.bearings().to_vec(),
        ranges: Some(match ping.range_axis() {
            RangeAxis::Uniform { start, resolution } => v1::sonar_ping::Ranges::Uniform(v1::UniformRanges {
                start_m: *start,
                resolution_m: *resolution,
            }),
            RangeAxis::Explicit(r) => {
                v1::sonar_ping::Ranges::Explicit(v1::ExplicitRanges { ranges_m: r.clone() })
            }
        }),
        samples: Some(match ping.samples() {
            Samples::U8(v) => v1::sonar_ping::Samples::U8(v.clone()),
            Samples::U16(v) => v1::sonar_ping::Samples::U16Le(u16s_to_le(v)),
            Samples::F32(v) => v1::sonar_ping::Samples::F32(v1::Float32Samples { values: v.clone() }),
        }),
    }
}

/// A validated ping and its sonar from a wire message.
pub fn sonar_ping_from_wire(msg: v1::SonarPing) -> Result<(SonarRole, SonarPing), FieldError> {
    let role = match v1::SonarRole::try_from(msg.role) {
        Ok(v1::SonarRole::Horizontal) => SonarRole::Horizontal,
        Ok(v1::SonarRole::Vertical) => SonarRole::Vertical,
        _ => {
            return Err(FieldError::new(
                WHAT,
                "role",
                format_args!(
                    "is {}; expected SONAR_ROLE_HORIZONTAL or SONAR_ROLE_VERTICAL",
                    msg.role
                ),
            ));
        }
    };
    let range_axis = match msg.ranges {
        Some(v1::sonar_ping::Ranges::Uniform(u)) => RangeAxis::Uniform {
            start: u.start_m,
            resolution: u.resolution_m,
        },
        Some(v1::sonar_ping::Ranges::Explicit(e)) => RangeAxis::Explicit(e.ranges_m),
        None => {
            return Err(FieldError::new(
                WHAT,
                "ranges",
                "is missing: send uniform or explicit",
            ));
        }
    };
    let samples = match msg.samples {
        Some(v1::sonar_ping::Samples::U8(v)) => Samples::U8(v),
        Some(v1::sonar_ping::Samples::U16Le(v)) => Samples::U16(u16s_from_le(WHAT, "u16_le", "samples", &v)?),
        Some(v1::sonar_ping::Samples::F32(f)) => Samples::F32(f.values),
        None => {
            return Err(FieldError::new(
                WHAT,
                "samples",
                "is missing: send u8, u16_le or f32",
            ));
        }
    };
    let ping = SonarPing::new(
        msg.stamp_s,
        msg.range_count as usize,
        msg.beam_count as usize,
        msg.bearings_rad,
        range_axis,
        samples,
    )?;
    Ok((role, ping))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ping(samples: Samples) -> SonarPing {
        SonarPing::new(
            2.5,
            3,
            2,
            vec![-0.1, 0.1],
            RangeAxis::Uniform {
                start: 0.1,
                resolution: 0.01,
            },
            samples,
        )
        .unwrap()
    }

    #[test]
    fn pings_of_every_sample_type_survive_the_wire_and_bad_ones_are_named() {
        for samples in [
            Samples::U8(vec![1, 2, 3, 4, 5, 6]),
            Samples::U16(vec![1, 2, 300, 4, 5, 65535]),
            Samples::F32(vec![0.5, 1.0, 2.0, 3.0, 4.0, 5.0]),
        ] {
            let p = ping(samples);
            let back = sonar_ping_from_wire(sonar_ping_to_wire(SonarRole::Vertical, &p)).unwrap();
            assert_eq!(back, (SonarRole::Vertical, p));
        }
        let mut wire = sonar_ping_to_wire(SonarRole::Horizontal, &ping(Samples::U8(vec![0; 6])));
        wire.samples = Some(v1::sonar_ping::Samples::U8(vec![0; 5]));
        let err = sonar_ping_from_wire(wire.clone()).unwrap_err().to_string();
        assert!(err.contains("samples"), "{err}");
        wire.role = 0;
        let err = sonar_ping_from_wire(wire).unwrap_err().to_string();
        assert!(err.contains("role"), "{err}");
    }
}
