//! Helpers shared by the backend cross-validation and accuracy-ladder
//! tests: the smooth curve fit that FE-NOTES recommends for comparing
//! curves (raw values jump when a ring of nodes enters contact).

use nalgebra::{DMatrix, DVector};
use tribo::fe::job::StepRecord;

/// Least-squares cubic in ln F vs ln d through the steps with F, d > 0.
/// Returns F(d), N (d in m). Panics with fewer than 5 usable steps.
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
