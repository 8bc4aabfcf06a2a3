//! seamap's keyframe-store image: what a map's keyframes need to be re-integrated after a
//! restart (`correction::KeyframeStore`), written beside the map's snapshot.
//!
//! Layout, little-endian: `"SKFS"`, u32 format version (1); u32 vehicle count, then per
//! vehicle its id (u32 length + UTF-8) and its kept corrections (u32 count, each a
//! correction); u64 keyframe count, then per keyframe u32 vehicle index (in the order
//! above), f64 stamp, the sent pose and the integrated pose (transforms), u8 whether its
//! points are kept and if so the origin (3 f64), u32 point count and per point 4 f32
//! (x, y, z, noise variance); u32 edit count, then per edit u64 keyframes before it and
//! the edit. A transform is 7 f64 (x, y, z, qw, qx, qy, qz); a correction u8 0 (an
//! alignment: f64 `from`, transform) or 1 (a trajectory: u32 count, then f64 stamp and
//! transform each); an edit u8 0 (reset) or 1 (a box: 6 f64, min then max).

use std::io::{self, Read, Write};

use crate::correction::{KeyframeStore, NavCorrection, StoredKeyframe, VehicleCloud, VehiclePlacement};
use crate::geometry::{Point, Transform};
use crate::mapping::MapEdit;

const MAGIC: &[u8; 4] = b"SKFS";
const FORMAT_VERSION: u32 = 1;
/// Bounds on counts read, far above what a session holds, so a damaged count cannot
/// exhaust memory before the data runs out.
const MAX_COUNT: u64 = 1 << 28;

/// Why an image could not be read.
#[derive(Debug, thiserror::Error)]
pub enum KeyframeStoreError {
    /// Reading failed or the data ended early.
    #[error("keyframe store: {0}")]
    Io(#[from] io::Error),
    /// Not an image, of an unknown version, or inconsistent.
    #[error("keyframe store: {0}")]
    Format(String),
}

fn format_error(what: impl Into<String>) -> KeyframeStoreError {
    KeyframeStoreError::Format(what.into())
}

struct Writer<'a, W: Write>(&'a mut W);

impl<W: Write> Writer<'_, W> {
    fn bytes(&mut self, b: &[u8]) -> io::Result<()> {
        self.0.write_all(b)
    }
    fn u8(&mut self, v: u8) -> io::Result<()> {
        self.bytes(&[v])
    }
    fn u32(&mut self, v: usize) -> io::Result<()> {
        let v = u32::try_from(v).map_err(|_| io::Error::other("count over u32"))?;
        self.bytes(&v.to_le_bytes())
    }
    fn u64(&mut self, v: usize) -> io::Result<()> {
        self.bytes(&(v as u64).to_le_bytes())
    }
    fn f64(&mut self, v: f64) -> io::Result<()> {
        self.bytes(&v.to_le_bytes())
    }
    fn transform(&mut self, t: &Transform) -> io::Result<()> {
        let (v, q) = (t.translation.vector, t.rotation.quaternion());
        [v.x, v.y, v.z, q.w, q.i, q.j, q.k]
            .iter()
            .try_for_each(|&x| self.f64(x))
    }
    fn correction(&mut self, c: &NavCorrection) -> io::Result<()> {
        match c {
            NavCorrection::Alignment { from, t_map_odom } => {
                self.u8(0)?;
                self.f64(*from)?;
                self.transform(t_map_odom)
            }
            NavCorrection::Trajectory(poses) => {
                self.u8(1)?;
                self.u32(poses.len())?;
                poses.iter().try_for_each(|(stamp, pose)| {
                    self.f64(*stamp)?;
                    self.transform(pose)
                })
            }
        }
    }
    fn edit(&mut self, e: &MapEdit) -> io::Result<()> {
        match e {
            MapEdit::Reset => self.u8(0),
            MapEdit::ClearBox { min, max } => {
                self.u8(1)?;
                [min, max]
                    .iter()
                    .flat_map(|p| p.coords.iter().copied().collect::<Vec<_>>())
                    .try_for_each(|x| self.f64(x))
            }
        }
    }
}

