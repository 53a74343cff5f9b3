//! Orientation vectors and interpolation over orientation (docs/model.md §1.1, §1.4).
//!
//! * [`r_from_angles`], [`angles_from_r`], [`rotation_star`]: the orientation
//!   angles (α, β), the orientation vector `r(α,β) = R_y(α)·R_x(β)·e_z` (the
//!   body-frame direction that points along world +z) and the rotation
//!   `R*(α,β) = (R_y(α)·R_x(β))^T` with `R*·r = e_z`.
//! * [`SphericalTriangulation`]: the convex hull of the unit support vectors
//!   r_i (= their spherical Delaunay triangulation) and the normalised
//!   barycentric weights g_i of a query direction (docs/model.md §1.4).
//!
//! Everything numerical works with the unit vector r; the angles are only a
//! label (they are badly non-uniform near β = ±π/2).

pub mod hull;

pub use hull::{convex_hull_indexed, HullError};

use nalgebra::{Matrix3, Vector3};
use std::collections::HashMap;
use thiserror::Error;

/// Orientation vector of docs/model.md §1.1:
/// `r(α,β) = R_y(α)·R_x(β)·e_z = [cos β sin α, −sin β, cos α cos β]` (unit, body frame).
/// Angles in radians.
pub fn r_from_angles(alpha: f64, beta: f64) -> Vector3<f64> {
    let (sa, ca) = alpha.sin_cos();
    let (sb, cb) = beta.sin_cos();
    Vector3::new(cb * sa, -sb, ca * cb)
}

/// Inverse of [`r_from_angles`]: (α, β) in radians with α ∈ (−π, π],
/// β ∈ [−π/2, π/2]. `r` need not be normalised (it must not be zero).
///
/// Robust at the poles β = ±π/2 (r = ∓e_y), where α is arbitrary and 0 is
/// returned: β is computed as `atan2(−r_y, hypot(r_x, r_z))`, which keeps full
/// accuracy there (unlike `asin`).
pub fn angles_from_r(r: &Vector3<f64>) -> (f64, f64) {
    let rho = r.x.hypot(r.z);
    let beta = (-r.y).atan2(rho);
    let alpha = if rho == 0.0 { 0.0 } else { r.x.atan2(r.z) };
    (alpha, beta)
}

/// `R*(α,β) = (R_y(α)·R_x(β))^T` (docs/model.md §1.1): turns the stored body-frame
/// geometry into its current orientation; `R*·r(α,β) = e_z`.
pub fn rotation_star(alpha: f64, beta: f64) -> Matrix3<f64> {
    let (sa, ca) = alpha.sin_cos();
    let (sb, cb) = beta.sin_cos();
    #[rustfmt::skip]
    let ry = Matrix3::new(
        ca, 0.0, sa,
        0.0, 1.0, 0.0,
        -sa, 0.0, ca,
    );
    #[rustfmt::skip]
    let rx = Matrix3::new(
        1.0, 0.0, 0.0,
        0.0, cb, -sb,
        0.0, sb, cb,
    );
    (ry * rx).transpose()
}

/// Why a set of support vectors cannot be triangulated.
#[derive(Debug, Error)]
pub enum OrientError {
    /// Fewer than four vectors cannot enclose the origin.
    #[error(
        "{n} support vector(s) given; at least 4 (enclosing the origin) are needed for a \
         spherical triangulation"
    )]
    TooFew {
        /// Number of vectors given.
        n: usize,
    },
    /// A vector is not of unit length (or not finite).
    #[error(
        "support vector {index} = [{x}, {y}, {z}] has length {norm}, not 1 (normalise it first)"
    )]
    NotUnit {
        /// Index in the input.
        index: usize,
        /// Components.
        x: f64,
        /// y component.
        y: f64,
        /// z component.
        z: f64,
        /// Its Euclidean norm.
        norm: f64,
    },
    /// Two vectors (numerically) coincide.
    #[error(
        "support vectors {a} and {b} coincide (angle {angle_rad:e} rad); de-duplicate the set"
    )]
    Duplicate {
        /// First index.
        a: usize,
        /// Second index.
        b: usize,
        /// Angle between them, rad.
        angle_rad: f64,
    },
    /// The vectors do not surround the origin (coplanar, or all in one
    /// closed hemisphere): some directions would hit no facet.
    #[error(
        "the support vectors do not surround the origin (they are coplanar or lie in one \
         hemisphere; facet {facet} passes {distance:e} from the origin): use an antipodally \
         closed set spanning 3-D"
    )]
    Degenerate {
        /// The offending hull facet.
        facet: usize,
        /// Distance of its plane from the origin.
        distance: f64,
    },
    /// The convex hull computation failed or a vector was left off the hull.
    #[error("convex hull of the support vectors failed: {0}")]
    Hull(String),
}

