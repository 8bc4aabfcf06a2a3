//! What re-integration needs of every mapped keyframe: its points in the vehicle frame,
//! the pose its vehicle sent, and the pose it is integrated at now; and the map edits,
//! which forget what keyframes before them put in their boxes.

use rustc_hash::FxHashMap;

use crate::correction::{NavCorrection, VehiclePlacement};
use crate::error::FieldError;
use crate::geometry::{Point, Transform, pose_difference};
use crate::mapping::{MapEdit, Scan, ScanPoint};

/// A keyframe's points in its vehicle's frame, as f32 (a few µm at tens of metres).
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleCloud {
    /// The sensor origin the rays start from, vehicle frame, metres.
    pub origin: Point,
    /// `[x, y, z, noise_var]` per point, vehicle frame.
    pub points: Vec<[f32; 4]>,
}

impl VehicleCloud {
    /// The cloud of a map-frame scan taken with the vehicle at `pose` (`T_map_vehicle`).
    pub fn of_scan(scan: &Scan, pose: &Transform) -> Self {
        let to_vehicle = pose.inverse();
        Self {
            origin: to_vehicle * scan.origin,
            points: scan
                .points
                .iter()
                .map(|p| {
                    let v = to_vehicle * p.position;
                    [v.x as f32, v.y as f32, v.z as f32, p.noise_var as f32]
                })
                .collect(),
        }
    }

    /// The map-frame scan with the vehicle at `pose`: the one function every placement
    /// goes through, so a keyframe taken out at a pose loses the very terms it was put in
    /// with.
    pub fn placed(&self, pose: &Transform) -> Scan {
        Scan {
            origin: pose * self.origin,
            points: self
                .points
                .iter()
                .map(|&[x, y, z, noise_var]| ScanPoint {
                    position: pose * Point::new(f64::from(x), f64::from(y), f64::from(z)),
                    noise_var: f64::from(noise_var),
                })
                .collect(),
        }
    }

    /// Bytes it holds.
    pub fn memory_bytes(&self) -> usize {
        std::mem::size_of::<Self>() + self.points.capacity() * 16
    }
}

/// One mapped keyframe.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredKeyframe {
    /// Its vehicle.
    pub vehicle: String,
    /// Its stamp, seconds.
    pub stamp: f64,
    /// The pose its vehicle sent, `T_odom_vehicle` (before any alignment).
    pub odom_pose: Transform,
    /// The pose it is integrated at now, `T_map_vehicle`.
    pub map_pose: Transform,
    /// Its points; `None` once it fell beyond what the store keeps (frozen where it is).
    pub cloud: Option<VehicleCloud>,
}

/// A keyframe to move: from where it is integrated to where its corrections put it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyframeMove {
    /// Which keyframe (its index in the store).
    pub index: usize,
    /// Where it is now.
    pub from: Transform,
    /// Where it goes.
    pub to: Transform,
}

/// How far a keyframe's pose must change to be re-integrated (a setting).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveTolerance {
    /// Metres (default 2 mm).
    pub translation: f64,
    /// Radians (default 0.05°).
    pub rotation: f64,
}

impl Default for MoveTolerance {
    fn default() -> Self {
        Self {
            translation: 0.002,
            rotation: 0.05f64.to_radians(),
        }
    }
}

/// Why a correction cannot be applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CorrectionError {
    /// The correction itself was refused.
    #[error(transparent)]
    Invalid(#[from] FieldError),
    /// It would move keyframes whose points are no longer kept.
    #[error(
        "the correction moves {count} keyframes of {vehicle:?} (stamps {first} to {last} s) whose points are no longer kept (the store keeps the newest {kept_bytes} bytes of keyframes: raise the session's correction limit, or correct only newer keyframes)"
    )]
    Frozen {
        /// The vehicle.
        vehicle: String,
        /// Keyframes it would move that are frozen.
        count: usize,
        /// Their oldest stamp.
        first: f64,
        /// Their newest.
        last: f64,
        /// What the store keeps.
        kept_bytes: usize,
    },
}

/// What a correction does, before it is applied: the vehicle's new placement and the
/// keyframes it moves.
#[derive(Debug, Clone)]
pub struct CorrectionPlan {
    vehicle: String,
    placement: VehiclePlacement,
    /// The keyframes it moves, in store order.
    pub moves: Vec<KeyframeMove>,
}

