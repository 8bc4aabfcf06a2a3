//! `seamap map`: offline mapping of recorded keyframes (KFC1), timed per keyframe.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use seamap_core::formats::{MapFormat, kfc, write_map};
use seamap_core::mapping::{Backend, Scan, map_stats, new_map};

#[derive(Debug, Args)]
pub struct MapArgs {
    /// KFC1 file of fused keyframes.
    file: PathBuf,
    /// Mapping backend.
    #[arg(long, value_enum, default_value_t = BackendArg::Gpc)]
    backend: BackendArg,
    /// Parameter preset.
    #[arg(long, default_value = "tank")]
    params: String,
    /// Export the map: .bt (OctoMap), .ply, .pcd, .smap (snapshot) or .mcap (Foxglove).
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum BackendArg {
    /// Heteroscedastic GP, the paper's method.
    Gpc,
    /// GP with one noise for every point.
    Gp,
    /// Log-odds occupancy (OctoMap's model).
    Logodds,
}

pub fn run(args: &MapArgs) -> anyhow::Result<()> {
    let format = match &args.out {
        Some(path) => Some(MapFormat::from_path(path).with_context(|| {
            format!(
                "{}: unknown export format (use .bt, .ply, .pcd, .smap or .mcap)",
                path.display()
            )
        })?),
        None => None,
    };
    let file = std::fs::File::open(&args.file).with_context(|| format!("opening {}", args.file.display()))?;
    let keyframes = kfc::read(&mut std::io::BufReader::new(file))
        .with_context(|| format!("reading {}", args.file.display()))?;
    if keyframes.is_empty() {
        bail!("{}: no keyframes", args.file.display());
    }
    let backend = match args.backend {
        BackendArg::Gpc => Backend::Gpc,
        BackendArg::Gp => Backend::Gp,
        BackendArg::Logodds => Backend::LogOdds,
    };
    let mut map = new_map(backend, &args.params)?;
    let scans: Vec<Scan> = keyframes.iter().map(Scan::from).collect();
    let points: usize = scans.iter().map(|s| s.points.len()).sum();
    let mut ms = Vec::with_capacity(scans.len());
    let started = Instant::now();
    for (i, scan) in scans.iter().enumerate() {
        let t0 = Instant::now();
        map.insert(scan).with_context(|| format!("keyframe {i}"))?;
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    let total = started.elapsed().as_secs_f64();
    let mean = ms.iter().sum::<f64>() / ms.len() as f64;
    ms.sort_by(f64::total_cmp);
    let median = ms[ms.len() / 2];
    let stats = map_stats(map.as_ref());
    println!(
        "keyframes={} points={points} mean_ms={mean:.3} median_ms={median:.3} total_s={total:.3} occupied={} \
         known={} memory_bytes={}",
        scans.len(),
        stats.occupied,
        stats.known,
        stats.memory_bytes
    );
    if let (Some(path), Some(format)) = (&args.out, format) {
        let mut out = std::io::BufWriter::new(
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
        );
        write_map(&mut out, format, map.as_ref()).with_context(|| format!("writing {}", path.display()))?;
        std::io::Write::flush(&mut out)?;
    }
    Ok(())
}
