//! What `ros2 run rmw_zenoh_cpp rmw_zenohd` is: a Zenoh router opened with rmw_zenoh's
//! router configuration, here the workspace's `zenoh` crate loading the vendored
//! `tests/ros2/rmw_zenoh/DEFAULT_RMW_ZENOH_ROUTER_CONFIG.json5`. The one change is the
//! listen endpoint (rmw_zenohd's `ZENOH_CONFIG_OVERRIDE='listen/endpoints=[…]'`), so that
//! tests running at once each have their own router.
//!
//! Usage: `rmw_zenohd CONFIG.json5 LISTEN_ENDPOINT`. Prints `router <zid> listening on
//! <endpoint>` once it listens, and runs until it is killed or its stdin closes.

use anyhow::Context;

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let (Some(file), Some(listen)) = (args.next(), args.next()) else {
        anyhow::bail!("usage: rmw_zenohd CONFIG.json5 LISTEN_ENDPOINT");
    };
    let mut config = zenoh::Config::from_file(&file).map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
    config
        .insert_json5("listen/endpoints", &serde_json::to_string(&[&listen])?)
        .map_err(|e| anyhow::anyhow!("listen/endpoints: {e}"))?;
    let router = zenoh::open(config)
        .await
        .map_err(|e| anyhow::anyhow!("opening the router: {e}"))?;
    println!("router {} listening on {listen}", router.zid());
    // Until stdin closes: a test that dies takes its router with it.
    tokio::task::spawn_blocking(|| std::io::copy(&mut std::io::stdin(), &mut std::io::sink()))
        .await
        .context("waiting on stdin")??;
    router
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the router: {e}"))?;
    Ok(())
}
