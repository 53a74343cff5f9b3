//! Helpers shared by the backend cross-validation and accuracy-ladder
//! tests: the smooth curve fit that FE-NOTES recommends for comparing
//! curves (raw values jump when a ring of nodes enters contact).

use nalgebra::{DMatrix, DVector};
use tribo::fe::job::StepRecord;

/// Least-squares cubic in ln F vs ln d through the steps with F, d > 0.
/// Returns F(d), N (d in m). Panics with fewer than 5 usable steps.
#[allow(dead_code)]
pub fn loglog_cubic_fit(steps: &[StepRecord]) -> impl Fn(f64) -> f64 {
    let pts: Vec<(f64, f64)> = steps
        .iter()
        .filter(|s| s.force_n > 0.0 && s.depth_m > 0.0)
        .map(|s| (s.depth_m.ln(), s.force_n.ln()))
        .collect();
    assert!(pts.len() >= 5, "too few steps to fit: {}", pts.len());
    let (x0, x1) = pts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.0), b.max(p.0))
        });
    let (c, h) = (0.5 * (x0 + x1), 0.5 * (x1 - x0));
    let a = DMatrix::from_fn(pts.len(), 4, |i, k| ((pts[i].0 - c) / h).powi(k as i32));
    let b = DVector::from_iterator(pts.len(), pts.iter().map(|p| p.1));
    let coef = a.svd(true, true).solve(&b, 1e-12).expect("least squares");
    move |d: f64| {
        let t = (d.ln() - c) / h;
        (coef[0] + t * (coef[1] + t * (coef[2] + t * coef[3]))).exp()
    }
}

/// Vertical displacement (m) of an elastic half-space on the axis of a
/// point load `force_n`, at depth `z_m` (Boussinesq):
/// `u_z = F(1+ν)(3−2ν) / (2πE z)`.
#[allow(dead_code)]
pub fn boussinesq_axis_displacement_m(force_n: f64, e_pa: f64, nu: f64, z_m: f64) -> f64 {
    force_n * (1.0 + nu) * (3.0 - 2.0 * nu) / (2.0 * std::f64::consts::PI * e_pa * z_m)
}

/// Hertz's force for a block of depth `depth_m` with a fixed base: the
/// half-space would move by `u_T` (Boussinesq, [`boussinesq_axis_displacement_m`])
/// at the base depth, which the fixed base suppresses, so the block
/// indented by d carries the half-space force at d + u_T(F):
/// `F = F_Hertz(d + u_T(F))`, solved by fixed-point iteration. N.
#[allow(dead_code)]
pub fn hertz_force_fixed_base_n(
    e_pa: f64,
    nu: f64,
    radius_m: f64,
    depth_m: f64,
    block_depth_m: f64,
) -> f64 {
    let mut f = tribo::fe::sphere::hertz_force_eq(e_pa, nu, radius_m, depth_m);
    for _ in 0..50 {
        let u = boussinesq_axis_displacement_m(f, e_pa, nu, block_depth_m);
        f = tribo::fe::sphere::hertz_force_eq(e_pa, nu, radius_m, depth_m + u);
    }
    f
}
