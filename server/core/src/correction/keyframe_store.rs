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
    /// Its points.
    pub cloud: VehicleCloud,
    /// Its place among keyframes and edits (increasing).
    order: u64,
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

/// Every keyframe a map was built from, the vehicles' placements and the edits, in order.
#[derive(Debug, Clone, Default)]
pub struct KeyframeStore {
    keyframes: Vec<StoredKeyframe>,
    /// Edits since the last reset, with their order.
    edits: Vec<(u64, MapEdit)>,
    vehicles: FxHashMap<String, VehiclePlacement>,
    next: u64,
    bytes: usize,
}

impl KeyframeStore {
    /// An empty store.
    pub fn new() -> Self {
        Self::default()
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
        let placement = self
            .vehicles
            .get(vehicle)
            .expect("keyframes come from registered vehicles");
        let map_pose = placement.place(stamp, &odom_pose);
        let scan = cloud.placed(&map_pose);
        self.bytes += cloud.memory_bytes() + std::mem::size_of::<StoredKeyframe>();
        self.keyframes.push(StoredKeyframe {
            vehicle: vehicle.to_owned(),
            stamp,
            odom_pose,
            map_pose,
            cloud,
            order: self.next,
        });
        self.next += 1;
        scan
    }

    /// Records an edit made to the map now. A reset forgets every keyframe before it: none
    /// of them holds anything in the map any more, wherever it moves.
    pub fn edit(&mut self, edit: MapEdit) {
        match edit {
            MapEdit::Reset => {
                self.keyframes.clear();
                self.edits.clear();
                self.bytes = 0;
            }
            MapEdit::ClearBox { .. } => self.edits.push((self.next, edit)),
        }
        self.next += 1;
    }

    /// Refuses a correction of an unknown vehicle or an invalid one (naming the field).
    pub fn check(&self, vehicle: &str, correction: &NavCorrection) -> Result<(), FieldError> {
        if !self.vehicles.contains_key(vehicle) {
            return Err(FieldError::new(
                "navigation correction",
                "vehicle_id",
                format_args!("{vehicle:?} is not registered in the session"),
            ));
        }
        correction.validate()
    }

    /// Takes a correction (checked) and lists the keyframes it moves by more than the
    /// tolerance, in store order; nothing is moved until [`Self::moved`] says so.
    pub fn correct(
        &mut self,
        vehicle: &str,
        correction: NavCorrection,
        tolerance: MoveTolerance,
    ) -> Vec<KeyframeMove> {
        let placement = self
            .vehicles
            .get_mut(vehicle)
            .expect("a checked correction's vehicle");
        placement.add(correction);
        let placement = &*placement;
        self.keyframes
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
            .collect()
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
        let order = self.keyframes[index].order;
        self.edits
            .iter()
            .filter(|(o, _)| *o > order)
            .map(|(_, e)| *e)
            .collect()
    }

    /// Keyframes held.
    pub fn len(&self) -> usize {
        self.keyframes.len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.keyframes.is_empty()
    }

    /// Bytes its keyframes hold.
    pub fn memory_bytes(&self) -> usize {
        self.bytes
    }
}