/// Every keyframe a map was built from, the vehicles' placements and the edits, in order.
/// It keeps the points of the newest keyframes up to a byte budget; older ones are frozen
/// where they are integrated.
#[derive(Debug, Clone)]
pub struct KeyframeStore {
    keyframes: Vec<StoredKeyframe>,
    /// Edits since the last reset, each with the number of keyframes mapped before it.
    edits: Vec<(usize, MapEdit)>,
    vehicles: FxHashMap<String, VehiclePlacement>,
    /// Bytes of points kept, and the budget.
    bytes: usize,
    max_bytes: usize,
    /// Keyframes before this index have no points kept.
    frozen_before: usize,
}

impl KeyframeStore {
    /// An empty store that keeps up to `max_bytes` of keyframe points.
    pub fn new(max_bytes: usize) -> Self {
        Self {
            keyframes: Vec::new(),
            edits: Vec::new(),
            vehicles: FxHashMap::default(),
            bytes: 0,
            max_bytes,
            frozen_before: 0,
        }
    }

    /// Registers a vehicle with its alignment (`T_map_odom`); a vehicle registered again
    /// keeps its placement.
    pub fn add_vehicle(&mut self, vehicle: &str, alignment: Transform) {
        self.vehicles
            .entry(vehicle.to_owned())
            .or_insert_with(|| VehiclePlacement::new(alignment));
    }

    /// A vehicle's placement.
    pub fn placement(&self, vehicle: &str) -> Option<&VehiclePlacement> {
        self.vehicles.get(vehicle)
    }

    /// Records a keyframe of a registered vehicle and returns the map-frame scan to insert:
    /// its cloud at the pose its vehicle's corrections give it.
    pub fn place(&mut self, vehicle: &str, stamp: f64, odom_pose: Transform, cloud: VehicleCloud) -> Scan {
        let map_pose = self
            .pose_of(vehicle, stamp, &odom_pose)
            .expect("keyframes come from registered vehicles");
        let scan = cloud.placed(&map_pose);
        self.record(vehicle, stamp, odom_pose, map_pose, cloud);
        scan
    }

    /// Where a keyframe of a registered vehicle goes now (`None`: not registered).
    pub fn pose_of(&self, vehicle: &str, stamp: f64, odom_pose: &Transform) -> Option<Transform> {
        Some(self.vehicles.get(vehicle)?.place(stamp, odom_pose))
    }

    /// Records a keyframe mapped at `map_pose` (what [`Self::pose_of`] gave), its scan
    /// `cloud.placed(&map_pose)`.
    pub fn record(
        &mut self,
        vehicle: &str,
        stamp: f64,
        odom_pose: Transform,
        map_pose: Transform,
        cloud: VehicleCloud,
    ) {
        self.bytes += cloud.memory_bytes();
        self.keyframes.push(StoredKeyframe {
            vehicle: vehicle.to_owned(),
            stamp,
            odom_pose,
            map_pose,
            cloud: Some(cloud),
        });
        self.freeze_beyond_budget();
    }

    /// Drops the points of the oldest keyframes until the rest fit the budget.
    fn freeze_beyond_budget(&mut self) {
        while self.bytes > self.max_bytes && self.frozen_before < self.keyframes.len() {
            if let Some(cloud) = self.keyframes[self.frozen_before].cloud.take() {
                self.bytes -= cloud.memory_bytes();
            }
            self.frozen_before += 1;
        }
    }

    /// Records an edit made to the map now. A reset forgets every keyframe before it: none
    /// of them holds anything in the map any more, wherever it moves.
    pub fn edit(&mut self, edit: MapEdit) {
        match edit {
            MapEdit::Reset => {
                self.keyframes.clear();
                self.edits.clear();
                self.bytes = 0;
                self.frozen_before = 0;
            }
            MapEdit::ClearBox { .. } => self.edits.push((self.keyframes.len(), edit)),
        }
    }

