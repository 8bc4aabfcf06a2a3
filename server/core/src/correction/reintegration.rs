//! Moving keyframes in a map: each one's terms at the pose it is integrated at come out
//! and its terms at the new pose go in (`mapping/scan_terms.rs`), so the map becomes the
//! one a build over the corrected poses would give, bit for bit.
//!
//! The terms are computed from the keyframes and the map's parameters alone, in batches
//! of bounded size, away from the map's cells ([`move_terms`], which may run under a read
//! lock while queries go on); each batch is then applied as one change set
//! ([`apply_moves`]). The cost is about twice what integrating the moved keyframes cost
//! (their terms twice, plus the additions), whatever the map's size.

use rayon::prelude::*;

use crate::correction::{CorrectionPlan, KeyframeMove, KeyframeStore};
use crate::error::FieldError;
use crate::mapping::{InsertReport, MapEdit, OccupancyMap, ScanTerms, TermChange, TermSign};

/// Points (over both poses) whose terms one batch computes at most: about 150 MB of GP
/// terms for dense keyframes.
pub const BATCH_POINTS: usize = 24_576;

/// The terms of a batch of moves, ready to apply.
#[derive(Debug)]
pub struct MoveTerms {
    moves: Vec<KeyframeMove>,
    /// Per move: terms at the old pose, at the new one, and the edits that mask both.
    terms: Vec<(ScanTerms, ScanTerms, Vec<MapEdit>)>,
}

impl MoveTerms {
    /// The moves it holds.
    pub fn moves(&self) -> &[KeyframeMove] {
        &self.moves
    }
}

/// Refuses moves that would put a keyframe's points outside the map's key range, before
/// anything is applied.
pub fn check_moves(
    map: &dyn OccupancyMap,
    store: &KeyframeStore,
    moves: &[KeyframeMove],
) -> Result<(), FieldError> {
    let grid = map.grid();
    for m in moves {
        let k = store.keyframe(m.index);
        cloud_of(store, m)
            .placed(&m.to)
            .validate_for(&grid)
            .map_err(|e| e.within(&format!("keyframe at t = {} s of {:?}", k.stamp, k.vehicle)))?;
    }
    Ok(())
}

fn cloud_of<'s>(store: &'s KeyframeStore, m: &KeyframeMove) -> &'s crate::correction::VehicleCloud {
    store
        .keyframe(m.index)
        .cloud
        .as_ref()
        .expect("a planned correction moves no frozen keyframe")
}

/// The moves in batches of at most [`BATCH_POINTS`] points (one keyframe at least).
pub fn batches<'m>(store: &KeyframeStore, moves: &'m [KeyframeMove]) -> Vec<&'m [KeyframeMove]> {
    let mut out = Vec::new();
    let (mut start, mut points) = (0, 0);
    for (i, m) in moves.iter().enumerate() {
        let n = 2 * cloud_of(store, m).points.len();
        if i > start && points + n > BATCH_POINTS {
            out.push(&moves[start..i]);
            (start, points) = (i, 0);
        }
        points += n;
    }
    if start < moves.len() {
        out.push(&moves[start..]);
    }
    out
}

/// Computes a batch's terms (checked moves), keyframes in parallel.
pub fn move_terms(map: &dyn OccupancyMap, store: &KeyframeStore, batch: &[KeyframeMove]) -> MoveTerms {
    let terms = batch
        .par_iter()
        .map(|m| {
            let cloud = cloud_of(store, m);
            let terms = |pose| {
                map.terms(&cloud.placed(pose))
                    .expect("a mapped keyframe and a checked move are in range")
            };
            (terms(&m.from), terms(&m.to), store.later_edits(m.index))
        })
        .collect();
    MoveTerms {
        moves: batch.to_vec(),
        terms,
    }
}

