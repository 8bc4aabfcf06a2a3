//! CDR decoding of an Oculus-sized ping (512 beams × 500 ranges, u8): the message alone,
//! and through to a validated `SonarPing`. Target: ≤ 0.3 ms for the whole path.

use criterion::{Criterion, criterion_group, criterion_main};
use seamap_ros2::conventions::sonar_ping;
use seamap_ros2::msg::{Header, PingInfo, ProjectedSonarImage, RosMessage, SonarImageData, Time, Vector3};

fn oculus_ping() -> Vec<u8> {
    let (beams, ranges) = (512usize, 500usize);
    let aperture = 130f64.to_radians();
    ProjectedSonarImage {
        header: Header {
            stamp: Time {
                sec: 1_718_000_000,
                nanosec: 250_000_000,
            },
            frame_id: "sonar_h".into(),
        },
        ping_info: PingInfo {
            frequency: 7.5e5,
            sound_speed: 1500.0,
            tx_beamwidths: vec![0.0; beams],
            rx_beamwidths: vec![0.0; beams],
        },
        beam_directions: (0..beams)
            .map(|j| {
                let b = -aperture / 2.0 + aperture * j as f64 / (beams - 1) as f64;
                Vector3 {
                    x: 0.0,
                    y: -b.sin(),
                    z: b.cos(),
                }
            })
            .collect(),
        ranges: (0..ranges)
            .map(|i| 0.1 + 2.9 * i as f32 / (ranges - 1) as f32)
            .collect(),
        image: SonarImageData {
            is_bigendian: false,
            dtype: 0,
            beam_count: beams as u32,
            data: (0..beams * ranges).map(|k| (k * 31 % 251) as u8).collect(),
        },
    }
    .to_cdr()
}

fn decode(c: &mut Criterion) {
    let payload = oculus_ping();
    c.bench_function("ProjectedSonarImage 512x500 u8: CDR decode", |b| {
        b.iter(|| ProjectedSonarImage::from_cdr(std::hint::black_box(&payload)).unwrap())
    });
    c.bench_function("ProjectedSonarImage 512x500 u8: CDR decode + SonarPing", |b| {
        b.iter(|| {
            sonar_ping(&ProjectedSonarImage::from_cdr(std::hint::black_box(&payload)).unwrap()).unwrap()
        })
    });
}

criterion_group!(benches, decode);
criterion_main!(benches);