/// Writes the image of a store.
pub fn write(out: &mut impl Write, store: &KeyframeStore) -> io::Result<()> {
    let mut w = Writer(out);
    w.bytes(MAGIC)?;
    w.bytes(&FORMAT_VERSION.to_le_bytes())?;
    let mut vehicles: Vec<(&str, &VehiclePlacement)> = store.vehicles().collect();
    vehicles.sort_by_key(|(id, _)| *id);
    w.u32(vehicles.len())?;
    for (id, placement) in &vehicles {
        w.u32(id.len())?;
        w.bytes(id.as_bytes())?;
        let corrections = placement.corrections();
        w.u32(corrections.len())?;
        corrections.iter().try_for_each(|c| w.correction(c))?;
    }
    w.u64(store.len())?;
    for index in 0..store.len() {
        let k = store.keyframe(index);
        let vehicle = vehicles
            .iter()
            .position(|(id, _)| *id == k.vehicle)
            .expect("every keyframe's vehicle is registered");
        w.u32(vehicle)?;
        w.f64(k.stamp)?;
        w.transform(&k.odom_pose)?;
        w.transform(&k.map_pose)?;
        match &k.cloud {
            None => w.u8(0)?,
            Some(cloud) => {
                w.u8(1)?;
                cloud.origin.coords.iter().try_for_each(|&x| w.f64(x))?;
                w.u32(cloud.points.len())?;
                for p in &cloud.points {
                    p.iter().try_for_each(|x| w.bytes(&x.to_le_bytes()))?;
                }
            }
        }
    }
    let edits = store.edits();
    w.u32(edits.len())?;
    for (before, edit) in edits {
        w.u64(*before)?;
        w.edit(edit)?;
    }
    Ok(())
}

struct Reader<'a, R: Read>(&'a mut R);

impl<R: Read> Reader<'_, R> {
    fn array<const N: usize>(&mut self) -> io::Result<[u8; N]> {
        let mut b = [0u8; N];
        self.0.read_exact(&mut b)?;
        Ok(b)
    }
    fn u8(&mut self) -> io::Result<u8> {
        Ok(self.array::<1>()?[0])
    }
    fn count(&mut self, what: &str) -> Result<usize, KeyframeStoreError> {
        let n = u64::from(u32::from_le_bytes(self.array()?));
        self.bounded(n, what)
    }
    fn count64(&mut self, what: &str) -> Result<usize, KeyframeStoreError> {
        let n = u64::from_le_bytes(self.array()?);
        self.bounded(n, what)
    }
    fn bounded(&mut self, n: u64, what: &str) -> Result<usize, KeyframeStoreError> {
        if n > MAX_COUNT {
            return Err(format_error(format!("{what}: count {n} is beyond any store")));
        }
        Ok(n as usize)
    }
    fn f64(&mut self) -> io::Result<f64> {
        Ok(f64::from_le_bytes(self.array()?))
    }
    fn transform(&mut self, what: &str) -> Result<Transform, KeyframeStoreError> {
        let mut v = [0.0; 7];
        for x in &mut v {
            *x = self.f64()?;
        }
        // Taken as written (no renormalising, so an image reads back bit for bit), once
        // checked finite and of unit length.
        let q = nalgebra::Quaternion::new(v[3], v[4], v[5], v[6]);
        if !v.iter().all(|x| x.is_finite()) || (q.norm() - 1.0).abs() > 1e-6 {
            return Err(format_error(format!("{what}: {v:?} is not a rigid transform")));
        }
        Ok(Transform::from_parts(
            nalgebra::Translation3::new(v[0], v[1], v[2]),
            nalgebra::Unit::new_unchecked(q),
        ))
    }
    fn correction(&mut self) -> Result<NavCorrection, KeyframeStoreError> {
        let c = match self.u8()? {
            0 => NavCorrection::Alignment {
                from: self.f64()?,
                t_map_odom: self.transform("alignment")?,
            },
            1 => {
                let n = self.count("trajectory poses")?;
                let mut poses = Vec::with_capacity(n.min(1 << 16));
                for _ in 0..n {
                    poses.push((self.f64()?, self.transform("trajectory pose")?));
                }
                NavCorrection::Trajectory(poses)
            }
            other => return Err(format_error(format!("unknown correction kind {other}"))),
        };
        c.validate().map_err(|e| format_error(e.to_string()))?;
        Ok(c)
    }
    fn edit(&mut self) -> Result<MapEdit, KeyframeStoreError> {
        let edit = match self.u8()? {
            0 => MapEdit::Reset,
            1 => {
                let mut v = [0.0; 6];
                for x in &mut v {
                    *x = self.f64()?;
                }
                MapEdit::ClearBox {
                    min: Point::new(v[0], v[1], v[2]),
                    max: Point::new(v[3], v[4], v[5]),
                }
            }
            other => return Err(format_error(format!("unknown edit kind {other}"))),
        };
        edit.validate().map_err(|e| format_error(e.to_string()))?;
        Ok(edit)
    }
}

