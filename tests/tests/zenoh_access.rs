//! Zenoh's own authentication and access control, configured from seamap's settings
//! (`[zenoh.auth]`), on the real server: real Zenoh peers (seamap's client library, and
//! Python's eclipse-zenoh) log in with Zenoh's user/password over TCP and TLS. A peer
//! without credentials or with a wrong password cannot publish into seamap's key space
//! nor ask it anything; a read user cannot ingest, an ingest user cannot read, and
//! neither reaches a session its scopes do not name.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use prost::Message;
use seamap_client::{SeamapClient, ZenohLogin};
use seamap_proto::v1;
use seamap_tests::certificates::{certificates, write, write_certificates};
use seamap_tests::{
    ServerProcess, free_port, pose_messages, publish_over_zenoh, python, tank_session, wait_for_subscriber,
    wait_until,
};

fn login(user: &str, password: &str, ca: Option<&Path>) -> ZenohLogin {
    ZenohLogin {
        user: Some((user.into(), password.into())),
        ca: ca.map(Path::to_path_buf),
    }
}

/// Puts `n` poses of `rov1` into `session`, 20 ms apart from stamp 0.
async fn put_poses(peer: &zenoh::Session, session: &str, n: usize) {
    publish_over_zenoh(peer, session, &pose_messages("rov1", n)).await;
}

/// The first answer to a query, or `None` when none came.
async fn answer(peer: &zenoh::Session, key: &str) -> Option<Vec<u8>> {
    let replies = peer.get(key).timeout(Duration::from_secs(2)).await.unwrap();
    let reply = replies.recv_async().await.ok()?;
    Some(reply.result().ok()?.payload().to_bytes().into_owned())
}

/// Items `rov1` of `session` has had taken.
async fn received(client: &mut SeamapClient, session: &str) -> u64 {
    let info = client.get_session(session).await.unwrap();
    let rov1 = info.vehicles.iter().find(|v| v.vehicle_id == "rov1").unwrap();
    let counters = rov1.counters.unwrap();
    assert_eq!(counters.rejected, 0, "{counters:?}");
    counters.received
}

