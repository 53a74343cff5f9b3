//! Mesh cleaning and validation: welding, closedness (2-manifold edges),
//! consistent outward orientation, degenerate triangles, volume, and the
//! volume centroid.

use super::io::Soup;
use super::ParticleError;
use nalgebra::{Point3, Vector3};
use std::collections::HashMap;
use std::path::Path;

/// Relative welding tolerance (fraction of the bounding-box diagonal).
pub const WELD_REL: f64 = 1e-9;
/// A triangle with area below this fraction of diag² is degenerate.
pub const DEGENERATE_AREA_REL: f64 = 1e-14;
/// A mesh with |volume| below this fraction of diag³ has zero volume.
pub const ZERO_VOLUME_REL: f64 = 1e-12;
/// Particle sizes (largest bounding-box edge) outside this range, m, get a
/// units warning.
pub const PLAUSIBLE_SIZE_M: (f64, f64) = (10e-6, 0.1);

/// A validated, outward-oriented, closed mesh with its volume centroid at
/// the origin.
pub(crate) struct Cleaned {
    pub vertices: Vec<Point3<f64>>,
    pub triangles: Vec<[u32; 3]>,
    pub warnings: Vec<String>,
}

/// Vertices (m) and triangles of an indexed mesh.
pub(crate) type IndexedMesh = (Vec<Point3<f64>>, Vec<[u32; 3]>);

/// Welds a triangle soup (corners closer than [`WELD_REL`]·diag merge)
/// into an indexed mesh.
pub(crate) fn weld(path: &Path, soup: &Soup) -> Result<IndexedMesh, ParticleError> {
    for (t, tri) in soup.iter().enumerate() {
        for p in tri {
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                return Err(ParticleError::NonFinite {
                    path: path.to_path_buf(),
                    triangle: t,
                });
            }
        }
    }
    let diag = bbox_diag(soup.iter().flatten());
    let tol = (WELD_REL * diag).max(f64::MIN_POSITIVE);
    let key = |p: &Point3<f64>| {
        [
            (p.x / tol).floor() as i64,
            (p.y / tol).floor() as i64,
            (p.z / tol).floor() as i64,
        ]
    };
    let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
    let mut vertices: Vec<Point3<f64>> = Vec::new();
    let mut triangles = Vec::with_capacity(soup.len());
    for tri in soup {
        let mut idx = [0u32; 3];
        for (k, p) in tri.iter().enumerate() {
            let c = key(p);
            let mut found = None;
            'search: for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        if let Some(list) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) {
                            for &i in list {
                                if (vertices[i as usize] - p).norm() <= tol {
                                    found = Some(i);
                                    break 'search;
                                }
                            }
                        }
                    }
                }
            }
            idx[k] = match found {
                Some(i) => i,
                None => {
                    let i = vertices.len() as u32;
                    vertices.push(*p);
                    grid.entry(c).or_default().push(i);
                    i
                }
            };
        }
        triangles.push(idx);
    }
    Ok((vertices, triangles))
}