    /// What a correction of a vehicle would do; refused for an unknown vehicle, an invalid
    /// correction, or one that would move frozen keyframes. Changes nothing.
    pub fn plan(
        &self,
        vehicle: &str,
        correction: &NavCorrection,
        tolerance: MoveTolerance,
    ) -> Result<CorrectionPlan, CorrectionError> {
        let Some(placement) = self.vehicles.get(vehicle) else {
            return Err(FieldError::new(
                "navigation correction",
                "vehicle_id",
                format_args!("{vehicle:?} is not registered in the session"),
            )
            .into());
        };
        correction.validate()?;
        let mut placement = placement.clone();
        placement.add(correction.clone());
        let moves: Vec<KeyframeMove> = self
            .keyframes
            .iter()
            .enumerate()
            .filter(|(_, k)| k.vehicle == vehicle)
            .filter_map(|(index, k)| {
                let to = placement.place(k.stamp, &k.odom_pose);
                let (moved, turned) = pose_difference(&k.map_pose, &to);
                (moved > tolerance.translation || turned > tolerance.rotation).then_some(KeyframeMove {
                    index,
                    from: k.map_pose,
                    to,
                })
            })
            .collect();
        let frozen: Vec<f64> = moves
            .iter()
            .filter(|m| self.keyframes[m.index].cloud.is_none())
            .map(|m| self.keyframes[m.index].stamp)
            .collect();
        if let (Some(&first), Some(&last)) = (frozen.first(), frozen.last()) {
            return Err(CorrectionError::Frozen {
                vehicle: vehicle.to_owned(),
                count: frozen.len(),
                first,
                last,
                kept_bytes: self.max_bytes,
            });
        }
        Ok(CorrectionPlan {
            vehicle: vehicle.to_owned(),
            placement,
            moves,
        })
    }

    /// Takes a planned correction's placement: keyframes mapped from now on are placed by
    /// it. Move the planned keyframes with [`super::reintegrate`] (or batch by batch).
    pub fn adopt(&mut self, plan: &CorrectionPlan) {
        self.vehicles.insert(plan.vehicle.clone(), plan.placement.clone());
    }

    /// Records that these keyframes are now integrated at their new poses.
    pub fn moved(&mut self, moves: &[KeyframeMove]) {
        for m in moves {
            self.keyframes[m.index].map_pose = m.to;
        }
    }

    /// A keyframe.
    pub fn keyframe(&self, index: usize) -> &StoredKeyframe {
        &self.keyframes[index]
    }

    /// The edits made after a keyframe was mapped (its terms in their boxes are gone).
    pub fn later_edits(&self, index: usize) -> Vec<MapEdit> {
        self.edits
            .iter()
            .filter(|(before, _)| *before > index)
            .map(|(_, e)| *e)
            .collect()
    }

    /// Keyframes held (frozen ones included).
    pub fn len(&self) -> usize {
        self.keyframes.len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.keyframes.is_empty()
    }

    /// Keyframes whose points are no longer kept (the oldest).
    pub fn frozen(&self) -> usize {
        self.frozen_before
    }

    /// Bytes of keyframe points kept.
    pub fn memory_bytes(&self) -> usize {
        self.bytes
    }

    /// The vehicles and their placements, in hash order.
    pub fn vehicles(&self) -> impl Iterator<Item = (&str, &VehiclePlacement)> + '_ {
        self.vehicles.iter().map(|(id, p)| (id.as_str(), p))
    }

    /// The edits since the last reset, each with the number of keyframes mapped before it.
    pub fn edits(&self) -> &[(usize, MapEdit)] {
        &self.edits
    }

    /// A store made of what [`Self::vehicles`], [`Self::keyframe`] and [`Self::edits`]
    /// gave (read back from an image), keeping `max_bytes` of points.
    pub(crate) fn from_parts(
        max_bytes: usize,
        vehicles: Vec<(String, VehiclePlacement)>,
        keyframes: Vec<StoredKeyframe>,
        edits: Vec<(usize, MapEdit)>,
    ) -> Self {
        let frozen_before = keyframes.iter().take_while(|k| k.cloud.is_none()).count();
        let bytes = keyframes
            .iter()
            .filter_map(|k| k.cloud.as_ref())
            .map(VehicleCloud::memory_bytes)
            .sum();
        let mut store = Self {
            keyframes,
            edits,
            vehicles: vehicles.into_iter().collect(),
            bytes,
            max_bytes,
            frozen_before,
        };
        store.freeze_beyond_budget();
        store
    }
}