/// Waits until `rov1` of `session` has had `n` items taken, then checks no more came.
async fn wait_received(client: &mut SeamapClient, session: &str, n: u64) {
    let watching = &*client;
    wait_until(
        &format!("{session}: {n} items taken"),
        Duration::from_secs(30),
        move || {
            let mut client = watching.clone();
            async move { received(&mut client, session).await >= n }
        },
    )
    .await;
    // No more must come, and no event marks that: a bounded pause (time on purpose)
    // after the items that were to come did.
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(received(client, session).await, n, "{session}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn zenoh_peers_log_in_and_do_only_what_their_scopes_allow() {
    let dir = std::env::temp_dir().join(format!("seamap-zenoh-access-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (ca, cert, key) = write_certificates(&dir, &certificates("seamap zenoh"));
    let users = write(
        &dir,
        "zenoh-users",
        "rov1:rov1-secret\nplanner:planner-secret\nother:other-secret\n",
    );
    let (tcp, tls) = (
        format!("tcp/127.0.0.1:{}", free_port()),
        format!("tls/localhost:{}", free_port()),
    );
    let config = write(
        &dir,
        "seamap.toml",
        &format!(
            r#"
[tls]
cert_file = {cert:?}
key_file = {key:?}

[zenoh]
listen = ["{tcp}", "{tls}"]

[zenoh.auth]
users_file = {users:?}

[[zenoh.auth.users]]
name = "rov1"
scopes = ["ingest:dive-a"]

[[zenoh.auth.users]]
name = "planner"
scopes = ["read:dive-a"]

[[zenoh.auth.users]]
name = "other"
scopes = ["ingest:dive-b"]
"#
        ),
    );
    let server = ServerProcess::start(&["--config", config.to_str().unwrap(), "--log", "warn"]);
    let ca_pem = std::fs::read(&ca).unwrap();
    let url = format!("https://localhost:{}", server.grpc.port());
    let mut client = SeamapClient::connect_tls(&url, &ca_pem).await.unwrap();
    for session in ["dive-a", "dive-b"] {
        tank_session(&mut client, session, "rov1").await;
    }

    let anonymous = seamap_client::zenoh_peer(&tcp, &ZenohLogin::default())
        .await
        .unwrap();
    let wrong = seamap_client::zenoh_peer(&tcp, &login("rov1", "guess", None))
        .await
        .unwrap();
    let rov1 = seamap_client::zenoh_peer(&tls, &login("rov1", "rov1-secret", Some(&ca)))
        .await
        .unwrap();
    let planner = seamap_client::zenoh_peer(&tcp, &login("planner", "planner-secret", None))
        .await
        .unwrap();
    let other = seamap_client::zenoh_peer(&tcp, &login("other", "other-secret", None))
        .await
        .unwrap();
    // Only the peers that logged in are linked to the server.
    let linked = |peer: &zenoh::Session| {
        let peer = peer.clone();
        async move { peer.info().peers_zid().await.count() }
    };
    wait_until(
        "rov1, planner and other linked to the server",
        Duration::from_secs(10),
        || {
            let counts = [linked(&rov1), linked(&planner), linked(&other)];
            async move {
                for count in counts {
                    if count.await != 1 {
                        return false;
                    }
                }
                true
            }
        },
    )
    .await;
    // The declarations exchanged: each linked peer knows seamap's subscriber of the keys
    // it puts on, so what is dropped below is dropped by the server's access control.
    for (peer, key) in [
        (&rov1, "seamap/dive-a/rov1/pose"),
        (&rov1, "seamap/dive-b/rov1/pose"),
        (&planner, "seamap/dive-a/rov1/pose"),
        (&other, "seamap/dive-a/rov1/pose"),
        (&other, "seamap/dive-b/rov1/pose"),
    ] {
        wait_for_subscriber(peer, key).await;
    }
    assert_eq!(
        linked(&anonymous).await,
        0,
        "a peer without credentials is linked"
    );
    assert_eq!(linked(&wrong).await, 0, "a peer with a wrong password is linked");

    // Puts into dive-a by everyone but rov1 are dropped before seamap sees them.
    put_poses(&anonymous, "dive-a", 5).await;
    put_poses(&wrong, "dive-a", 5).await;
    put_poses(&planner, "dive-a", 5).await; // read only
    put_poses(&other, "dive-a", 5).await; // another session's vehicle
    // Nothing must arrive, and no event marks that: a bounded pause (time on purpose),
    // the puts having been routed to the server (its subscriber known to each peer).
    tokio::time::sleep(Duration::from_secs(1)).await;
    assert_eq!(received(&mut client, "dive-a").await, 0);
    put_poses(&rov1, "dive-a", 5).await;
    wait_received(&mut client, "dive-a", 5).await;
    // rov1 may not stream into dive-b; other may.
    put_poses(&rov1, "dive-b", 5).await;
    // As above: a bounded pause, rov1's puts into dive-a having just got through.
    tokio::time::sleep(Duration::from_secs(1)).await;
    assert_eq!(received(&mut client, "dive-b").await, 0);
    put_poses(&other, "dive-b", 3).await;
    wait_received(&mut client, "dive-b", 3).await;

    // Queries: the planner reads dive-a only; an ingest user asks where to resume.
    let statistics = answer(&planner, "seamap/dive-a/map/statistics")
        .await
        .expect("an answer");
    v1::MapStatistics::decode(statistics.as_slice()).unwrap();
    assert_eq!(answer(&planner, "seamap/dive-b/map/statistics").await, None);
    assert_eq!(answer(&planner, "seamap/dive-a/rov1/held").await, None);
    assert_eq!(answer(&rov1, "seamap/dive-a/map/statistics").await, None);
    assert_eq!(answer(&anonymous, "seamap/dive-a/map/statistics").await, None);
    let held = answer(&rov1, "seamap/dive-a/rov1/held").await.expect("an answer");
    let newest = v1::HeldStamps::decode(held.as_slice()).unwrap().pose_s.unwrap();
    assert!((newest - 0.08).abs() < 1e-12, "{newest}");
    assert_eq!(answer(&rov1, "seamap/dive-b/rov1/held").await, None);
    assert!(answer(&other, "seamap/dive-b/rov1/held").await.is_some());

    // Python's eclipse-zenoh logs in over TLS as the planner; without a login, nothing.
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/zenoh_query.py");
    let query = |user: Option<(&str, &str)>| {
        let mut command = Command::new(python());
        command
            .arg(&script)
            .args([tls.as_str(), "dive-a", "0,0,0"])
            .env("SEAMAP_CA", &ca)
            .env_remove("SEAMAP_ZENOH_USER");
        if let Some((user, password)) = user {
            command
                .env("SEAMAP_ZENOH_USER", user)
                .env("SEAMAP_ZENOH_PASSWORD", password);
        }
        command.output().unwrap()
    };
    let out = query(Some(("planner", "planner-secret")));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let said: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(said["state"][0], "VOXEL_STATE_UNKNOWN");
    let out = query(None);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no reply"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn zenoh_auth_settings_that_cannot_hold_are_refused_by_name() {
    let dir = std::env::temp_dir().join(format!("seamap-zenoh-auth-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let users = write(&dir, "zenoh-users", "rov1:secret\n");
    let check = |zenoh: &str| {
        let config = write(&dir, "seamap.toml", zenoh);
        let out = Command::new(seamap_tests::workspace_binary("seamap-server"))
            .args([
                "--config",
                config.to_str().unwrap(),
                "--ephemeral",
                "--check-config",
            ])
            .output()
            .unwrap();
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let auth = format!("[zenoh.auth]\nusers_file = {users:?}\n");
    // On any interface with Zenoh's login it starts; without, it is refused.
    let open = format!(
        "[zenoh]\nlisten = [\"tcp/0.0.0.0:0\"]\n{auth}[[zenoh.auth.users]]\nname = \"rov1\"\nscopes = [\"ingest:*\"]\n"
    );
    let (ok, said) = check(&open);
    assert!(ok, "{said}");
    let (ok, said) = check("[zenoh]\nlisten = [\"tcp/0.0.0.0:0\"]\n");
    assert!(!ok && said.contains("zenoh.auth"), "{said}");
    for (zenoh, named) in [
        (
            format!("[zenoh]\nconnect = [\"tcp/10.0.0.9:7447\"]\n{auth}"),
            "zenoh.connect",
        ),
        (format!("[zenoh]\nmode = \"client\"\n{auth}"), "zenoh.mode"),
        (
            format!("{auth}[[zenoh.auth.users]]\nname = \"rov9\"\n"),
            "\"rov9\"",
        ),
        (
            format!("{auth}[[zenoh.auth.users]]\nname = \"rov1\"\nscopes = [\"ingest:a/b\"]\n"),
            "a/b",
        ),
        (
            "[zenoh.auth]\nusers_file = \"/nonexistent/users\"\n".into(),
            "/nonexistent/users",
        ),
        (
            "[zenoh]\nlisten = [\"tls/127.0.0.1:0\"]\n".into(),
            "tls.cert_file",
        ),
    ] {
        let (ok, said) = check(&zenoh);
        assert!(!ok && said.contains(named), "{zenoh}: {said}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
