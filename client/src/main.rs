//! `seamap`: the command-line tool.

use clap::{Parser, Subcommand};
use tracing_subscriber::EnvFilter;

mod demo;
mod eval;
mod map;
mod progress;
mod sim;

/// seamap: opti-acoustic fusion and mapping for underwater vehicles.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Fuse a simulated pass past built-in targets and report what each stage produced.
    Demo(demo::DemoArgs),
    /// Map a KFC1 file of fused keyframes and print one timing summary line.
    Map(map::MapArgs),
    /// Run the paper's five methods on a simulated scene and score their maps.
    Eval(eval::EvalArgs),
    /// Render a scene's pass and write its streams as a recording, for replay.
    Sim(sim::SimArgs),
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("warn")))
        .with_writer(std::io::stderr)
        .init();
    match Cli::parse().command {
        Command::Demo(args) => demo::run(&args),
        Command::Map(args) => map::run(&args),
        Command::Eval(args) => eval::run(&args),
        Command::Sim(args) => sim::run(&args),
    }
}
