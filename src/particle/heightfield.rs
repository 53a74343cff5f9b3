//! The rigid indenter's lower surface as a height field (docs/model.md §1.2), by
//! vertical ray casts on parry3d's TriMesh (BVH-accelerated, ~0.3 µs per ray).

use super::Particle;
use crate::fe::job::HeightField;
use crate::orient::{angles_from_r, rotation_star};
use nalgebra::{Point3, Vector3};
use parry3d_f64::math::Vector as GVec;
use parry3d_f64::query::{Ray, RayCast};
use parry3d_f64::shape::TriMesh;

/// Lower-surface height field of particle `p` in orientation `r_body`:
/// the particle is rotated by R*(α, β) of r (so that r points along world
/// +z and the face of orientation r points down), and vertical rays cast
/// upward on an `n × n` grid of half-width `half_width_m` centred on the
/// lowest point (x = y = 0 there; for a lowest edge or face, the mean of its
/// vertices) give the height of the lower surface above the lowest point, m;
/// [`HeightField::MISS_M`] where a ray misses. `n` is clamped to ≥ 2.
///
/// # Panics
/// If the particle's triangles cannot form a parry TriMesh, which cannot
/// happen for a validated [`Particle`].
pub fn lower_surface_height_field(
    p: &Particle,
    r_body: &Vector3<f64>,
    half_width_m: f64,
    n: usize,
) -> HeightField {
    lower_surface_height_field_with(
        p,
        r_body,
        half_width_m,
        n,
        p.triangles.len() > LARGE_MESH_TRIANGLES,
    )
}

/// The frame of an FE job's indenter: the particle rotated by R*(α, β) of
/// `r_body` (docs/model.md §1.1) and shifted so that its lowest point (the
/// centre of the lowest vertices) sits at the origin: x' = rot·x − shift.
pub struct PosedFrame {
    /// The rotation R*.
    pub rot: nalgebra::Matrix3<f64>,
    /// The rotated body-frame vertices (not shifted), m.
    pub rotated: Vec<Point3<f64>>,
    /// (centre x, centre y, z) of the lowest vertices after rotation, m.
    pub shift: Vector3<f64>,
    /// Height of the rotated particle (z extent), m.
    pub size: f64,
}

/// The [`PosedFrame`] of `p` pressed along −`r_body`.
pub fn posed_frame(p: &Particle, r_body: &Vector3<f64>) -> PosedFrame {
    let (alpha, beta) = angles_from_r(r_body);
    let rot = rotation_star(alpha, beta);
    let rotated: Vec<Point3<f64>> = p.vertices_body_m.iter().map(|v| rot * v).collect();
    let z_min = rotated.iter().map(|v| v.z).fold(f64::INFINITY, f64::min);
    let z_max = rotated
        .iter()
        .map(|v| v.z)
        .fold(f64::NEG_INFINITY, f64::max);
    let size = (z_max - z_min).max(f64::MIN_POSITIVE);
    let tol = 1e-9 * size;
    let (mut cx, mut cy, mut k) = (0.0, 0.0, 0usize);
    for v in rotated.iter().filter(|v| v.z <= z_min + tol) {
        cx += v.x;
        cy += v.y;
        k += 1;
    }
    PosedFrame {
        rot,
        rotated,
        shift: Vector3::new(cx / k as f64, cy / k as f64, z_min),
        size,
    }
}

/// [`lower_surface_height_field`] with the ray-casting structure chosen:
/// `shared_bvh` casts rotated rays on one body-frame BVH kept per particle
/// (what meshes above [`LARGE_MESH_TRIANGLES`] use), otherwise the mesh is
/// rotated and a BVH built for this call. Both give the same field up to
/// round-off.
pub fn lower_surface_height_field_with(
    p: &Particle,
    r_body: &Vector3<f64>,
    half_width_m: f64,
    n: usize,
    shared_bvh: bool,
) -> HeightField {
    let n = n.max(2);
    let PosedFrame {
        rot,
        rotated,
        shift,
        size,
    } = posed_frame(p, r_body);
    let (cx, cy, z_min) = (shift.x, shift.y, shift.z);
    let d = 2.0 * half_width_m / (n - 1) as f64;
    if shared_bvh {
        // One BVH of the body-frame mesh per particle; rays rotated into it.
        let mesh = body_frame_mesh(p);
        let inv = rot.transpose();
        let shift = Vector3::new(cx, cy, z_min);
        let dir = inv * Vector3::z();
        let gdir = GVec::new(dir.x, dir.y, dir.z);
        let z0 = -size;
        let mut height_m = Vec::with_capacity(n * n);
        for iy in 0..n {
            let y = -half_width_m + iy as f64 * d;
            for ix in 0..n {
                let x = -half_width_m + ix as f64 * d;
                let o = inv * (Vector3::new(x, y, z0) + shift);
                let ray = Ray::new(GVec::new(o.x, o.y, o.z), gdir);
                let h = match mesh.cast_local_ray(&ray, 3.0 * size, true) {
                    Some(toi) => (z0 + toi).max(0.0),
                    None => HeightField::MISS_M,
                };
                height_m.push(h);
            }
        }
        return HeightField::centred_square(half_width_m, n, height_m);
    }
    let verts: Vec<GVec> = rotated
        .iter()
        .map(|v| GVec::new(v.x - cx, v.y - cy, v.z - z_min))
        .collect();
    let mesh = TriMesh::new(verts, p.triangles.clone()).expect("a validated mesh is a TriMesh");
    let z0 = -size;
    let mut height_m = Vec::with_capacity(n * n);
    for iy in 0..n {
        let y = -half_width_m + iy as f64 * d;
        for ix in 0..n {
            let x = -half_width_m + ix as f64 * d;
            let ray = Ray::new(GVec::new(x, y, z0), GVec::new(0.0, 0.0, 1.0));
            let h = match mesh.cast_local_ray(&ray, 3.0 * size, true) {
                Some(toi) => (z0 + toi).max(0.0),
                None => HeightField::MISS_M,
            };
            height_m.push(h);
        }
    }
    HeightField::centred_square(half_width_m, n, height_m)
}

/// Meshes with more triangles than this share one body-frame BVH across
/// height fields ([`body_frame_mesh`]) instead of building one per
/// orientation (a scan's 10⁶ triangles take about a second per build);
/// smaller meshes keep the per-orientation build, bit for bit.
pub const LARGE_MESH_TRIANGLES: usize = 50_000;

/// The body-frame TriMesh of `p`, built once per particle (by hash) and
/// kept for the next height fields of the same particle.
fn body_frame_mesh(p: &Particle) -> std::sync::Arc<TriMesh> {
    use std::sync::{Arc, Mutex, OnceLock};
    type Cached = Option<(String, Arc<TriMesh>)>;
    static CACHE: OnceLock<Mutex<Cached>> = OnceLock::new();
    let cache = CACHE.get_or_init(|| Mutex::new(None));
    let mut guard = cache.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((hash, mesh)) = guard.as_ref() {
        if *hash == p.hash {
            return mesh.clone();
        }
    }
    let verts: Vec<GVec> = p
        .vertices_body_m
        .iter()
        .map(|v| GVec::new(v.x, v.y, v.z))
        .collect();
    let mesh =
        Arc::new(TriMesh::new(verts, p.triangles.clone()).expect("a validated mesh is a TriMesh"));
    *guard = Some((p.hash.clone(), mesh.clone()));
    mesh
}
