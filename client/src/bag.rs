//! `seamap bag`: what a rosbag2 MCAP file holds, and a vehicle's items out of it.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Subcommand;
use seamap_core::sensors::SensorData;
use seamap_ros2::bag::{BagItem, BagReader, VehicleBag, bag_info};
use seamap_ros2::binding::Ros2Binding;
use seamap_ros2::vehicle_topics::VehicleTopics;

#[derive(Debug, Subcommand)]
pub enum BagCommand {
    /// Topics, types, message counts and time span of a bag.
    Info {
        /// The bag (a rosbag2 `.mcap` file).
        file: PathBuf,
    },
}

pub fn run(command: &BagCommand) -> anyhow::Result<()> {
    match command {
        BagCommand::Info { file } => info(file),
    }
}

fn info(file: &Path) -> anyhow::Result<()> {
    let topics = bag_info(file)?;
    let seconds = |ns: u64| ns as f64 * 1e-9;
    let (first, last) = topics
        .iter()
        .fold((u64::MAX, 0), |(f, l), t| (f.min(t.first), l.max(t.last)));
    let total: u64 = topics.iter().map(|t| t.count).sum();
    println!("bag {}", file.display());
    if total == 0 {
        println!("no messages");
        return Ok(());
    }
    println!(
        "{total} messages on {} topics, {:.3} s from {:.3} to {:.3} (log time, s since the epoch)",
        topics.len(),
        seconds(last - first),
        seconds(first),
        seconds(last)
    );
    let width = topics.iter().map(|t| t.topic.len()).max().unwrap_or(5).max(5);
    let type_width = topics.iter().map(|t| t.type_name.len()).max().unwrap_or(4).max(4);
    println!(
        "{:width$}  {:type_width$}  {:>8}  {:>9}",
        "topic", "type", "messages", "rate (Hz)"
    );
    for t in &topics {
        let span = seconds(t.last - t.first);
        let rate = if t.count > 1 && span > 0.0 {
            format!("{:.2}", (t.count - 1) as f64 / span)
        } else {
            "-".into()
        };
        println!(
            "{:width$}  {:type_width$}  {:>8}  {:>9}",
            t.topic, t.type_name, t.count, rate
        );
    }
    Ok(())
}

/// Reads a binding file.
pub fn read_binding(path: &Path) -> anyhow::Result<Ros2Binding> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    Ros2Binding::from_toml(&text).with_context(|| path.display().to_string())
}

/// A vehicle's sensor items from a bag, as its binding names the topics. Messages that
/// are refused are printed (topic, type, field and why) and counted by `refused`;
/// reading stops at damage in the file, which `on_damage` receives.
pub fn vehicle_items(
    file: &Path,
    binding: Ros2Binding,
    mut refused: impl FnMut(&seamap_ros2::Ros2Error) + Send + 'static,
    mut on_damage: impl FnMut(anyhow::Error) + Send + 'static,
) -> anyhow::Result<Box<dyn Iterator<Item = SensorData> + Send>> {
    let bag = VehicleBag::new(BagReader::open(file)?, VehicleTopics::new(binding));
    Ok(Box::new(bag.filter_map(move |item| match item {
        Ok(BagItem::Item(data)) => Some(data),
        Ok(BagItem::Refused(e)) => {
            refused(&e);
            None
        }
        Err(e) => {
            on_damage(e.into());
            None
        }
    })))
}