fn bbox_diag<'a>(points: impl Iterator<Item = &'a Point3<f64>>) -> f64 {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for p in points {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    if lo.x.is_finite() {
        (hi - lo).norm()
    } else {
        0.0
    }
}

/// Validates an indexed mesh and moves its volume centroid to the origin.
/// Inward-oriented meshes are flipped (with a warning).
pub(crate) fn validate(
    path: &Path,
    mut vertices: Vec<Point3<f64>>,
    mut triangles: Vec<[u32; 3]>,
) -> Result<Cleaned, ParticleError> {
    let p = || path.to_path_buf();
    if triangles.is_empty() || vertices.is_empty() {
        return Err(ParticleError::Empty { path: p() });
    }
    for (t, tri) in triangles.iter().enumerate() {
        for &i in tri {
            let Some(v) = vertices.get(i as usize) else {
                return Err(ParticleError::Parse {
                    path: p(),
                    fault: format!("triangle {t} refers to vertex {i} of {}", vertices.len()),
                });
            };
            if !(v.x.is_finite() && v.y.is_finite() && v.z.is_finite()) {
                return Err(ParticleError::NonFinite {
                    path: p(),
                    triangle: t,
                });
            }
        }
    }
    let diag = bbox_diag(vertices.iter());
    let mut warnings = Vec::new();
    // Degenerate triangles.
    for (t, tri) in triangles.iter().enumerate() {
        let [a, b, c] = tri.map(|i| vertices[i as usize]);
        let area = 0.5 * (b - a).cross(&(c - a)).norm();
        if tri[0] == tri[1]
            || tri[1] == tri[2]
            || tri[0] == tri[2]
            || area.is_nan()
            || area <= DEGENERATE_AREA_REL * diag * diag
        {
            return Err(ParticleError::Degenerate {
                path: p(),
                triangle: t,
                area_m2: area,
                corners: [a, b, c].map(|q| [q.x, q.y, q.z]),
            });
        }
    }
    // Closed 2-manifold: every undirected edge used exactly twice, once in
    // each direction (consistent orientation).
    let mut edges: HashMap<(u32, u32), (usize, usize)> = HashMap::new(); // (forward, backward) uses
    for tri in &triangles {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            let e = edges.entry((a.min(b), a.max(b))).or_insert((0, 0));
            if a < b {
                e.0 += 1;
            } else {
                e.1 += 1;
            }
        }
    }
    let mut bad: Vec<((u32, u32), (usize, usize))> = edges
        .iter()
        .filter(|(_, &(f, b))| f + b != 2 || f != 1)
        .map(|(&e, &u)| (e, u))
        .collect();
    bad.sort();
    if let Some(&((a, b), (f, bw))) = bad.first() {
        let (va, vb) = (vertices[a as usize], vertices[b as usize]);
        if f + bw != 2 {
            return Err(ParticleError::NotManifold {
                path: p(),
                uses: f + bw,
                a: [va.x, va.y, va.z],
                b: [vb.x, vb.y, vb.z],
                n_bad_edges: bad.iter().filter(|(_, (f, b))| f + b != 2).count(),
            });
        }
        return Err(ParticleError::NotOriented {
            path: p(),
            a: [va.x, va.y, va.z],
            b: [vb.x, vb.y, vb.z],
        });
    }
    // Signed volume and volume centroid (tetrahedra against a reference
    // point inside the bounding box, for accuracy).
    let reference = vertices[0];
    let mut vol = 0.0;
    let mut moment = Vector3::zeros();
    for tri in &triangles {
        let [a, b, c] = tri.map(|i| vertices[i as usize] - reference);
        let v6 = a.dot(&b.cross(&c));
        vol += v6;
        moment += (a + b + c) * v6;
    }
    let volume = vol / 6.0;
    if volume.is_nan() || volume.abs() <= ZERO_VOLUME_REL * diag * diag * diag {
        return Err(ParticleError::ZeroVolume {
            path: p(),
            volume_m3: volume,
        });
    }
    let centroid = reference + moment / (4.0 * vol);
    if volume < 0.0 {
        for t in triangles.iter_mut() {
            t.swap(1, 2);
        }
        warnings.push(format!(
            "{}: triangles were oriented inward; flipped to outward",
            path.display()
        ));
    }
    for v in vertices.iter_mut() {
        *v = Point3::from(*v - centroid);
    }
    // Units hint.
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for v in &vertices {
        lo = lo.inf(&v.coords);
        hi = hi.sup(&v.coords);
    }
    let size = (hi - lo).max();
    if size < PLAUSIBLE_SIZE_M.0 || size > PLAUSIBLE_SIZE_M.1 {
        let hint = if size > PLAUSIBLE_SIZE_M.1 && size < 1000.0 {
            " (coordinates in mm? scale by 1e-3)"
        } else if size >= 1000.0 {
            " (coordinates in µm? scale by 1e-6)"
        } else {
            ""
        };
        warnings.push(format!(
            "{}: particle size {size:.4e} m is outside the plausible 10 µm – 10 cm; mesh \
             coordinates are read as metres{hint}",
            path.display()
        ));
    }
    Ok(Cleaned {
        vertices,
        triangles,
        warnings,
    })
}
