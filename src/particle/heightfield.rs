//! The rigid indenter's lower surface as a height field (docs/model.md §1.2), by
//! vertical ray casts on parry3d's TriMesh (BVH-accelerated, ~0.3 µs per ray).

use super::Particle;
use crate::fe::job::{HeightField, HullPlanes};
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
    if shared_bvh {
        // One BVH of the body-frame mesh per particle; rays rotated into it.
        let mesh = body_frame_mesh(p);
        let inv = rot.transpose();
        let shift = Vector3::new(cx, cy, z_min);
        let dir = inv * Vector3::z();
        let gdir = GVec::new(dir.x, dir.y, dir.z);
        let z0 = -size;
        let cast = |x: f64, y: f64| {
            let o = inv * (Vector3::new(x, y, z0) + shift);
            let ray = Ray::new(GVec::new(o.x, o.y, o.z), gdir);
            match mesh.cast_local_ray(&ray, 3.0 * size, true) {
                Some(toi) => (z0 + toi).max(0.0),
                None => HeightField::MISS_M,
            }
        };
        return sample_grid(half_width_m, n, size, cast);
    }
    let verts: Vec<GVec> = rotated
        .iter()
        .map(|v| GVec::new(v.x - cx, v.y - cy, v.z - z_min))
        .collect();
    let mesh = TriMesh::new(verts, p.triangles.clone()).expect("a validated mesh is a TriMesh");
    let z0 = -size;
    let cast = |x: f64, y: f64| {
        let ray = Ray::new(GVec::new(x, y, z0), GVec::new(0.0, 0.0, 1.0));
        match mesh.cast_local_ray(&ray, 3.0 * size, true) {
            Some(toi) => (z0 + toi).max(0.0),
            None => HeightField::MISS_M,
        }
    };
    sample_grid(half_width_m, n, size, cast)
}

/// The `n × n` grid over `[-half_width_m, half_width_m]²` of heights
/// `cast(x, y)`. The ray through the lowest point passes exactly through a
/// vertex or an edge of the mesh, where a ray can slip between triangles and
/// hit the top instead: at the node nearest the origin the lowest of five
/// rays (the node and four points 10⁻⁹·`size_m` around it) is kept.
fn sample_grid(
    half_width_m: f64,
    n: usize,
    size_m: f64,
    cast: impl Fn(f64, f64) -> f64,
) -> HeightField {
    let d = 2.0 * half_width_m / (n - 1) as f64;
    let e = 1e-9 * size_m;
    let mut height_m = Vec::with_capacity(n * n);
    for iy in 0..n {
        let y = -half_width_m + iy as f64 * d;
        for ix in 0..n {
            let x = -half_width_m + ix as f64 * d;
            let mut h = cast(x, y);
            if x.abs() <= 0.5 * d && y.abs() <= 0.5 * d {
                for (ox, oy) in [(e, 0.0), (-e, 0.0), (0.0, e), (0.0, -e)] {
                    h = h.min(cast(x + ox, y + oy));
                }
            }
            height_m.push(h);
        }
    }
    HeightField::centred_square(half_width_m, n, height_m)
}

/// Largest number of hull planes an FE job carries (a finely faceted scan
/// has more; its jobs keep the height field's P1 interpolant).
pub const MAX_HULL_PLANES: usize = 2_000;

/// The lower surface of `p` posed along `r_body` (the frame of
/// [`lower_surface_height_field`]) as the planes of its down-facing convex
/// hull faces that lie over the grid of `field`, with smoothing length
/// `smoothing_m` (docs/model.md §1.2). `None` when the planes do not
/// reproduce `field` at every node the rays hit (to 10⁻⁹ of the particle
/// size: a mesh that is not convex) or when more than [`MAX_HULL_PLANES`]
/// are needed.
pub fn lower_surface_planes(
    p: &Particle,
    r_body: &Vector3<f64>,
    field: &HeightField,
    smoothing_m: f64,
) -> Option<HullPlanes> {
    let hull = p.convex_support().ok()?;
    let frame = posed_frame(p, r_body);
    let (x1, y1) = (
        field.x0_m + (field.nx - 1) as f64 * field.dx_m,
        field.y0_m + (field.ny - 1) as f64 * field.dy_m,
    );
    let tol = 1e-9 * frame.size;
    let mut planes: Vec<[f64; 3]> = Vec::new();
    for (f, n) in hull.faces.iter().zip(&hull.normals) {
        let n = frame.rot * n;
        if n.z > -1e-9 {
            continue;
        }
        let v = f.map(|i| frame.rot * hull.points[i] - frame.shift);
        let (lo_x, hi_x) = (
            v.iter().map(|q| q.x).fold(f64::INFINITY, f64::min),
            v.iter().map(|q| q.x).fold(f64::NEG_INFINITY, f64::max),
        );
        let (lo_y, hi_y) = (
            v.iter().map(|q| q.y).fold(f64::INFINITY, f64::min),
            v.iter().map(|q| q.y).fold(f64::NEG_INFINITY, f64::max),
        );
        if hi_x < field.x0_m || lo_x > x1 || hi_y < field.y0_m || lo_y > y1 {
            continue;
        }
        let (a, b) = (-n.x / n.z, -n.y / n.z);
        let plane = [a, b, v[0].z - a * v[0].x - b * v[0].y];
        let same = |q: &[f64; 3]| {
            (q[0] - plane[0]).abs() < 1e-9
                && (q[1] - plane[1]).abs() < 1e-9
                && (q[2] - plane[2]).abs() < tol
        };
        if !planes.iter().any(same) {
            planes.push(plane);
        }
    }
    if planes.is_empty() || planes.len() > MAX_HULL_PLANES {
        return None;
    }
    let hp = HullPlanes {
        planes,
        smoothing_m,
    };
    for iy in 0..field.ny {
        for ix in 0..field.nx {
            let h = field.height_m[iy * field.nx + ix];
            if h >= HeightField::MISS_M {
                continue;
            }
            let (x, y) = (
                field.x0_m + ix as f64 * field.dx_m,
                field.y0_m + iy as f64 * field.dy_m,
            );
            if (hp.height_m(x, y).max(0.0) - h).abs() > tol {
                return None;
            }
        }
    }
    Some(hp)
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