/// Convex hull of the unit support vectors r_i: its facets are the
/// spherical Delaunay triangles of docs/model.md §1.4. Built once per particle; a
/// query ([`SphericalTriangulation::weights`]) allocates nothing.
#[derive(Debug, Clone)]
pub struct SphericalTriangulation {
    /// The support vectors (unit, body frame).
    vectors: Vec<Vector3<f64>>,
    /// Facets as indices into `vectors`, oriented counter-clockwise seen
    /// from outside (det(a, b, c) > 0).
    facets: Vec<[usize; 3]>,
    /// `edge_normals[f][i]`: the cross product of the two vertices other
    /// than vertex i (in cyclic order), so that `r·edge_normals[f][i]` is
    /// the unnormalised barycentric coordinate of vertex i.
    edge_normals: Vec<[Vector3<f64>; 3]>,
    /// `neighbours[f][i]`: the facet across the edge opposite vertex i.
    neighbours: Vec<[usize; 3]>,
}

impl SphericalTriangulation {
    /// Tolerance on |‖r_i‖ − 1| for the input vectors.
    pub const UNIT_TOL: f64 = 1e-6;
    /// Smallest angle between two distinct support vectors, rad.
    pub const MIN_SEPARATION_RAD: f64 = 1e-7;

    /// Triangulates the unit support vectors `r_body` by their convex hull.
    ///
    /// Errors: fewer than 4 vectors, a non-unit or non-finite vector,
    /// duplicates, or a set that does not surround the origin (coplanar or
    /// hemispherical), so that some ray would cross no facet.
    pub fn new(r_body: &[Vector3<f64>]) -> Result<Self, OrientError> {
        if r_body.len() < 4 {
            return Err(OrientError::TooFew { n: r_body.len() });
        }
        for (index, r) in r_body.iter().enumerate() {
            let norm = r.norm();
            if !norm.is_finite() || (norm - 1.0).abs() > Self::UNIT_TOL {
                return Err(OrientError::NotUnit {
                    index,
                    x: r.x,
                    y: r.y,
                    z: r.z,
                    norm,
                });
            }
        }
        // Duplicates (O(n²), n is small: tens to a few hundred).
        for a in 0..r_body.len() {
            for b in a + 1..r_body.len() {
                let angle_rad = angle_between(&r_body[a], &r_body[b]);
                if angle_rad < Self::MIN_SEPARATION_RAD {
                    return Err(OrientError::Duplicate { a, b, angle_rad });
                }
            }
        }
        let vectors: Vec<Vector3<f64>> = r_body.to_vec();
        let tris = convex_hull_indexed(&vectors).map_err(|e| OrientError::Hull(e.to_string()))?;
        // Orient every facet outward with respect to an interior point (the
        // vertex centroid), then require the origin strictly inside: every
        // facet plane at a positive distance from it.
        let centroid = vectors.iter().sum::<Vector3<f64>>() / vectors.len() as f64;
        let mut used = vec![false; vectors.len()];
        let mut facets = Vec::with_capacity(tris.len());
        let mut edge_normals = Vec::with_capacity(tris.len());
        for (f, t) in tris.iter().enumerate() {
            let mut t = [t[0] as usize, t[1] as usize, t[2] as usize];
            let (a, b, c) = (vectors[t[0]], vectors[t[1]], vectors[t[2]]);
            let n = (b - a).cross(&(c - a));
            let area2 = n.norm();
            if area2 < 1e-14 {
                return Err(OrientError::Degenerate {
                    facet: f,
                    distance: 0.0,
                });
            }
            let n = n / area2;
            if (a - centroid).dot(&n) < 0.0 {
                t.swap(1, 2);
            }
            let (a, b, c) = (vectors[t[0]], vectors[t[1]], vectors[t[2]]);
            let n = (b - a).cross(&(c - a)).normalize();
            let distance = a.dot(&n);
            if distance < 1e-9 {
                return Err(OrientError::Degenerate { facet: f, distance });
            }
            for &i in &t {
                used[i] = true;
            }
            edge_normals.push([b.cross(&c), c.cross(&a), a.cross(&b)]);
            facets.push(t);
        }
        if let Some(i) = used.iter().position(|u| !u) {
            return Err(OrientError::Hull(format!(
                "support vector {i} is not a vertex of the hull (too close to its neighbours)"
            )));
        }
        // A closed triangulation of the sphere by n vertices has 2n − 4 facets.
        if facets.len() != 2 * vectors.len() - 4 {
            return Err(OrientError::Hull(format!(
                "hull has {} facets for {} vertices (expected {})",
                facets.len(),
                vectors.len(),
                2 * vectors.len() - 4
            )));
        }
        let neighbours = facet_neighbours(&facets)?;
        let tri = SphericalTriangulation {
            vectors,
            facets,
            edge_normals,
            neighbours,
        };
        Ok(tri)
    }

