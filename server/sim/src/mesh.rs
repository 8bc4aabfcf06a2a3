//! Triangle meshes, read from STL (binary and ASCII) and OBJ.

use std::path::Path;

use nalgebra::Vector3;

use seamap_core::geometry::Point;

/// Why a mesh file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The file could not be read.
    #[error("mesh {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// The contents are not a valid mesh.
    #[error("mesh {path}: {reason}")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong, with the line where there is one.
        reason: String,
    },
}

/// A triangle soup with its bounding box, metres, in the mesh's own frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TriangleMesh {
    triangles: Vec<[Point; 3]>,
    lo: Point,
    hi: Point,
}

impl TriangleMesh {
    /// A mesh of at least one triangle with finite vertices.
    pub fn new(triangles: Vec<[Point; 3]>) -> Result<Self, String> {
        if triangles.is_empty() {
            return Err("has no triangle".into());
        }
        if let Some(i) = triangles
            .iter()
            .position(|t| t.iter().any(|v| !v.coords.iter().all(|c| c.is_finite())))
        {
            return Err(format!("triangle {i} has a non-finite vertex"));
        }
        let mut lo = triangles[0][0];
        let mut hi = lo;
        for v in triangles.iter().flatten() {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        Ok(Self { triangles, lo, hi })
    }

    /// Reads `.stl` (binary or ASCII) or `.obj` by extension.
    pub fn from_file(path: &Path) -> Result<Self, MeshError> {
        let name = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| MeshError::Io {
            path: name.clone(),
            source,
        })?;
        let invalid = |reason: String| MeshError::Invalid {
            path: name.clone(),
            reason,
        };
        let triangles = match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("stl") => parse_stl(&bytes).map_err(invalid)?,
            Some("obj") => parse_obj(&String::from_utf8_lossy(&bytes)).map_err(invalid)?,
            _ => return Err(invalid("unknown mesh format (use .stl or .obj)".into())),
        };
        Self::new(triangles).map_err(|reason| MeshError::Invalid { path: name, reason })
    }

    /// The same mesh scaled by `factor` about its origin (e.g. 0.001 for a file in mm).
    pub fn scaled(&self, factor: f64) -> Self {
        let triangles = self
            .triangles
            .iter()
            .map(|t| t.map(|v| Point::from(v.coords * factor)))
            .collect();
        Self::new(triangles).expect("scaling keeps a valid mesh valid")
    }

    /// Smallest and largest corner of the mesh's box, in its frame.
    pub fn bounds(&self) -> (Point, Point) {
        (self.lo, self.hi)
    }

    /// The triangles, in the mesh's frame.
    pub(crate) fn triangles(&self) -> &[[Point; 3]] {
        &self.triangles
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    /// True when there is no triangle (never, for a constructed mesh).
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// The nearest intersection along a unit ray (Möller–Trumbore), with the triangle's
    /// unit normal.
    pub(crate) fn intersect(&self, o: &Point, d: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        if !ray_meets_box(o, d, &self.lo, &self.hi) {
            return None;
        }
        let mut best: Option<(f64, Vector3<f64>)> = None;
        for [a, b, c] in &self.triangles {
            let (e1, e2) = (b - a, c - a);
            let pv = d.cross(&e2);
            let det = e1.dot(&pv);
            if det.abs() < 1e-15 {
                continue;
            }
            let inv = 1.0 / det;
            let tv = o - a;
            let u = tv.dot(&pv) * inv;
            if !(0.0..=1.0).contains(&u) {
                continue;
            }
            let qv = tv.cross(&e1);
            let v = d.dot(&qv) * inv;
            if v < 0.0 || u + v > 1.0 {
                continue;
            }
            let t = e2.dot(&qv) * inv;
            if t > 1e-9 && best.is_none_or(|(bt, _)| t < bt) {
                best = Some((t, e1.cross(&e2).normalize()));
            }
        }
        best
    }

    /// The exact distance to the nearest triangle.
    pub(crate) fn distance(&self, p: &Point) -> f64 {
        self.triangles
            .iter()
            .map(|t| (p - closest_on_triangle(p, t)).norm())
            .fold(f64::INFINITY, f64::min)
    }
}