/// Applies a batch as one change set and records the keyframes' new poses.
pub fn apply_moves(map: &mut dyn OccupancyMap, store: &mut KeyframeStore, batch: MoveTerms) -> InsertReport {
    let changes: Vec<TermChange> = batch
        .terms
        .iter()
        .flat_map(|(out, inn, later_edits)| {
            [
                TermChange {
                    terms: out,
                    sign: TermSign::Remove,
                    later_edits,
                },
                TermChange {
                    terms: inn,
                    sign: TermSign::Add,
                    later_edits,
                },
            ]
        })
        .collect();
    let report = map.apply(&changes);
    store.moved(&batch.moves);
    report
}

/// Applies a planned correction: checks its moves, adopts its placement, then moves
/// every batch in turn (for embeddings that own their map outright).
pub fn reintegrate(
    map: &mut dyn OccupancyMap,
    store: &mut KeyframeStore,
    plan: &CorrectionPlan,
) -> Result<Vec<InsertReport>, FieldError> {
    let moves = &plan.moves;
    check_moves(map, store, moves)?;
    store.adopt(plan);
    let mut reports = Vec::new();
    for batch in batches(store, moves) {
        let terms = move_terms(map, store, batch);
        reports.push(apply_moves(map, store, terms));
    }
    Ok(reports)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::correction::{CorrectionError, MoveTolerance, NavCorrection, VehicleCloud};
    use crate::geometry::{Point, Transform, transform_from_xyz_rpy};
    use crate::mapping::{Backend, MapSnapshot, Scan, ScanPoint, StateCounts, new_map};
    use crate::rng::SeededRng;

    const EXACT: MoveTolerance = MoveTolerance {
        translation: 0.0,
        rotation: 0.0,
    };

    /// One keyframe: a patch of wall ahead, vehicle frame, with the three sources' noises.
    fn cloud(rng: &mut SeededRng) -> VehicleCloud {
        let points = (0..120)
            .map(|_| ScanPoint {
                position: Point::new(
                    1.2 + 0.4 * rng.uniform(),
                    rng.uniform() - 0.5,
                    0.4 * rng.uniform() - 0.2,
                ),
                noise_var: [0.05, 1.0, 2.0][(rng.next_u64() % 3) as usize],
            })
            .collect();
        let scan = Scan {
            origin: Point::new(0.1, 0.0, 0.05),
            points,
        };
        VehicleCloud::of_scan(&scan, &Transform::identity())
    }

    /// A vehicle's odometry along a drifting arc, one pose per keyframe.
    fn odometry(rng: &mut SeededRng, n: usize) -> Vec<(f64, Transform)> {
        let (mut x, mut y, mut yaw) = (0.0, 0.0, 0.0);
        (0..n)
            .map(|i| {
                yaw += 0.05 + 0.01 * rng.normal();
                x += 0.06 * f64::cos(yaw);
                y += 0.06 * f64::sin(yaw);
                (
                    i as f64 * 0.5,
                    transform_from_xyz_rpy([x, y, 0.0], [0.0, 0.0, yaw]),
                )
            })
            .collect()
    }

    fn jitter(rng: &mut SeededRng, pose: &Transform, metres: f64) -> Transform {
        transform_from_xyz_rpy(
            [
                metres * rng.normal(),
                metres * rng.normal(),
                metres * rng.normal(),
            ],
            [0.0, 0.0, 0.5 * metres * rng.normal()],
        ) * pose
    }

    fn cells(map: &dyn OccupancyMap) -> String {
        match map.snapshot() {
            MapSnapshot::Gp { cells, .. } => format!("{cells:?}"),
            MapSnapshot::LogOdds { cells, .. } => format!("{cells:?}"),
        }
    }

    /// The map a build from scratch gives: every keyframe the store holds, at the pose its
    /// vehicle's placement gives now, in order, with the edits in their places.
    fn from_scratch(
        backend: Backend,
        store: &KeyframeStore,
        edit_at: Option<(usize, MapEdit)>,
    ) -> Box<dyn OccupancyMap> {
        let mut map = new_map(backend, "tank").unwrap();
        for i in 0..store.len() {
            if let Some((at, edit)) = edit_at
                && at == i
            {
                edit.apply(map.as_mut()).unwrap();
            }
            let k = store.keyframe(i);
            let pose = store.placement(&k.vehicle).unwrap().place(k.stamp, &k.odom_pose);
            map.insert(&k.cloud.as_ref().unwrap().placed(&pose)).unwrap();
        }
        map
    }

    /// Two vehicles map a shared structure along drifting arcs with an edit in between;
    /// a loop closure's trajectory, a map → odom from a time on and a late alignment of the
    /// second vehicle each leave the map a from-scratch build over the corrected poses
    /// gives, bit for bit, for every backend; undoing them all gives the original back.
    #[test]
    fn corrected_maps_equal_maps_built_over_the_corrected_poses() {
        for backend in [Backend::Gpc, Backend::Gp, Backend::LogOdds] {
            let mut rng = SeededRng::new(21);
            let mut store = KeyframeStore::new(usize::MAX);
            let mut map = new_map(backend, "tank").unwrap();
            let start_b = transform_from_xyz_rpy([0.3, -0.2, 0.0], [0.0, 0.0, 0.4]);
            store.add_vehicle("a", Transform::identity());
            store.add_vehicle("b", start_b);
            let (path_a, path_b) = (odometry(&mut rng, 14), odometry(&mut rng, 10));
            let edit = MapEdit::ClearBox {
                min: Point::new(0.8, -0.3, -0.5),
                max: Point::new(1.4, 0.6, 0.5),
            };
            let mut edit_at = None;
            for i in 0..14 {
                if i == 6 {
                    edit.apply(map.as_mut()).unwrap();
                    store.edit(edit);
                    edit_at = Some((store.len(), edit));
                }
                let mut vehicles = vec![("a", path_a[i])];
                if i < 10 {
                    vehicles.push(("b", path_b[i]));
                }
                for (v, (stamp, odom)) in vehicles {
                    let scan = store.place(v, stamp, odom, cloud(&mut rng));
                    map.insert(&scan).unwrap();
                }
            }
            let original = cells(map.as_ref());
            assert_eq!(original, cells(from_scratch(backend, &store, edit_at).as_ref()));

            let loop_closure = NavCorrection::Trajectory(
                path_a[3..11]
                    .iter()
                    .map(|(t, p)| (*t, jitter(&mut rng, p, 0.03)))
                    .collect(),
            );
            let map_odom = NavCorrection::Alignment {
                from: 4.2,
                t_map_odom: transform_from_xyz_rpy([0.05, -0.04, 0.0], [0.0, 0.0, 0.03]),
            };
            let late_alignment = NavCorrection::Alignment {
                from: f64::NEG_INFINITY,
                t_map_odom: jitter(&mut rng, &start_b, 0.05),
            };
            for (vehicle, correction) in [("a", loop_closure), ("b", map_odom), ("b", late_alignment)] {
                let plan = store.plan(vehicle, &correction, EXACT).unwrap();
                assert!(
                    !plan.moves.is_empty(),
                    "{backend:?}: the correction moves keyframes"
                );
                let reports = reintegrate(map.as_mut(), &mut store, &plan).unwrap();
                assert!(reports.iter().all(|r| !r.changed.is_empty()));
                let expected = from_scratch(backend, &store, edit_at);
                assert!(
                    cells(map.as_ref()) == cells(expected.as_ref()),
                    "{backend:?}: after correcting {vehicle}, the map is not the from-scratch one"
                );
                assert_eq!(map.state_counts(), StateCounts::walked(map.as_ref()));
            }
            // Back to the original poses: vehicle a's whole arc, b's registration.
            for (vehicle, correction) in [
                ("a", NavCorrection::Trajectory(path_a.clone())),
                (
                    "b",
                    NavCorrection::Alignment {
                        from: f64::NEG_INFINITY,
                        t_map_odom: start_b,
                    },
                ),
            ] {
                let plan = store.plan(vehicle, &correction, EXACT).unwrap();
                reintegrate(map.as_mut(), &mut store, &plan).unwrap();
            }
            assert!(cells(map.as_ref()) == original, "{backend:?}: corrected and back");
        }
    }

    /// Keyframes moved less than the tolerance stay where they are; a correction that
    /// would put points outside the key range is refused before anything moves.
    #[test]
    fn small_moves_are_left_and_out_of_range_moves_refused() {
        let mut rng = SeededRng::new(4);
        let mut store = KeyframeStore::new(usize::MAX);
        let mut map = new_map(Backend::LogOdds, "tank").unwrap();
        store.add_vehicle("a", Transform::identity());
        for (stamp, odom) in odometry(&mut rng, 5) {
            let scan = store.place("a", stamp, odom, cloud(&mut rng));
            map.insert(&scan).unwrap();
        }
        let nudge = |x: f64| NavCorrection::Alignment {
            from: f64::NEG_INFINITY,
            t_map_odom: transform_from_xyz_rpy([x, 0.0, 0.0], [0.0, 0.0, 0.0]),
        };
        let plan = |store: &KeyframeStore, x| store.plan("a", &nudge(x), MoveTolerance::default());
        assert!(plan(&store, 0.0015).unwrap().moves.is_empty());
        assert_eq!(plan(&store, 0.0025).unwrap().moves.len(), 5);
        let before = cells(map.as_ref());
        let far = plan(&store, 1e6).unwrap();
        let error = reintegrate(map.as_mut(), &mut store, &far).unwrap_err();
        assert!(error.field.contains("keyframe at t = 0 s"), "{error}");
        assert_eq!(cells(map.as_ref()), before, "nothing moved");
        assert_eq!(
            store.placement("a").unwrap().place(0.0, &Transform::identity()),
            Transform::identity(),
            "a refused correction is not adopted"
        );
        let Err(CorrectionError::Invalid(error)) =
            store.plan("nobody", &nudge(0.0), MoveTolerance::default())
        else {
            panic!("an unknown vehicle is refused");
        };
        assert_eq!(error.field, "vehicle_id");
    }

    /// Past its byte budget the store drops the oldest keyframes' points; a correction
    /// that would move one of them is refused naming the count and stamps, and changes
    /// nothing, while one that moves only newer keyframes applies.
    #[test]
    fn corrections_of_frozen_keyframes_are_refused() {
        let mut rng = SeededRng::new(8);
        let one = cloud(&mut SeededRng::new(1)).memory_bytes();
        let mut store = KeyframeStore::new(4 * one);
        let mut map = new_map(Backend::LogOdds, "tank").unwrap();
        store.add_vehicle("a", Transform::identity());
        for (stamp, odom) in odometry(&mut rng, 10) {
            let scan = store.place("a", stamp, odom, cloud(&mut rng));
            map.insert(&scan).unwrap();
        }
        assert_eq!((store.frozen(), store.memory_bytes()), (6, 4 * one));
        let shift = transform_from_xyz_rpy([0.05, 0.0, 0.0], [0.0, 0.0, 0.0]);
        let all = NavCorrection::Alignment {
            from: f64::NEG_INFINITY,
            t_map_odom: shift,
        };
        let error = store.plan("a", &all, MoveTolerance::default()).unwrap_err();
        assert_eq!(
            error,
            CorrectionError::Frozen {
                vehicle: "a".into(),
                count: 6,
                first: 0.0,
                last: 2.5,
                kept_bytes: 4 * one
            }
        );
        let newer = NavCorrection::Alignment {
            from: 3.0,
            t_map_odom: shift,
        };
        let plan = store.plan("a", &newer, MoveTolerance::default()).unwrap();
        assert_eq!(plan.moves.len(), 4);
        reintegrate(map.as_mut(), &mut store, &plan).unwrap();
    }
}
