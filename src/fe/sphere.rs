//! Analytic reference indenters and references for the FE backends
//! (docs/model.md §1.2): the rigid sphere's height field with Hertz's elastic and
//! Tabor's fully plastic limits, the sharp cone with Sneddon's elastic
//! limit, and a flat square punch.

use crate::fe::job::HeightField;

/// Height of a rigid sphere's lower surface above its lowest point at
/// horizontal distance `rho_m` from it: `R − √(R² − ρ²)`, m;
/// [`HeightField::MISS_M`] at and beyond the equator (a vertical ray misses
/// the lower hemisphere there).
pub fn sphere_height_m(radius_m: f64, rho_m: f64) -> f64 {
    let r2 = radius_m * radius_m - rho_m * rho_m;
    if r2 <= 0.0 {
        HeightField::MISS_M
    } else {
        radius_m - r2.sqrt()
    }
}

/// Samples the rigid sphere's lower surface ([`sphere_height_m`]) on an
/// `n × n` grid over `[-half_width_m, half_width_m]²`, lowest point at the
/// origin (`n` ≥ 2).
pub fn sphere_height_field(radius_m: f64, half_width_m: f64, n: usize) -> HeightField {
    grid_field(half_width_m, n, |x, y| {
        sphere_height_m(radius_m, (x * x + y * y).sqrt())
    })
}

/// Samples a rigid sharp cone H = `slope`·ρ (tip at the origin, half-angle
/// atan(1/`slope`)) on an `n × n` grid over `[-half_width_m, half_width_m]²`.
/// With the tip on a grid node (odd `n`) the P1 interpolant is exact at the tip.
pub fn cone_height_field(slope: f64, half_width_m: f64, n: usize) -> HeightField {
    grid_field(half_width_m, n, |x, y| slope * (x * x + y * y).sqrt())
}

/// Sneddon's force of a rigid cone H = `slope`·ρ pressed `depth_m` into an
/// elastic half-space: F = 2·E*·d²/(π·slope), N (E* = E/(1 − ν²)).
pub fn sneddon_cone_force_n(e_pa: f64, nu: f64, slope: f64, depth_m: f64) -> f64 {
    2.0 * contact_modulus_pa(e_pa, nu) * depth_m * depth_m / (std::f64::consts::PI * slope)
}

/// A rigid flat square punch of half-side `half_side_m` with vertical
/// walls: height 0 on `|x|, |y| ≤ half_side_m`, [`HeightField::MISS_M`]
/// outside, sampled on an `n × n` grid over `[-field_half_width_m,
/// field_half_width_m]²`. With the bilinear (or P1) interpolation of the
/// decks the wall is one grid cell wide.
pub fn flat_punch_height_field(half_side_m: f64, field_half_width_m: f64, n: usize) -> HeightField {
    let tol = 1e-9 * field_half_width_m;
    grid_field(field_half_width_m, n, |x, y| {
        if x.abs() <= half_side_m + tol && y.abs() <= half_side_m + tol {
            0.0
        } else {
            HeightField::MISS_M
        }
    })
}

fn grid_field(half_width_m: f64, n: usize, f: impl Fn(f64, f64) -> f64) -> HeightField {
    let n = n.max(2);
    let d = 2.0 * half_width_m / (n - 1) as f64;
    let mut height_m = Vec::with_capacity(n * n);
    for iy in 0..n {
        for ix in 0..n {
            let x = -half_width_m + ix as f64 * d;
            let y = -half_width_m + iy as f64 * d;
            height_m.push(f(x, y));
        }
    }
    HeightField::centred_square(half_width_m, n, height_m)
}

/// Plane-strain modulus `E* = E/(1 − ν²)` of an elastic block against a
/// rigid indenter, Pa.
pub fn contact_modulus_pa(e_pa: f64, nu: f64) -> f64 {
    e_pa / (1.0 - nu * nu)
}

/// Hertz's force for a rigid sphere on an elastic half-space (docs/model.md §1.2):
/// `F = 4/3 · E/(1−ν²) · √R · d^{3/2}`, N (eq. `hertz_force_eq`).
pub fn hertz_force_eq(e_pa: f64, nu: f64, radius_m: f64, depth_m: f64) -> f64 {
    4.0 / 3.0 * contact_modulus_pa(e_pa, nu) * radius_m.sqrt() * depth_m.max(0.0).powf(1.5)
}

/// Hertz contact radius `a = √(R·d)`, m.
pub fn hertz_contact_radius_m(radius_m: f64, depth_m: f64) -> f64 {
    (radius_m * depth_m.max(0.0)).sqrt()
}

/// Hertz contact radius at force `force_n`: `a = (3FR/(4E*))^{1/3}`, m.
pub fn hertz_contact_radius_at_force_m(e_pa: f64, nu: f64, radius_m: f64, force_n: f64) -> f64 {
    (3.0 * force_n.max(0.0) * radius_m / (4.0 * contact_modulus_pa(e_pa, nu))).cbrt()
}

/// Fully plastic (Tabor) mean-pressure ratio `F / (2πRd · σ_y)`: the force
/// over the truncated-sphere contact area `2πRd` and the yield stress
/// (roughly 2.8–3.4 for a perfectly plastic block; docs/model.md §1.2).
pub fn tabor_pressure_ratio(force_n: f64, radius_m: f64, depth_m: f64, sigma_y_pa: f64) -> f64 {
    force_n / (2.0 * std::f64::consts::PI * radius_m * depth_m * sigma_y_pa)
}