    /// Normalised barycentric weights g_i (docs/model.md §1.4) of the facet crossed
    /// by the ray from the origin along `r` (need not be unit, must be
    /// non-zero and finite): `[(i, g_i); 3]` with i an index into the
    /// vectors given to [`SphericalTriangulation::new`], g_i ≥ 0, Σ g_i = 1,
    /// g_i = 1 exactly at support vector i.
    ///
    /// `facet_hint` is the facet found last time for this particle; the
    /// search walks from there across the edge whose plane separates it from
    /// `r` (a few steps for a slowly rotating particle) and falls back to a
    /// brute-force scan. It is updated to the facet found. Out-of-range hints
    /// are accepted (treated as 0). No allocation.
    ///
    /// The coordinates are `λ_i = r·(r_j × r_k)` (the unnormalised
    /// barycentric coordinates of the ray's hit point), so on an edge the
    /// opposite vertex's weight is exactly 0 and the two shared vertices get
    /// the same weights from both facets: the weights are continuous.
    pub fn weights(&self, r: &Vector3<f64>, facet_hint: &mut usize) -> [(usize, f64); 3] {
        let n_f = self.facets.len();
        let mut f = if *facet_hint < n_f { *facet_hint } else { 0 };
        // Visibility walk: on a Delaunay triangulation it terminates; bound
        // it anyway against round-off cycles.
        let mut found = None;
        for _ in 0..n_f + 4 {
            let l = self.lambdas(f, r);
            let (imin, lmin) = argmin3(&l);
            if lmin >= -Self::WALK_TOL * self.lambda_scale(r) {
                found = Some((f, l));
                break;
            }
            f = self.neighbours[f][imin];
        }
        let (f, l) = match found {
            Some(x) => x,
            None => {
                // Brute force: the facet with the largest minimum coordinate.
                let mut best = (0, [0.0; 3], f64::NEG_INFINITY);
                for g in 0..n_f {
                    let l = self.lambdas(g, r);
                    let m = argmin3(&l).1;
                    if m > best.2 {
                        best = (g, l, m);
                    }
                }
                (best.0, best.1)
            }
        };
        *facet_hint = f;
        // Coordinates within round-off of zero are zero: this makes g_i
        // exactly 1 at support vector i ((r_k × r_i)·r_i is not exactly 0
        // in floating point) and costs a relative 1e-14 of continuity.
        let s = l[0].max(0.0) + l[1].max(0.0) + l[2].max(0.0);
        let snap = |x: f64| if x <= Self::SNAP_REL * s { 0.0 } else { x };
        let l = [snap(l[0]), snap(l[1]), snap(l[2])];
        let s = l[0] + l[1] + l[2];
        let t = self.facets[f];
        // Exactly at a support vector (within 1e-13 rad): g = 1 there.
        let imax = if l[0] >= l[1] && l[0] >= l[2] {
            0
        } else if l[1] >= l[2] {
            1
        } else {
            2
        };
        if r.cross(&self.vectors[t[imax]]).norm() <= Self::VERTEX_SNAP_RAD * r.norm() {
            let mut w = [(t[0], 0.0), (t[1], 0.0), (t[2], 0.0)];
            w[imax].1 = 1.0;
            return w;
        }
        if s > 0.0 && s.is_finite() {
            [(t[0], l[0] / s), (t[1], l[1] / s), (t[2], l[2] / s)]
        } else {
            // Degenerate query (r = 0 or NaN): fall back to the first vertex.
            [(t[0], 1.0), (t[1], 0.0), (t[2], 0.0)]
        }
    }