/// Reads an image into a store that keeps up to `max_bytes` of points (beyond that the
/// oldest are frozen, as if the store had kept that budget all along).
pub fn read(input: &mut impl Read, max_bytes: usize) -> Result<KeyframeStore, KeyframeStoreError> {
    let mut r = Reader(input);
    if &r.array::<4>()? != MAGIC {
        return Err(format_error("not a keyframe store (no \"SKFS\" magic)"));
    }
    let version = u32::from_le_bytes(r.array()?);
    if version != FORMAT_VERSION {
        return Err(format_error(format!(
            "format version {version}, this build reads {FORMAT_VERSION}"
        )));
    }
    let mut vehicles = Vec::new();
    for _ in 0..r.count("vehicles")? {
        let n = r.count("vehicle id")?;
        let mut id = vec![0u8; n.min(4096)];
        if n > 4096 {
            return Err(format_error("a vehicle id over 4096 bytes"));
        }
        r.0.read_exact(&mut id)?;
        let id = String::from_utf8(id).map_err(|_| format_error("a vehicle id is not UTF-8"))?;
        let mut corrections = Vec::new();
        for _ in 0..r.count("corrections")? {
            corrections.push(r.correction()?);
        }
        let placement = VehiclePlacement::from_corrections(corrections)
            .ok_or_else(|| format_error(format!("vehicle {id:?} has no registration alignment")))?;
        vehicles.push((id, placement));
    }
    let n = r.count64("keyframes")?;
    let mut keyframes = Vec::with_capacity(n.min(1 << 16));
    for _ in 0..n {
        let vehicle = r.count("vehicle index")?;
        let vehicle = vehicles.get(vehicle).map(|(id, _)| id.clone()).ok_or_else(|| {
            format_error(format!(
                "keyframe of vehicle index {vehicle}, beyond the vehicles"
            ))
        })?;
        let stamp = r.f64()?;
        let odom_pose = r.transform("sent pose")?;
        let map_pose = r.transform("integrated pose")?;
        let cloud = match r.u8()? {
            0 => None,
            1 => {
                let origin = Point::new(r.f64()?, r.f64()?, r.f64()?);
                let count = r.count("points")?;
                let mut points = Vec::with_capacity(count.min(1 << 20));
                for _ in 0..count {
                    let mut p = [0f32; 4];
                    for x in &mut p {
                        *x = f32::from_le_bytes(r.array()?);
                    }
                    points.push(p);
                }
                Some(VehicleCloud { origin, points })
            }
            other => return Err(format_error(format!("keyframe points flag {other}"))),
        };
        keyframes.push(StoredKeyframe {
            vehicle,
            stamp,
            odom_pose,
            map_pose,
            cloud,
        });
    }
    let mut edits = Vec::new();
    for _ in 0..r.count("edits")? {
        let before = r.count64("keyframes before an edit")?;
        if before > keyframes.len() {
            return Err(format_error("an edit after more keyframes than the store holds"));
        }
        edits.push((before, r.edit()?));
    }
    Ok(KeyframeStore::from_parts(max_bytes, vehicles, keyframes, edits))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::correction::MoveTolerance;
    use crate::geometry::transform_from_xyz_rpy;
    use crate::mapping::{Scan, ScanPoint};

    fn store() -> KeyframeStore {
        let mut store = KeyframeStore::new(3 * 1200);
        store.add_vehicle("rov-1", transform_from_xyz_rpy([1.0, 2.0, 0.0], [0.0, 0.0, 0.3]));
        store.add_vehicle("rov-2", Transform::identity());
        for i in 0..6 {
            let scan = Scan {
                origin: Point::new(0.1, 0.0, 0.0),
                points: (0..70)
                    .map(|j| ScanPoint {
                        position: Point::new(1.0 + f64::from(j) * 0.01, f64::from(i), 0.5),
                        noise_var: 0.05 * f64::from(1 + j % 3),
                    })
                    .collect(),
            };
            let odom = transform_from_xyz_rpy([f64::from(i) * 0.1, 0.0, 0.0], [0.0, 0.0, 0.0]);
            let vehicle = if i % 2 == 0 { "rov-1" } else { "rov-2" };
            store.place(vehicle, f64::from(i), odom, VehicleCloud::of_scan(&scan, &odom));
            if i == 3 {
                store.edit(MapEdit::ClearBox {
                    min: Point::new(0.0, 0.0, 0.0),
                    max: Point::new(1.0, 1.0, 1.0),
                });
            }
        }
        let plan = store
            .plan(
                "rov-2",
                &NavCorrection::Trajectory(vec![
                    (3.0, transform_from_xyz_rpy([0.0, 0.1, 0.0], [0.0, 0.0, 0.0])),
                    (5.0, Transform::identity()),
                ]),
                MoveTolerance::default(),
            )
            .unwrap();
        store.adopt(&plan);
        store.moved(&plan.moves);
        store
    }

    #[test]
    fn a_store_round_trips_exactly() {
        let store = store();
        assert!(store.frozen() > 0, "the test covers frozen keyframes");
        let mut bytes = Vec::new();
        write(&mut bytes, &store).unwrap();
        let back = read(&mut bytes.as_slice(), 3 * 1200).unwrap();
        let mut again = Vec::new();
        write(&mut again, &back).unwrap();
        assert!(bytes == again, "the image reads back to the same bytes");
        assert_eq!(
            (back.len(), back.frozen(), back.memory_bytes()),
            (store.len(), store.frozen(), store.memory_bytes())
        );
        for i in 0..store.len() {
            assert_eq!(back.keyframe(i), store.keyframe(i));
            assert_eq!(back.later_edits(i), store.later_edits(i));
        }
        for t in [0.0, 3.5, 9.0] {
            let p = Transform::identity();
            assert_eq!(
                back.placement("rov-2").unwrap().place(t, &p),
                store.placement("rov-2").unwrap().place(t, &p)
            );
        }
    }

    /// Every truncation and every flipped byte either reads (a value that still decodes)
    /// or is refused with an error; none panics.
    #[test]
    fn damaged_images_are_refused_not_trusted() {
        let mut bytes = Vec::new();
        write(&mut bytes, &store()).unwrap();
        for cut in 0..bytes.len() {
            assert!(read(&mut &bytes[..cut], usize::MAX).is_err(), "cut at {cut}");
        }
        for i in (0..bytes.len()).step_by(7) {
            let mut damaged = bytes.clone();
            damaged[i] ^= 0xA5;
            let _ = read(&mut damaged.as_slice(), usize::MAX);
        }
    }
}