/// Tabor's fully plastic sphere force `F = c·σ_y·2πRd` with constraint
/// factor `c` (≈ 3), N.
pub fn tabor_force_n(c: f64, sigma_y_pa: f64, radius_m: f64, depth_m: f64) -> f64 {
    c * sigma_y_pa * 2.0 * std::f64::consts::PI * radius_m * depth_m
}

/// Smooth value of a force–depth curve at `depth`: least-squares cubic
/// (lower degree with fewer than 4 points) of ln F over ln d through the
/// points with F > 0, evaluated at `depth` (same unit as the curve's
/// depths). `None` outside the sampled depth range (±0.1 %). Raw values
/// at one depth jump when a ring of nodes enters contact; comparing fits
/// is what makes mesh levels comparable (docs/validation/fe-steps.md).
pub fn log_cubic_fit_force(curve: &[(f64, f64)], depth: f64) -> Option<f64> {
    let pts: Vec<(f64, f64)> = curve
        .iter()
        .copied()
        .filter(|p| p.0 > 0.0 && p.1 > 0.0)
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let (d0, d1) = (pts[0].0, pts[pts.len() - 1].0);
    if depth < d0 * 0.999 || depth > d1 * 1.001 {
        return None;
    }
    let x: Vec<f64> = pts.iter().map(|p| p.0.ln()).collect();
    let xm = x.iter().sum::<f64>() / x.len() as f64;
    let n = 4.min(pts.len());
    let mut a = nalgebra::DMatrix::<f64>::zeros(pts.len(), n);
    for (i, &xi) in x.iter().enumerate() {
        for j in 0..n {
            a[(i, j)] = (xi - xm).powi(j as i32);
        }
    }
    let b = nalgebra::DVector::from_iterator(pts.len(), pts.iter().map(|p| p.1.ln()));
    let c = a.svd(true, true).solve(&b, 1e-14).ok()?;
    let t = depth.ln() - xm;
    Some(
        c.iter()
            .enumerate()
            .map(|(j, cj)| cj * t.powi(j as i32))
            .sum::<f64>()
            .exp(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_field_is_zero_at_the_origin_and_parabolic_nearby() {
        let hf = sphere_height_field(1e-3, 2e-4, 41);
        let c = 20 * 41 + 20;
        assert!(hf.height_m[c].abs() < 1e-15, "{}", hf.height_m[c]);
        // ρ = 1e-4 m: R − √(R² − ρ²) = ρ²/(2R) + ρ⁴/(8R³) + O(ρ⁶/R⁵)
        //            = 5e-6 m + 1.25e-8 m + 1.6e-11 m
        let h = sphere_height_m(1e-3, 1e-4);
        assert!((h - (5e-6 + 1.25e-8)).abs() < 1e-10, "{h}");
        assert_eq!(sphere_height_m(1e-3, 1.1e-3), HeightField::MISS_M);
    }

    #[test]
    fn hertz_and_its_radius_are_consistent() {
        // F(d) and a(F) must give back a = √(R d)
        let (e, nu, r, d) = (110e9, 0.3, 1e-3, 1e-5);
        let f = hertz_force_eq(e, nu, r, d);
        let a = hertz_contact_radius_at_force_m(e, nu, r, f);
        assert!((a - hertz_contact_radius_m(r, d)).abs() < 1e-12, "{a}");
        assert!((f - 4.0 / 3.0 * 110e9 / 0.91 * 1e-3f64.sqrt() * 1e-5f64.powf(1.5)).abs() < 1e-9);
    }

    #[test]
    fn log_cubic_fit_reproduces_a_power_law_and_refuses_extrapolation() {
        let curve: Vec<(f64, f64)> = (1..=8)
            .map(|k| {
                let d = 0.02 * k as f64;
                (d, 7.0 * d.powf(1.3))
            })
            .collect();
        let f = log_cubic_fit_force(&curve, 0.05).unwrap();
        assert!((f / (7.0 * 0.05f64.powf(1.3)) - 1.0).abs() < 1e-9, "{f}");
        assert!(log_cubic_fit_force(&curve, 0.01).is_none());
        assert!(log_cubic_fit_force(&curve[..1], 0.02).is_none());
    }

    #[test]
    fn sphere_plan_starts_near_one_newton_and_keeps_the_field_bounded() {
        use crate::fe::levels::{tabor_contact_radius_m, AccuracyLevel, SMALL_FORCE_N};
        let m = crate::fe::job::Material::copper();
        let plan = crate::fe::prepare::sphere_job_plan(1e-3, m, AccuracyLevel::Draft, 5000.0, "t");
        let a = tabor_contact_radius_m(&m, SMALL_FORCE_N);
        // geometric depth of the footprint π a² on a sphere: a²/(2R)
        let want = crate::fe::prepare::FIRST_STEP_PER_SMALL_FORCE_DEPTH * a * a / 2e-3;
        let got = plan.input.control.first_step_m;
        assert!((got / want - 1.0).abs() < 0.25, "{got} vs {want}");
        assert!(plan.heightfield_n <= crate::fe::prepare::MAX_HEIGHTFIELD_POINTS);
        assert_eq!(plan.heightfield_n % 2, 1);
        // the block is sized from the capped contact radius (the sphere's R)
        assert!((plan.input.mesh.half_width_m - 6e-3).abs() < 1e-12);
    }

    #[test]
    fn flat_punch_is_flat_inside_and_missing_outside() {
        let hf = flat_punch_height_field(1e-4, 2e-4, 5);
        assert_eq!(hf.height_m[2 * 5 + 2], 0.0);
        assert_eq!(hf.height_m[2 * 5 + 1], 0.0);
        assert_eq!(hf.height_m[0], HeightField::MISS_M);
    }
}
