//! `seamap bag`: what a rosbag2 bag holds, and a vehicle's items out of it.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Subcommand;
use seamap_core::correction::KeyframeStore;
use seamap_core::geometry::Transform;
use seamap_core::sensors::SensorData;
use seamap_core::vehicle::MapInput;
use seamap_ros2::bag::{BagItem, BagReader, VehicleBag, bag_info};
use seamap_ros2::binding::Ros2Binding;
use seamap_ros2::vehicle_topics::VehicleTopics;

#[derive(Debug, Subcommand)]
pub enum BagCommand {
    /// Topics, types, message counts and time span of a bag.
    Info {
        /// The bag: a rosbag2 directory (split or not), or one `.mcap` or `.db3` file.
        file: PathBuf,
    },
    /// Map a vehicle's bag here, without a server, with any of the five methods, and
    /// export the map (as a session of the same preset and method would map it).
    Map(MapBagArgs),
}

#[derive(Debug, clap::Args)]
pub struct MapBagArgs {
    /// The bag: a rosbag2 directory (split or not), or one `.mcap` or `.db3` file.
    file: PathBuf,
    /// The vehicle's ROS 2 binding (TOML; docs/ros2.md).
    #[arg(long)]
    ros2: PathBuf,
    /// The vehicle's rig file.
    #[arg(long)]
    rig: PathBuf,
    /// Method: gpc-ss-rgb, gp-ss-rgb, octo-ss-rgb, gp-s-rgb or gp-ss.
    #[arg(long, default_value = "gpc-ss-rgb")]
    method: String,
    /// Parameter preset: tank or marina.
    #[arg(long, default_value = "tank")]
    preset: String,
    /// Export the map: .bt (OctoMap), .ply, .pcd, .smap (snapshot) or .mcap (Foxglove).
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(command: &BagCommand) -> anyhow::Result<()> {
    match command {
        BagCommand::Info { file } => info(file),
        BagCommand::Map(args) => map(args),
    }
}

fn map(args: &MapBagArgs) -> anyhow::Result<()> {
    use seamap_core::Method;
    use seamap_core::fusion::Fuser;
    use seamap_core::mapping::map_stats;
    use seamap_core::sensors::VehicleRig;
    use seamap_core::session_data::SessionSpec;
    use seamap_core::vehicle::VehiclePipeline;

    let format = match &args.out {
        Some(path) => Some(seamap_core::formats::MapFormat::from_path(path).with_context(|| {
            format!(
                "{}: unknown export format (use .bt, .ply, .pcd, .smap or .mcap)",
                path.display()
            )
        })?),
        None => None,
    };
    let spec = SessionSpec {
        preset: args.preset.clone(),
        method: Method::from_slug(&args.method)?,
        ..SessionSpec::default()
    };
    let rig_toml =
        std::fs::read_to_string(&args.rig).with_context(|| format!("reading {}", args.rig.display()))?;
    let rig = VehicleRig::parse_toml(&rig_toml, "rig").with_context(|| args.rig.display().to_string())?;
    let binding = read_binding(&args.ros2)?;
    binding
        .check_for(spec.method)
        .with_context(|| args.ros2.display().to_string())?;
    let transforms = seamap_ros2::bag::static_transforms(&args.file, &binding.tf.static_topic)?;
    let rig = seamap_ros2::tf_rig::rig_with_tf(&rig, &binding, &transforms)
        .with_context(|| format!("{} and the bag's {}", args.rig.display(), binding.tf.static_topic))?;
    let fuser = Fuser::new(rig, spec.fusion_params()?)?;
    let mut pipeline = VehiclePipeline::new(std::sync::Arc::new(fuser));
    let mut map = spec.new_map()?;
    // Placed as the server places a vehicle's keyframes (in the vehicle frame, by its
    // alignment), so the map is the server's bit for bit; no points are kept: nothing
    // here is corrected later.
    let mut store = KeyframeStore::new(0);
    store.add_vehicle("bag", Transform::identity());
    let mut place = move |input: MapInput| {
        let (stamp, odom_pose, points) = input.into_keyframe_parts(&Transform::identity());
        store.place("bag", stamp, odom_pose, points)
    };
    let started = std::time::Instant::now();
    let refused = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let damage = std::sync::Arc::new(std::sync::Mutex::new(None::<String>));
    let (count, failed) = (std::sync::Arc::clone(&refused), std::sync::Arc::clone(&damage));
    let items = vehicle_items(
        &args.file,
        binding,
        move |e| {
            if count.fetch_add(1, std::sync::atomic::Ordering::Relaxed) < 20 {
                eprintln!("refused: {e}");
            }
        },
        move |e| *failed.lock().expect("error slot") = Some(format!("{e:#}")),
    )?;
    let (mut taken, mut stale, mut keyframes) = (0u64, 0u64, 0usize);
    let (mut first, mut last) = (f64::INFINITY, f64::NEG_INFINITY);
    for data in items {
        first = first.min(data.stamp());
        last = last.max(data.stamp());
        match pipeline.push(data) {
            Ok(clouds) => {
                taken += 1;
                for cloud in clouds {
                    map.insert(&place(cloud))?;
                    keyframes += 1;
                }
            }
            Err(e) => {
                stale += 1;
                if stale <= 20 {
                    eprintln!("not taken: {e}");
                }
            }
        }
    }
    for cloud in pipeline.finish() {
        map.insert(&place(cloud))?;
        keyframes += 1;
    }
    if let Some(e) = damage.lock().expect("error slot").take() {
        eprintln!("the bag is damaged, mapping stopped there: {e}");
    }
    let seconds = started.elapsed().as_secs_f64();
    let span = if last > first { last - first } else { 0.0 };
    let stats = map_stats(map.as_ref());
    println!(
        "mapped {span:.1} s of {} with {} in {seconds:.1} s ({:.1} × real time): {taken} items, {} refused, {stale} not taken, {keyframes} keyframes; {} voxels known ({} occupied, {} free)",
        args.file.display(),
        spec.method.label(),
        if seconds > 0.0 { span / seconds } else { 0.0 },
        refused.load(std::sync::atomic::Ordering::Relaxed),
        stats.known,
        stats.occupied,
        stats.free,
    );
    if let (Some(path), Some(format)) = (&args.out, format) {
        let mut out = std::io::BufWriter::new(
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
        );
        seamap_core::formats::write_map(&mut out, format, map.as_ref())
            .with_context(|| format!("writing {}", path.display()))?;
        std::io::Write::flush(&mut out)?;
    }
    Ok(())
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