    /// Relative tolerance of the walk's inside test (a coordinate this much
    /// below zero, relative to ‖r‖, counts as on the edge).
    const WALK_TOL: f64 = 1e-13;
    /// Barycentric coordinates below this fraction of their sum are zeroed.
    const SNAP_REL: f64 = 1e-14;
    /// A query this close to a support vector (rad) gets weight exactly 1.
    const VERTEX_SNAP_RAD: f64 = 1e-13;

    fn lambda_scale(&self, r: &Vector3<f64>) -> f64 {
        r.norm()
    }

    #[inline]
    fn lambdas(&self, f: usize, r: &Vector3<f64>) -> [f64; 3] {
        let n = &self.edge_normals[f];
        [r.dot(&n[0]), r.dot(&n[1]), r.dot(&n[2])]
    }

    /// Number of facets (2·n − 4 for n support vectors).
    pub fn n_facets(&self) -> usize {
        self.facets.len()
    }

    /// The support vectors, in input order.
    pub fn vectors(&self) -> &[Vector3<f64>] {
        &self.vectors
    }

    /// Facets as indices into [`SphericalTriangulation::vectors`],
    /// counter-clockwise seen from outside.
    pub fn facets(&self) -> &[[usize; 3]] {
        &self.facets
    }
}

fn argmin3(l: &[f64; 3]) -> (usize, f64) {
    let mut i = 0;
    if l[1] < l[i] {
        i = 1;
    }
    if l[2] < l[i] {
        i = 2;
    }
    (i, l[i])
}

/// Angle between two vectors, rad (accurate for small angles).
pub fn angle_between(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

/// Facet adjacency of a closed, consistently oriented triangle surface.
fn facet_neighbours(facets: &[[usize; 3]]) -> Result<Vec<[usize; 3]>, OrientError> {
    let mut edges: HashMap<(usize, usize), (usize, usize)> = HashMap::new();
    for (f, t) in facets.iter().enumerate() {
        for i in 0..3 {
            let (a, b) = (t[(i + 1) % 3], t[(i + 2) % 3]);
            if edges.insert((a, b), (f, i)).is_some() {
                return Err(OrientError::Hull(format!(
                    "directed edge {a}→{b} used twice (hull not consistently oriented)"
                )));
            }
        }
    }
    let mut neighbours = vec![[usize::MAX; 3]; facets.len()];
    for (f, t) in facets.iter().enumerate() {
        for i in 0..3 {
            let (a, b) = (t[(i + 1) % 3], t[(i + 2) % 3]);
            match edges.get(&(b, a)) {
                Some(&(g, _)) => neighbours[f][i] = g,
                None => {
                    return Err(OrientError::Hull(format!(
                        "edge {a}–{b} has no opposite facet (hull not closed)"
                    )))
                }
            }
        }
    }
    Ok(neighbours)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn octahedron_weights_at_vertices_and_centre() {
        let v: Vec<Vector3<f64>> = vec![
            Vector3::x(),
            -Vector3::x(),
            Vector3::y(),
            -Vector3::y(),
            Vector3::z(),
            -Vector3::z(),
        ];
        let t = SphericalTriangulation::new(&v).unwrap();
        assert_eq!(t.n_facets(), 8);
        let mut hint = 0;
        for (i, r) in v.iter().enumerate() {
            let w = t.weights(r, &mut hint);
            let gi: f64 = w.iter().filter(|(j, _)| *j == i).map(|x| x.1).sum();
            assert_eq!(gi, 1.0);
        }
        let w = t.weights(&Vector3::new(1.0, 1.0, 1.0), &mut hint);
        for (_, g) in w {
            assert!((g - 1.0 / 3.0).abs() < 1e-15);
        }
    }
}
