//! `seamap`: the command-line tool.

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use std::process::ExitCode;
use tracing_subscriber::EnvFilter;

mod bag;
mod bench;
mod correct;
mod eval;
mod fuse;
mod map;
mod progress;
mod query;
mod session;
mod sim;
mod stream;
mod tf_static;

/// seamap: opti-acoustic fusion and mapping for underwater vehicles.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    #[command(flatten)]
    server: Server,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Fuse a simulated pass past built-in targets and report what each stage produced.
    Fuse(fuse::FuseArgs),
    /// Map a KFC1 file of fused keyframes and print one timing summary line.
    Map(map::MapArgs),
    /// Run the paper's five methods on a simulated scene and score their maps.
    Eval(eval::EvalArgs),
    /// Render a scene's pass and write its streams as a recording, for replay.
    Sim(sim::SimArgs),
    /// Create, list, show, close or delete sessions on a server.
    #[command(subcommand)]
    Session(session::SessionCommand),
    /// Register vehicles in a session.
    #[command(subcommand)]
    Vehicle(VehicleCommand),
    /// Stream a recording, a rosbag2 bag or a simulated scene into a session.
    Stream(stream::StreamArgs),
    /// Look into rosbag2 bags (MCAP or SQLite, split or not).
    #[command(subcommand)]
    Bag(bag::BagCommand),
    /// Correct a vehicle's navigation: a loop closure's trajectory or a new map → odom.
    Correct(correct::CorrectArgs),
    /// Ask a session's map: occupancy at points, in a box, along a ray, statistics.
    #[command(subcommand)]
    Query(query::QueryCommand),
    /// Download a session's map as PLY, OctoMap .bt, PCD or a seamap snapshot.
    Export(query::ExportArgs),
    /// Follow a session's map changes as they happen.
    Watch(query::WatchArgs),
    /// Load a server: several vehicles streaming at real time, then timed point queries.
    Bench(bench::BenchArgs),
}

#[derive(Debug, Subcommand)]
enum VehicleCommand {
    /// Register a vehicle with its rig and alignment.
    Add(session::VehicleAddArgs),
}

/// Where the server is.
#[derive(Debug, Clone, Args)]
pub struct Server {
    /// The server's gRPC URL [default: http://127.0.0.1:50051]; `eval` runs through it
    /// when given.
    #[arg(long = "server", env = "SEAMAP_SERVER", global = true, value_name = "URL")]
    pub url: Option<String>,
    /// The API token every call carries (`seamap-server token create`; docs/security.md).
    #[arg(
        long,
        env = "SEAMAP_TOKEN",
        global = true,
        value_name = "TOKEN",
        hide_env_values = true
    )]
    pub token: Option<String>,
    /// Certificate authorities (PEM) to trust for an `https://` server's certificate (and
    /// a `tls/` Zenoh endpoint's).
    #[arg(long, env = "SEAMAP_CA", global = true, value_name = "FILE")]
    pub ca: Option<std::path::PathBuf>,
    /// The Zenoh user to log in as (the server's zenoh.auth; docs/security.md).
    #[arg(
        long,
        env = "SEAMAP_ZENOH_USER",
        global = true,
        value_name = "USER",
        requires = "zenoh_password"
    )]
    pub zenoh_user: Option<String>,
    /// Its password (best given in the environment).
    #[arg(
        long,
        env = "SEAMAP_ZENOH_PASSWORD",
        global = true,
        value_name = "PASSWORD",
        hide_env_values = true,
        requires = "zenoh_user"
    )]
    pub zenoh_password: Option<String>,
}

impl Server {
    /// The URL given, or the local default.
    pub fn url(&self) -> &str {
        self.url.as_deref().unwrap_or("http://127.0.0.1:50051")
    }

    /// How Zenoh peers of this client log in.
    pub fn zenoh_login(&self) -> seamap_client::ZenohLogin {
        seamap_client::ZenohLogin {
            user: self.zenoh_user.clone().zip(self.zenoh_password.clone()),
            ca: self.ca.clone(),
        }
    }

    /// Connects to it.
    pub async fn connect(&self) -> anyhow::Result<seamap_client::SeamapClient> {
        let client = match &self.ca {
            Some(path) => {
                let pem = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
                seamap_client::SeamapClient::connect_tls(self.url(), &pem).await?
            }
            None => seamap_client::SeamapClient::connect(self.url()).await?,
        };
        match &self.token {
            Some(token) => client.with_token(token),
            None => Ok(client),
        }
    }
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("warn")))
        .with_writer(std::io::stderr)
        .init();
    match run(&Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            // The chain of causes on one line, never a backtrace (whatever RUST_BACKTRACE says);
            // a server's refusal by its message and code, not tonic's debugging form.
            eprintln!("error: {}", seamap_client::error_text::error_text(&error));
            ExitCode::FAILURE
        }
    }
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    let server = &cli.server;
    match &cli.command {
        Command::Fuse(args) => fuse::run(args),
        Command::Map(args) => map::run(args),
        Command::Eval(args) => eval::run(args, server),
        Command::Sim(args) => sim::run(args),
        Command::Session(command) => block_on(session::run(server, command)),
        Command::Vehicle(VehicleCommand::Add(args)) => block_on(session::add_vehicle(server, args)),
        Command::Stream(args) => block_on(stream::run(server, args)),
        Command::Bag(command) => bag::run(command),
        Command::Correct(args) => block_on(correct::run(server, args)),
        Command::Query(command) => block_on(query::run(server, command)),
        Command::Export(args) => block_on(query::export(server, args)),
        Command::Watch(args) => block_on(query::watch(server, args)),
        Command::Bench(args) => block_on(bench::run(server, args)),
    }
}

/// Runs a network command to completion.
fn block_on(command: impl Future<Output = anyhow::Result<()>>) -> anyhow::Result<()> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?
        .block_on(command)
}
