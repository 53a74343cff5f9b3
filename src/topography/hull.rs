//! The particle's convex hull as the topography uses it: vertices, the edge
//! graph (for hill-climbing to the top vertex and walking the cap), the
//! triangles with outward normals, and the facets (coplanar triangles
//! merged) as planes `n·v ≤ d` in the body frame.
//!
//! # Upper envelope of a convex body
//! A convex polytope is the intersection of its facet half-spaces
//! `n_i·p ≤ d_i`. On the vertical line through (x, y) every facet gives
//! `n_iz·z ≤ d_i − n_ix·x − n_iy·y =: c_i(x, y)`, so
//! - facets with `n_iz > 0` (facing up) bound z from above: `z ≤ c_i / n_iz`,
//! - facets with `n_iz < 0` (facing down) bound z from below: `z ≥ c_i / n_iz`,
//! - vertical facets (`n_iz = 0`) are a condition on (x, y) alone: `c_i ≥ 0`.
//!
//! Hence the upper envelope is `z_upper(x, y) = min_{up} c_i / n_iz`, valid
//! where the line meets the body, i.e. where `max_{down} c_j / n_jz ≤ z_upper`
//! and every vertical condition holds ([`ParticleHull::upper_envelope_body_m`]).
//!
//! # The visible triangles (the stamping kernel)
//! Equivalently, seen from above, the upper surface is made of the hull's
//! upward-facing triangles (`n_z > 0`); their projections tile the hull's
//! shadow without overlap, and over each one z_upper is that triangle's
//! plane. The kernel rasterises these projections (see `stamp.rs`); the
//! facet form above is the independent reference it is tested against, and
//! both are tested against ray casting.
//!
//! # The cap
//! For the imprint only the part of the hull within Δz2 of its top matters:
//! the cap `C = hull ∩ {z > z_top − Δz2}`. Its upper surface consists of
//! the upward triangles that reach above `z_top − Δz2`, i.e. the triangles
//! incident to hull vertices above that level; those vertices form a
//! connected part of the edge graph (the super-level set of a linear
//! function on a convex polytope), found by a walk from the top vertex.

use crate::topography::TopographyError;
use nalgebra::{Matrix3, Point3, Vector3};

/// Facets whose unit normal has |n_z| below this count as vertical: they
/// constrain only (x, y).
const VERTICAL_NZ: f64 = 1e-12;

