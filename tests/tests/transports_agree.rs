//! One pass, two ways in: the same vehicle's messages streamed over gRPC into one session
//! and published over Zenoh (one key per sensor, so the streams interleave as Zenoh
//! delivers them) into another make the same map, voxel for voxel, with the same
//! counters. Admission is one path whatever the transport; this checks that the
//! transports hand it the same items. ROS 2 messages carry what the proto messages do at
//! other precisions (float32 ranges, nanosecond stamps), so its agreement is checked
//! against a recording of exactly what a bag carries (`ros2_bag.rs`).

use seamap_client::SeamapClient;
use seamap_client::ingest::Pace;
use seamap_proto::v1;
use seamap_tests::{
    ServerProcess, demo_messages, free_port, publish_over_zenoh, vehicle_counters, wait_for_subscriber,
    wait_until_taken,
};

const RIG: &str = include_str!("../../deploy/rigs/tank.toml");

/// Every voxel with data in `session`, whatever its state.
async fn every_voxel(client: &mut SeamapClient, session: &str) -> v1::VoxelColumns {
    let corner = |v| Some(v1::Point { x: v, y: v, z: v });
    let request = v1::BoxRequest {
        session_id: session.into(),
        min: corner(-20.0),
        max: corner(20.0),
        occupied: true,
        free: true,
        unknown: true,
    };
    client.voxels_in_box(request).await.unwrap().voxels.unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_same_pass_over_grpc_and_over_zenoh_makes_the_same_map() {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let server = ServerProcess::start(&["--zenoh-listen", &endpoint, "--log", "warn"]);
    let mut client = SeamapClient::connect(&server.grpc_url()).await.unwrap();
    for session in ["via-grpc", "via-zenoh"] {
        client
            .create_session(session, v1::SessionSpec::default())
            .await
            .unwrap();
        client.register_vehicle(session, "rov1", RIG, None).await.unwrap();
    }
    let messages = demo_messages("rov1", 6.0);
    let sent = messages.len() as u64;

    let report = client
        .stream("via-grpc", messages.clone(), Pace::AsFastAsPossible, |_| {})
        .await
        .unwrap();
    assert_eq!(report.last.accepted, sent);

    let peer = seamap_client::zenoh_peer(&endpoint, &Default::default())
        .await
        .unwrap();
    for sensor in ["pose", "sonar/horizontal", "sonar/vertical", "camera/front"] {
        wait_for_subscriber(&peer, &format!("seamap/via-zenoh/rov1/{sensor}")).await;
    }
    publish_over_zenoh(&peer, "via-zenoh", &messages).await;
    wait_until_taken(&client, "via-zenoh", "rov1", sent).await;

    // Closing maps what the pipelines still buffer.
    let grpc = client.close_session("via-grpc").await.unwrap();
    let zenoh = client.close_session("via-zenoh").await.unwrap();
    let (grpc_counters, zenoh_counters) = (
        vehicle_counters(&mut client, "via-grpc", "rov1").await,
        vehicle_counters(&mut client, "via-zenoh", "rov1").await,
    );
    assert!(grpc_counters.keyframes > 10, "{grpc_counters:?}");
    assert_eq!(grpc_counters, zenoh_counters);
    assert_eq!(grpc.statistics, zenoh.statistics);

    let (grpc_voxels, zenoh_voxels) = (
        every_voxel(&mut client, "via-grpc").await,
        every_voxel(&mut client, "via-zenoh").await,
    );
    assert!(grpc_voxels.probability.len() > 100, "a map was made");
    assert!(grpc_voxels == zenoh_voxels, "the maps differ");
}
