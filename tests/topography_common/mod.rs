//! Shared shapes and synthetic tracks for the topography tests and bench.
#![allow(dead_code)]

use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3, Vector4};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tribo::topography::TrackSample;

/// Vertices of an icosphere of radius `r_m` (icosahedron subdivided
/// `level` times, midpoints projected onto the sphere), three a facet in
/// facet order (from `tribo::particle::shapes::icosphere`). Duplicates are
/// left in (the hull builder removes them).
pub fn icosphere(r_m: f64, level: u32) -> Vec<Point3<f64>> {
    let (v, t) = tribo::particle::shapes::icosphere(r_m, level);
    t.iter()
        .flat_map(|f| f.iter().map(|&i| v[i as usize]))
        .collect()
}

/// Largest distance of the icosphere's facets from its sphere, m (the
/// tessellation error), for the vertex list of [`icosphere`].
pub fn icosphere_sagitta_m(pts: &[Point3<f64>], r_m: f64) -> f64 {
    // Bound from the longest edge: the facet's circumradius is at most that
    // of an equilateral triangle with the longest edge, and the facet lies
    // r − sqrt(r² − rc²) inside the sphere at its circumcentre.
    let mut max_edge: f64 = 0.0;
    for c in pts.chunks(3) {
        for k in 0..3 {
            max_edge = max_edge.max((c[k] - c[(k + 1) % 3]).norm());
        }
    }
    let rc = max_edge / 3f64.sqrt();
    r_m - (r_m * r_m - rc * rc).sqrt()
}

/// Cube of edge `a_m` centred at the origin.
pub fn cube(a_m: f64) -> Vec<Point3<f64>> {
    let h = 0.5 * a_m;
    let mut v = Vec::new();
    for &x in &[-h, h] {
        for &y in &[-h, h] {
            for &z in &[-h, h] {
                v.push(Point3::new(x, y, z));
            }
        }
    }
    v
}

/// A rock-like random convex particle: `n` random directions scaled onto an
/// ellipsoid with semi-axes (2.45, 1.5, 1.06) mm and jittered ±15 %
/// radially (widths ≈ 4.9 mm and ≈ 2.1 mm like the example particle).
pub fn rock(seed: u64, n: usize) -> Vec<Point3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let d = random_unit(&mut rng);
            let s = 1.0 + 0.15 * (2.0 * rng.random::<f64>() - 1.0);
            Point3::new(2.45e-3 * d.x * s, 1.5e-3 * d.y * s, 1.06e-3 * d.z * s)
        })
        .collect()
}

/// Uniform random unit vector.
pub fn random_unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            2.0 * rng.random::<f64>() - 1.0,
            2.0 * rng.random::<f64>() - 1.0,
            2.0 * rng.random::<f64>() - 1.0,
        );
        let n = v.norm();
        if n > 1e-3 && n <= 1.0 {
            return v / n;
        }
    }
}

/// Uniform random rotation matrix.
pub fn random_rotation(rng: &mut ChaCha8Rng) -> Matrix3<f64> {
    loop {
        let q = Vector4::new(
            2.0 * rng.random::<f64>() - 1.0,
            2.0 * rng.random::<f64>() - 1.0,
            2.0 * rng.random::<f64>() - 1.0,
            2.0 * rng.random::<f64>() - 1.0,
        );
        let n = q.norm();
        if n > 1e-3 && n <= 1.0 {
            let uq = UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(q / n));
            return uq.to_rotation_matrix().into_inner();
        }
    }
}

/// Rotation about a world axis by `angle` rad.
pub fn rot_axis(axis: Vector3<f64>, angle: f64) -> Matrix3<f64> {
    Rotation3::from_scaled_axis(axis.normalize() * angle).into_inner()
}

/// Samples of a particle rolling in a straight line at constant speed:
/// from `start_m` by `travel_m` along the unit direction `dir`, rolling
/// about the horizontal axis ⟂ dir with `rad_per_m` of rotation per metre
/// travelled (rolling between the bodies: `1/h`), spin `spin_rad_per_m`
/// about z, `n_steps` equal steps; depth `dz2_of_s(s)` at travelled
/// distance s.
#[allow(clippy::too_many_arguments)]
pub fn rolling_track(
    particle: usize,
    start_m: [f64; 2],
    dir: [f64; 2],
    travel_m: f64,
    n_steps: usize,
    rot0: Matrix3<f64>,
    rad_per_m: f64,
    spin_rad_per_m: f64,
    t0_s: f64,
    dz2_of_s: &dyn Fn(f64) -> f64,
) -> Vec<TrackSample> {
    let d = Vector3::new(dir[0], dir[1], 0.0).normalize();
    // Rolling forward along d: rotation axis e_z × d … sign irrelevant here.
    let axis = Vector3::new(-d.y, d.x, 0.0);
    let omega = axis * rad_per_m + Vector3::z() * spin_rad_per_m; // per metre
    (0..=n_steps)
        .map(|i| {
            let s = travel_m * i as f64 / n_steps as f64;
            let r = Rotation3::from_scaled_axis(omega * s).into_inner() * rot0;
            TrackSample {
                t_s: t0_s + s,
                particle,
                centre_world_m: [start_m[0] + s * d.x, start_m[1] + s * d.y],
                rot_body_to_world: r,
                dz2_m: dz2_of_s(s),
            }
        })
        .collect()
}

/// A test-1-like synthetic track set: `n_particles` rock hulls (one shape,
/// random orientations) making `n_passes` crossings each of the specimen
/// along +y (from y = −12 mm to +12 mm) at random x, rolling (1/h with
/// h ≈ 2 mm) and spinning slowly, loaded with a depth drawn in
/// [`dz_min_m`, `dz_max_m`] that drifts along the pass, sampled every
/// `sample_step_m` of travel. Unloaded samples (depth 0) between passes.
pub fn synthetic_passes(
    seed: u64,
    n_particles: usize,
    n_passes: usize,
    sample_step_m: f64,
    dz_min_m: f64,
    dz_max_m: f64,
) -> Vec<TrackSample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    let travel = 24e-3;
    let n_steps = (travel / sample_step_m).ceil() as usize;
    for k in 0..n_particles {
        let mut t0 = 0.0;
        for _ in 0..n_passes {
            let x = -14e-3 + 28e-3 * rng.random::<f64>();
            let rot0 = random_rotation(&mut rng);
            let a = dz_min_m + (dz_max_m - dz_min_m) * rng.random::<f64>();
            let b = dz_min_m + (dz_max_m - dz_min_m) * rng.random::<f64>();
            let dir_x = 0.05 * (2.0 * rng.random::<f64>() - 1.0);
            let spin = 20.0 * (2.0 * rng.random::<f64>() - 1.0);
            let mut pass = rolling_track(
                k,
                [x, -12e-3],
                [dir_x, 1.0],
                travel,
                n_steps,
                rot0,
                1.0 / 2.0e-3,
                spin,
                t0,
                &|s| a + (b - a) * s / travel,
            );
            // Unloaded at both ends of the pass (the particle enters and leaves).
            pass.first_mut().unwrap().dz2_m = 0.0;
            pass.last_mut().unwrap().dz2_m = 0.0;
            t0 = pass.last().unwrap().t_s + 1.0;
            out.extend(pass);
        }
    }
    out
}