fn ray_meets_box(o: &Point, d: &Vector3<f64>, lo: &Point, hi: &Point) -> bool {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for a in 0..3 {
        if d[a] == 0.0 {
            if o[a] < lo[a] || o[a] > hi[a] {
                return false;
            }
            continue;
        }
        let (ta, tb) = ((lo[a] - o[a]) / d[a], (hi[a] - o[a]) / d[a]);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    t0 <= t1
}

/// The closest point of a triangle to `p` (Ericson, Real-Time Collision Detection §5.1.5).
fn closest_on_triangle(p: &Point, [a, b, c]: &[Point; 3]) -> Point {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return *a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return *b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return *c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// Binary STL: 80-byte header, u32 count, 50 bytes per triangle; otherwise ASCII.
fn parse_stl(bytes: &[u8]) -> Result<Vec<[Point; 3]>, String> {
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes(bytes[80..84].try_into().expect("4 bytes")) as usize;
        if bytes.len() == 84 + 50 * n {
            let f = |at: usize| f64::from(f32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes")));
            return Ok((0..n)
                .map(|i| {
                    let base = 84 + 50 * i + 12;
                    [0, 1, 2]
                        .map(|v| Point::new(f(base + 12 * v), f(base + 12 * v + 4), f(base + 12 * v + 8)))
                })
                .collect());
        }
    }
    let text = std::str::from_utf8(bytes).map_err(|_| {
        "neither binary STL (size does not match its triangle count) nor ASCII STL".to_string()
    })?;
    let mut vertices = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        if words.next() == Some("vertex") {
            let v: Result<Vec<f64>, _> = words.map(str::parse).collect();
            match v.as_deref() {
                Ok([x, y, z]) => vertices.push(Point::new(*x, *y, *z)),
                _ => return Err(format!("line {}: a vertex needs three numbers", line_no + 1)),
            }
        }
    }
    if vertices.len() % 3 != 0 {
        return Err(format!(
            "{} vertices is not a whole number of triangles",
            vertices.len()
        ));
    }
    Ok(vertices.chunks(3).map(|c| [c[0], c[1], c[2]]).collect())
}

/// OBJ: `v x y z` vertices and `f a b c …` faces (1-based or negative indices, `a/b/c`
/// forms allowed), polygons fanned into triangles.
fn parse_obj(text: &str) -> Result<Vec<[Point; 3]>, String> {
    let mut vertices: Vec<Point> = Vec::new();
    let mut triangles = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let at = |reason: &str| format!("line {}: {reason}", line_no + 1);
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let v: Vec<f64> = words
                    .take(3)
                    .map(str::parse)
                    .collect::<Result<_, _>>()
                    .map_err(|_| at("bad vertex"))?;
                let [x, y, z] = v[..] else {
                    return Err(at("a vertex needs three numbers"));
                };
                vertices.push(Point::new(x, y, z));
            }
            Some("f") => {
                let idx: Vec<usize> = words
                    .map(|w| {
                        let i: i64 = w
                            .split('/')
                            .next()
                            .unwrap_or("")
                            .parse()
                            .map_err(|_| at("bad face index"))?;
                        let k = if i < 0 { vertices.len() as i64 + i } else { i - 1 };
                        usize::try_from(k)
                            .ok()
                            .filter(|&k| k < vertices.len())
                            .ok_or_else(|| at("face index out of range"))
                    })
                    .collect::<Result<_, _>>()?;
                if idx.len() < 3 {
                    return Err(at("a face needs three vertices"));
                }
                for k in 1..idx.len() - 1 {
                    triangles.push([vertices[idx[0]], vertices[idx[k]], vertices[idx[k + 1]]]);
                }
            }
            _ => {}
        }
    }
    Ok(triangles)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit square in z = 0 from two triangles.
    fn square() -> Vec<[Point; 3]> {
        let p = |x, y| Point::new(x, y, 0.0);
        vec![
            [p(0.0, 0.0), p(1.0, 0.0), p(1.0, 1.0)],
            [p(0.0, 0.0), p(1.0, 1.0), p(0.0, 1.0)],
        ]
    }

    #[test]
    fn reads_binary_and_ascii_stl_and_obj_alike() {
        let mut binary = vec![0u8; 80];
        binary.extend(2u32.to_le_bytes());
        for t in square() {
            binary.extend([0u8; 12]);
            for v in t {
                for c in [v.x, v.y, v.z] {
                    binary.extend((c as f32).to_le_bytes());
                }
            }
            binary.extend([0u8; 2]);
        }
        let ascii = "solid s\n facet normal 0 0 1\n outer loop\n vertex 0 0 0\n vertex 1 0 0\n vertex 1 1 0\n endloop\n endfacet\n\
                     facet normal 0 0 1\n outer loop\n vertex 0 0 0\n vertex 1 1 0\n vertex 0 1 0\n endloop\n endfacet\nendsolid s\n";
        let obj = "# square\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2/7 3//2 4\n";
        assert_eq!(parse_stl(&binary).unwrap(), square());
        assert_eq!(parse_stl(ascii.as_bytes()).unwrap(), square());
        assert_eq!(parse_obj(obj).unwrap(), square());
        assert!(parse_obj("v 0 0 0\nf 1 2 3\n").unwrap_err().contains("line 2"));
        assert!(TriangleMesh::new(vec![]).is_err());
    }

    #[test]
    fn rays_and_distances_on_a_mesh() {
        let mesh = TriangleMesh::new(square()).unwrap();
        let (t, n) = mesh
            .intersect(&Point::new(0.3, 0.6, 2.0), &-Vector3::z())
            .unwrap();
        assert!((t - 2.0).abs() < 1e-12 && (n.z.abs() - 1.0).abs() < 1e-12);
        assert!(
            mesh.intersect(&Point::new(1.3, 0.6, 2.0), &-Vector3::z())
                .is_none()
        );
        assert!((mesh.distance(&Point::new(0.5, 0.5, 0.3)) - 0.3).abs() < 1e-12);
        assert!(
            (mesh.distance(&Point::new(2.0, 0.5, 0.0)) - 1.0).abs() < 1e-12,
            "to the edge"
        );
        assert!(
            (mesh.distance(&Point::new(-3.0, -4.0, 0.0)) - 5.0).abs() < 1e-12,
            "to the corner"
        );
    }
}