/// Convex hull of a particle in its body frame, prepared for stamping.
#[derive(Debug, Clone)]
pub struct ParticleHull {
    /// Hull vertices in the body frame, m.
    pub(crate) vertices_body_m: Vec<Vector3<f64>>,
    /// Compressed adjacency: neighbours of vertex i are
    /// `nbr[nbr_start[i]..nbr_start[i + 1]]`.
    pub(crate) nbr_start: Vec<u32>,
    pub(crate) nbr: Vec<u32>,
    /// Hull triangles (vertex indices).
    pub(crate) tris: Vec<[u32; 3]>,
    /// Outward unit normals of the triangles, body frame.
    pub(crate) tri_normal_body: Vec<Vector3<f64>>,
    /// Compressed vertex → triangle incidence, same layout.
    pub(crate) vt_start: Vec<u32>,
    pub(crate) vt: Vec<u32>,
    /// Facet outward unit normals in the body frame (coplanar hull triangles
    /// merged into one facet).
    pub(crate) facet_normal_body: Vec<Vector3<f64>>,
    /// Facet offsets d in `n·v ≤ d`, m.
    pub(crate) facet_offset_m: Vec<f64>,
    /// Largest distance of a hull vertex from the body origin, m.
    pub(crate) radius_m: f64,
    /// Number of triangles of the hull before merging coplanar ones.
    n_triangles: usize,
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

impl ParticleHull {
    /// Builds the convex hull of `vertices_body_m` (body frame, m; e.g.
    /// `Particle::vertices_body_m`) with parry's `try_convex_hull`, merges
    /// coplanar triangles into facets and builds the edge graph. Duplicate
    /// points are removed first (parry rejects them).
    ///
    /// Errors: [`TopographyError::DegenerateHull`] for fewer than four
    /// distinct points, non-finite coordinates, or coplanar input.
    pub fn from_body_vertices(vertices_body_m: &[Point3<f64>]) -> Result<Self, TopographyError> {
        let n_in = vertices_body_m.len();
        if let Some(p) = vertices_body_m
            .iter()
            .find(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
        {
            return Err(TopographyError::DegenerateHull {
                n_points: n_in,
                reason: format!(
                    "a vertex has a non-finite coordinate ({p:?}); fix the particle mesh"
                ),
            });
        }
        // Remove exact and near-exact duplicates (parry panics or fails on them).
        let scale = vertices_body_m
            .iter()
            .map(|p| p.coords.amax())
            .fold(0.0_f64, f64::max)
            .max(f64::MIN_POSITIVE);
        let q = scale * 1e-12;
        let mut keyed: Vec<((i64, i64, i64), Point3<f64>)> = vertices_body_m
            .iter()
            .map(|p| {
                (
                    (
                        (p.x / q).round() as i64,
                        (p.y / q).round() as i64,
                        (p.z / q).round() as i64,
                    ),
                    *p,
                )
            })
            .collect();
        keyed.sort_by_key(|a| a.0);
        keyed.dedup_by(|a, b| a.0 == b.0);
        if keyed.len() < 4 {
            return Err(TopographyError::DegenerateHull {
                n_points: n_in,
                reason: format!(
                    "only {} distinct points; a convex hull needs at least 4 non-coplanar points",
                    keyed.len()
                ),
            });
        }
        let pts: Vec<parry3d_f64::math::Vector> = keyed
            .iter()
            .map(|(_, p)| parry3d_f64::math::Vector::new(p.x, p.y, p.z))
            .collect();
        let (hv, tris) = parry3d_f64::transformation::try_convex_hull(&pts).map_err(|e| {
            TopographyError::DegenerateHull {
                n_points: n_in,
                reason: format!("parry convex hull failed: {e:?} (points coplanar or degenerate?)"),
            }
        })?;
        let verts: Vec<Vector3<f64>> = hv.iter().map(|v| Vector3::new(v.x, v.y, v.z)).collect();
        Self::from_hull_mesh(verts, tris, n_in)
    }

    fn from_hull_mesh(
        verts: Vec<Vector3<f64>>,
        tris: Vec<[u32; 3]>,
        n_in: usize,
    ) -> Result<Self, TopographyError> {
        let nv = verts.len();
        let degenerate = |reason: String| TopographyError::DegenerateHull {
            n_points: n_in,
            reason,
        };
        if tris.len() < 4 || nv < 4 {
            return Err(degenerate(format!(
                "hull has {} vertices and {} triangles; the points are coplanar",
                nv,
                tris.len()
            )));
        }
        let centroid = verts.iter().fold(Vector3::zeros(), |a, v| a + v) / nv as f64;
        // Triangle normals (outward) and areas.
        let mut tri_n = Vec::with_capacity(tris.len());
        let mut tri_area = Vec::with_capacity(tris.len());
        for t in &tris {
            let (a, b, c) = (
                verts[t[0] as usize],
                verts[t[1] as usize],
                verts[t[2] as usize],
            );
            let mut n = (b - a).cross(&(c - a));
            let area2 = n.norm();
            if area2 > 0.0 {
                n /= area2;
            }
            // Orient outward against the hull's vertex centroid.
            if n.dot(&(a - centroid)) < 0.0 {
                n = -n;
            }
            tri_n.push(n);
            tri_area.push(area2);
        }
        // Merge coplanar triangles that share an edge (union-find over edges).
        let mut edges: Vec<(u32, u32, usize)> = Vec::with_capacity(tris.len() * 3);
        for (ti, t) in tris.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                edges.push((a.min(b), a.max(b), ti));
            }
        }
        edges.sort_unstable();
        let mut parent: Vec<usize> = (0..tris.len()).collect();
        for w in edges.windows(2) {
            if w[0].0 == w[1].0 && w[0].1 == w[1].1 {
                let (t1, t2) = (w[0].2, w[1].2);
                if tri_n[t1].dot(&tri_n[t2]) > 1.0 - 1e-10 {
                    let (r1, r2) = (find(&mut parent, t1), find(&mut parent, t2));
                    if r1 != r2 {
                        parent[r2] = r1;
                    }
                }
            }
        }
        let mut facet_of_root = vec![u32::MAX; tris.len()];
        let mut facet_of_tri = vec![0u32; tris.len()];
        let mut best_tri: Vec<usize> = Vec::new();
        for ti in 0..tris.len() {
            let r = find(&mut parent, ti);
            if facet_of_root[r] == u32::MAX {
                facet_of_root[r] = best_tri.len() as u32;
                best_tri.push(ti);
            }
            let f = facet_of_root[r];
            facet_of_tri[ti] = f;
            if tri_area[ti] > tri_area[best_tri[f as usize]] {
                best_tri[f as usize] = ti;
            }
        }
        let facet_normal_body: Vec<Vector3<f64>> = best_tri.iter().map(|&t| tri_n[t]).collect();
        let mut facet_offset_m = vec![f64::NEG_INFINITY; best_tri.len()];
        for (ti, t) in tris.iter().enumerate() {
            let f = facet_of_tri[ti] as usize;
            for &v in t {
                facet_offset_m[f] =
                    facet_offset_m[f].max(facet_normal_body[f].dot(&verts[v as usize]));
            }
        }
        // Vertex adjacency (unique edges) and vertex → facet incidence.
        let mut adj: Vec<Vec<u32>> = vec![Vec::new(); nv];
        let mut vtl: Vec<Vec<u32>> = vec![Vec::new(); nv];
        for (ti, t) in tris.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                adj[a as usize].push(b);
                adj[b as usize].push(a);
                vtl[t[k] as usize].push(ti as u32);
            }
        }
        let mut nbr_start = Vec::with_capacity(nv + 1);
        let mut nbr = Vec::new();
        let mut vt_start = Vec::with_capacity(nv + 1);
        let mut vt = Vec::new();
        for i in 0..nv {
            vt_start.push(vt.len() as u32);
            vt.extend_from_slice(&vtl[i]);
            adj[i].sort_unstable();
            adj[i].dedup();
            nbr_start.push(nbr.len() as u32);
            nbr.extend_from_slice(&adj[i]);
        }
        nbr_start.push(nbr.len() as u32);
        vt_start.push(vt.len() as u32);
        let radius_m = verts.iter().map(|v| v.norm()).fold(0.0, f64::max);
        // Volume by the divergence theorem over the triangles; ~0 for coplanar input.
        let volume_m3: f64 = tris
            .iter()
            .zip(&tri_n)
            .zip(&tri_area)
            .map(|((t, n), a2)| 0.5 * a2 * n.dot(&(verts[t[0] as usize] - centroid)) / 3.0)
            .sum();
        let span = verts
            .iter()
            .map(|v| (v - centroid).norm())
            .fold(0.0, f64::max);
        if volume_m3.is_nan() || volume_m3 <= 1e-9 * span.powi(3) {
            return Err(degenerate(format!(
                "the hull has (almost) no volume ({volume_m3:.3e} m³ for a span of {span:.3e} m): the points are coplanar"
            )));
        }
        Ok(ParticleHull {
            vertices_body_m: verts,
            nbr_start,
            nbr,
            n_triangles: tris.len(),
            tris,
            tri_normal_body: tri_n,
            vt_start,
            vt,
            facet_normal_body,
            facet_offset_m,
            radius_m,
        })
    }

    /// Number of hull vertices.
    pub fn n_vertices(&self) -> usize {
        self.vertices_body_m.len()
    }

    /// Number of facets (coplanar hull triangles merged).
    pub fn n_facets(&self) -> usize {
        self.facet_normal_body.len()
    }

    /// Number of hull triangles before merging coplanar ones.
    pub fn n_triangles(&self) -> usize {
        self.n_triangles
    }

    /// Largest distance of a hull vertex from the body origin, m: bounds how
    /// far a rotation by θ moves any hull point (θ · radius).
    pub fn radius_m(&self) -> f64 {
        self.radius_m
    }

    /// Hull vertices in the body frame, m.
    pub fn vertices_body_m(&self) -> &[Vector3<f64>] {
        &self.vertices_body_m
    }

    /// Highest world z of the rotated hull, `max_v (R·v)_z`, m (relative to
    /// the body origin), by a full scan.
    pub fn top_z_m(&self, rot_body_to_world: &Matrix3<f64>) -> f64 {
        let r2 = rot_body_to_world.row(2).transpose();
        self.vertices_body_m
            .iter()
            .map(|v| r2.dot(v))
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Upper envelope of the rotated hull (the reference path over all
    /// facets, see the module docs): the world z, relative to the body
    /// origin, of the hull's upper surface on the vertical line at
    /// horizontal offset `(dx_m, dy_m)` from the body origin; `None` where the
    /// line misses the hull.
    pub fn upper_envelope_body_m(
        &self,
        rot_body_to_world: &Matrix3<f64>,
        dx_m: f64,
        dy_m: f64,
    ) -> Option<f64> {
        let mut upper = f64::INFINITY;
        let mut lower = f64::NEG_INFINITY;
        let tol = 1e-12 * self.radius_m.max(f64::MIN_POSITIVE);
        for (nb, &d) in self.facet_normal_body.iter().zip(&self.facet_offset_m) {
            let n = rot_body_to_world * nb;
            let c = d - n.x * dx_m - n.y * dy_m;
            if n.z > VERTICAL_NZ {
                upper = upper.min(c / n.z);
            } else if n.z < -VERTICAL_NZ {
                lower = lower.max(c / n.z);
            } else if c < -tol {
                return None;
            }
        }
        if upper.is_finite() && lower <= upper + tol {
            Some(upper)
        } else {
            None
        }
    }

    /// Index of the vertex with the highest world z, found by climbing the
    /// edge graph from `start` (a local maximum of a linear function over
    /// the vertices of a convex polytope is global). Returns (index, z).
    pub(crate) fn climb_to_top(&self, r2: &Vector3<f64>, start: u32) -> (u32, f64) {
        let mut cur = start;
        let mut zc = r2.dot(&self.vertices_body_m[cur as usize]);
        loop {
            let (a, b) = (
                self.nbr_start[cur as usize] as usize,
                self.nbr_start[cur as usize + 1] as usize,
            );
            let mut best = cur;
            let mut zb = zc;
            for &w in &self.nbr[a..b] {
                let zw = r2.dot(&self.vertices_body_m[w as usize]);
                if zw > zb {
                    zb = zw;
                    best = w;
                }
            }
            if best == cur {
                return (cur, zc);
            }
            cur = best;
            zc = zb;
        }
    }
}
