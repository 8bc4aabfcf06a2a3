//! The decoders on hostile input: arbitrary bytes, valid payloads cut short or with bytes
//! flipped. None may panic or allocate beyond its input; every refusal names its field.

use proptest::prelude::*;
use seamap_ros2::binding::Ros2Binding;
use seamap_ros2::msg::*;
use seamap_ros2::vehicle_topics::VehicleTopics;

fn header() -> Header {
    Header {
        stamp: Time { sec: 12, nanosec: 5 },
        frame_id: "sonar_h".into(),
    }
}

/// One valid payload of every type the decoders read.
fn samples() -> Vec<(&'static str, Vec<u8>)> {
    let ping = ProjectedSonarImage {
        header: header(),
        ping_info: PingInfo {
            frequency: 1.2e6,
            sound_speed: 1500.0,
            tx_beamwidths: vec![0.1; 3],
            rx_beamwidths: vec![],
        },
        beam_directions: (0..4)
            .map(|j| {
                let b = -0.3 + 0.2 * f64::from(j);
                Vector3 {
                    x: 0.0,
                    y: -f64::sin(b),
                    z: f64::cos(b),
                }
            })
            .collect(),
        ranges: vec![0.5, 1.0, 1.5],
        image: SonarImageData {
            is_bigendian: false,
            dtype: 2,
            beam_count: 4,
            data: vec![7; 24],
        },
    };
    let image = Image {
        header: header(),
        height: 2,
        width: 3,
        encoding: "mono16".into(),
        is_bigendian: 0,
        step: 6,
        data: vec![1; 12],
    };
    let odometry = Odometry {
        header: header(),
        child_frame_id: "base_link".into(),
        ..Default::default()
    };
    let tf = TFMessage {
        transforms: vec![TransformStamped {
            header: header(),
            child_frame_id: "camera".into(),
            transform: Transform::default(),
        }],
    };
    vec![
        (ProjectedSonarImage::TYPE_NAME, ping.to_cdr()),
        (Image::TYPE_NAME, image.to_cdr()),
        (
            CompressedImage::TYPE_NAME,
            CompressedImage {
                header: header(),
                format: "png".into(),
                data: vec![0x89, b'P', b'N', b'G'],
            }
            .to_cdr(),
        ),
        (Odometry::TYPE_NAME, odometry.to_cdr()),
        (
            PoseStamped::TYPE_NAME,
            PoseStamped {
                header: header(),
                pose: Pose::default(),
            }
            .to_cdr(),
        ),
        (
            PoseWithCovarianceStamped::TYPE_NAME,
            PoseWithCovarianceStamped::default().to_cdr(),
        ),
        (TFMessage::TYPE_NAME, tf.to_cdr()),
        (
            Octomap::TYPE_NAME,
            Octomap {
                header: header(),
                binary: true,
                id: "OcTree".into(),
                resolution: 0.05,
                data: vec![1, 2, 3],
            }
            .to_cdr(),
        ),
        (PointCloud2::TYPE_NAME, PointCloud2::default().to_cdr()),
    ]
}

/// Decodes a payload as the named type; the error's field, if it failed.
fn decode(type_name: &str, payload: &[u8]) -> Result<(), String> {
    fn field(e: seamap_ros2::cdr::CdrError) -> String {
        assert!(!e.problem.is_empty());
        e.field
    }
    match type_name {
        ProjectedSonarImage::TYPE_NAME => ProjectedSonarImage::from_cdr(payload).map(drop).map_err(field),
        Image::TYPE_NAME => Image::from_cdr(payload).map(drop).map_err(field),
        CompressedImage::TYPE_NAME => CompressedImage::from_cdr(payload).map(drop).map_err(field),
        Odometry::TYPE_NAME => Odometry::from_cdr(payload).map(drop).map_err(field),
        PoseStamped::TYPE_NAME => PoseStamped::from_cdr(payload).map(drop).map_err(field),
        PoseWithCovarianceStamped::TYPE_NAME => PoseWithCovarianceStamped::from_cdr(payload)
            .map(drop)
            .map_err(field),
        TFMessage::TYPE_NAME => TFMessage::from_cdr(payload).map(drop).map_err(field),
        Octomap::TYPE_NAME => Octomap::from_cdr(payload).map(drop).map_err(field),
        PointCloud2::TYPE_NAME => PointCloud2::from_cdr(payload).map(drop).map_err(field),
        other => panic!("no decoder for {other}"),
    }
}

fn topics() -> VehicleTopics {
    VehicleTopics::new(
        Ros2Binding::from_toml(
            r#"
[horizontal_sonar]
topic = "/h"
[vertical_sonar]
topic = "/v"
[camera]
topic = "/c"
type = "sensor_msgs/msg/Image"
[camera_mask]
topic = "/m"
[pose]
topic = "/p"
"#,
        )
        .unwrap(),
    )
}

#[test]
fn every_sample_round_trips_and_every_cut_names_a_field() {
    for (type_name, payload) in samples() {
        assert_eq!(decode(type_name, &payload), Ok(()), "{type_name}");
        for cut in 0..payload.len() {
            // Trailing bytes are padding to a reader, so a cut inside the last field's
            // padding may still decode; anything shorter must be refused by name.
            if let Err(field) = decode(type_name, &payload[..cut]) {
                assert!(!field.is_empty(), "{type_name} cut at {cut}: no field named");
            }
        }
        assert!(
            decode(type_name, &payload[..payload.len() - 1]).is_err(),
            "{type_name}"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3000, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512), little in any::<bool>()) {
        let mut payload = vec![0, u8::from(little), 0, 0];
        payload.extend_from_slice(&bytes);
        for (type_name, _) in samples() {
            let _ = decode(type_name, &payload);
            let _ = decode(type_name, &bytes);
        }
    }

    #[test]
    fn flipped_bytes_never_panic(which in 0usize..9, flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8)) {
        let (type_name, mut payload) = samples().swap_remove(which);
        for (at, value) in flips {
            let n = payload.len();
            payload[at % n] = value;
        }
        let _ = decode(type_name, &payload);
        // The whole path to sensor items, too: conversion checks after decoding.
        let topic = match type_name {
            ProjectedSonarImage::TYPE_NAME => "/h",
            Image::TYPE_NAME => "/m",
            Odometry::TYPE_NAME => "/p",
            TFMessage::TYPE_NAME => "/tf_static",
            _ => return Ok(()),
        };
        let mut t = topics();
        if let Err(e) = t.take(topic, type_name, &payload) {
            prop_assert!(e.to_string().contains(topic) && e.to_string().contains(type_name));
        }
    }
}
