//! Map exports read back by the tools their users have: OctoMap (Debian's octomap-tools and
//! liboctomap) for `.bt`, Open3D for PLY and PCD; and the own snapshot, exactly.

use std::collections::BTreeSet;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};

use seamap_core::formats::{MapFormat, kfc, snapshot, write_map};
use seamap_core::mapping::{Backend, OccupancyMap, StateFilter, VoxelKey, VoxelState, voxels_sorted};
use seamap_tests::{mapped_demo_pass, octomap_leaves, octomap_tool, python, run_tool};

fn temp(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name)
}

fn export(map: &dyn OccupancyMap, path: &Path) {
    let mut file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    write_map(&mut file, MapFormat::from_path(path).unwrap(), map).unwrap();
}

fn keys_of(map: &dyn OccupancyMap, state: VoxelState) -> BTreeSet<VoxelKey> {
    map.known_voxels_unsorted()
        .filter(|(_, e)| e.state == state)
        .map(|(k, _)| k)
        .collect()
}

#[test]
fn octomap_reads_our_bt_with_the_same_voxel_states() {
    for backend in [Backend::Gpc, Backend::LogOdds] {
        let (map, _) = mapped_demo_pass(backend, 2.0);
        let bt = temp(&format!("export-{backend:?}.bt"));
        export(map.as_ref(), &bt);
        // Debian's converter loads it and writes it again as a full .ot tree.
        let ot = bt.with_extension("ot");
        run_tool(Path::new("convert_octree"), &[bt.as_os_str(), ot.as_os_str()]);
        assert!(std::fs::metadata(&ot).unwrap().len() > 0);
        let (occupied, free) = octomap_leaves(&bt, map.grid().resolution(), &temp(""));
        assert!(occupied.len() > 100, "{backend:?}: {} occupied", occupied.len());
        assert_eq!(
            occupied,
            keys_of(map.as_ref(), VoxelState::Occupied),
            "{backend:?}: occupied voxels differ"
        );
        assert_eq!(
            free,
            keys_of(map.as_ref(), VoxelState::Free),
            "{backend:?}: free voxels differ"
        );
    }
}

#[test]
fn the_log_odds_backend_agrees_with_octomap_on_the_same_keyframes() {
    let (ours, clouds) = mapped_demo_pass(Backend::LogOdds, 3.0);
    let kfc_path = temp("agree.kfc");
    let keyframes: Vec<kfc::Keyframe> = clouds.iter().map(kfc::Keyframe::from).collect();
    kfc::write(&mut std::fs::File::create(&kfc_path).unwrap(), &keyframes).unwrap();
    let theirs_bt = temp("agree-octomap.bt");
    let summary = run_tool(
        &octomap_tool("kfc_octomap", &temp("")),
        &[kfc_path.as_os_str(), OsStr::new("0.025"), theirs_bt.as_os_str()],
    );
    assert!(
        summary.starts_with(&format!("keyframes={} ", clouds.len())),
        "{summary}"
    );
    let (occupied, free) = octomap_leaves(&theirs_bt, 0.025, &temp(""));
    // Our map was built from the f64 clouds, OctoMap's from the f32 file and its own ray
    // casting in f32: voxels on a boundary may fall either way, nothing more.
    let agree = |a: &BTreeSet<VoxelKey>, b: &BTreeSet<VoxelKey>| {
        a.intersection(b).count() as f64 / a.union(b).count() as f64
    };
    let (ours_occupied, ours_free) = (
        keys_of(ours.as_ref(), VoxelState::Occupied),
        keys_of(ours.as_ref(), VoxelState::Free),
    );
    let (j_occ, j_free) = (agree(&occupied, &ours_occupied), agree(&free, &ours_free));
    eprintln!(
        "log-odds vs OctoMap: occupied {} vs {} (Jaccard {j_occ:.4}), free {} vs {} (Jaccard {j_free:.4})",
        ours_occupied.len(),
        occupied.len(),
        ours_free.len(),
        free.len()
    );
    assert!(
        j_occ > 0.999 && j_free > 0.999,
        "Jaccard occupied {j_occ}, free {j_free} ({} vs {} occupied)",
        ours_occupied.len(),
        occupied.len()
    );
}

#[test]
fn open3d_reads_our_ply_and_pcd() {
    let (map, _) = mapped_demo_pass(Backend::Gpc, 2.0);
    let occupied = voxels_sorted(map.as_ref(), StateFilter::OCCUPIED);
    let centre = map.grid().key_to_pos(occupied[0].0);
    for name in ["export.ply", "export.pcd"] {
        let path = temp(name);
        export(map.as_ref(), &path);
        let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("python/read_cloud.py");
        let out = run_tool(&python(), &[script.as_os_str(), path.as_os_str()]);
        let count: usize = field(&out, "count").parse().unwrap();
        assert_eq!(count, occupied.len(), "{name}: {out}");
        assert_eq!(field(&out, "has_colors"), "true", "{name}: {out}");
        let first: Vec<f64> = field(&out, "first")
            .trim_matches(['[', ']'])
            .split(',')
            .map(|v| v.trim().parse().unwrap())
            .collect();
        assert!(
            (first[0] - centre.x).abs() < 1e-6 && (first[2] - centre.z).abs() < 1e-6,
            "{name}: {out}"
        );
    }
}

/// One field of the reader's JSON line, as text.
fn field<'a>(json: &'a str, name: &str) -> &'a str {
    let start = json
        .find(&format!("\"{name}\": "))
        .unwrap_or_else(|| panic!("no {name} in {json}"))
        + name.len()
        + 4;
    let rest = &json[start..];
    let end = if rest.starts_with('[') {
        rest.find(']').unwrap() + 1
    } else {
        rest.find([',', '}']).unwrap()
    };
    &rest[..end]
}

#[test]
fn snapshots_restore_maps_exactly() {
    for backend in [Backend::Gpc, Backend::Gp, Backend::LogOdds] {
        let (map, _) = mapped_demo_pass(backend, 1.5);
        let mut bytes = Vec::new();
        snapshot::write(&mut bytes, &map.snapshot()).unwrap();
        let restored = snapshot::read(&mut bytes.as_slice()).unwrap().restore().unwrap();
        assert_eq!(restored.snapshot(), map.snapshot(), "{backend:?}");
        assert_eq!(restored.backend(), backend);
        assert_eq!(restored.version(), map.version());
        let bad = [b"SMAP".as_slice(), &9u32.to_le_bytes()].concat();
        assert!(snapshot::read(&mut bad.as_slice()).is_err());
    }
}
