//! Banded finite-strain jobs (docs/model.md §1.2). A Lagrangian mesh under a
//! sharp vertex distorts until Newton stalls at a depth of about 8–10
//! element sizes under the tip (measured in docs/validation/fe-route.md),
//! while the curve must also be resolved at 1 N, a depth of about one
//! element size. A job whose depth range is wider runs on a ladder of
//! meshes instead: band k has the element size h_k = h_fine·3^k under the
//! tip and runs from d = 0 to 6·h_k (the last band to the job's depth limit
//! or force target). The bands are joined into one curve: band k alone
//! below 1.5·h_(k+1), a linear blend in depth of bands k and k+1 over
//! [1.5·h_(k+1), 2·h_(k+1)] (the last sixth of band k's range, where band
//! k+1 has at least 1.5 element sizes of depth), band k+1 above.

use crate::fe::backend::{JobInput, JobOutput, JobStatus};
use crate::fe::job::StepRecord;

/// Element size ratio of consecutive bands.
pub const BAND_RATIO: f64 = 3.0;
/// Depth limit of a band that is not the last, in element sizes under the tip.
pub const BAND_DEPTH_PER_H_FINE: f64 = 6.0;
/// Band k+1 enters the blend at this depth, in its element sizes.
pub const BLEND_START_PER_H_FINE: f64 = 1.5;
/// Most bands of one job (a depth range of 6·3³ = 162 element sizes of the
/// finest band).
pub const MAX_BANDS: usize = 4;

/// The band rule as it enters the hash of a banded job (the constants
/// above, which decide the band meshes and the joined curve).
pub const RULE: &str =
    "band ratio 3, band depth 6 h_fine, blend from 1.5 h_fine, at most 4 bands, dips dropped";

/// Number of bands a job of depth limit `depth_max_m` and finest element
/// size `h_fine_m` needs: the smallest K with 6·h_fine·3^(K−1) ≥
/// depth_max, at most [`MAX_BANDS`].
pub fn bands_needed(depth_max_m: f64, h_fine_m: f64) -> usize {
    let mut k = 1;
    while k < MAX_BANDS
        && BAND_DEPTH_PER_H_FINE * h_fine_m * BAND_RATIO.powi(k as i32 - 1) < depth_max_m
    {
        k += 1;
    }
    k
}

/// Element size under the tip of band `k` of `job`, m.
pub fn band_h_fine_m(job: &JobInput, k: usize) -> f64 {
    (job.mesh.h_fine_m * BAND_RATIO.powi(k as i32)).min(job.mesh.h_max_m)
}

/// The single-mesh job of band `k` of the banded `job`: its mesh, first
/// increment and depth limit scaled to the band (the last band keeps the
/// job's depth limit), one band itself.
pub fn band_input(job: &JobInput, k: usize) -> JobInput {
    let n = job.control.mesh_bands.max(1);
    let mut b = job.clone();
    let scale = band_h_fine_m(job, k) / job.mesh.h_fine_m;
    b.mesh.h_fine_m *= scale;
    b.control.first_step_m *= scale;
    if k + 1 < n {
        b.control.depth_max_m = job
            .control
            .depth_max_m
            .min(BAND_DEPTH_PER_H_FINE * b.mesh.h_fine_m);
    }
    if let Some(hp) = &mut b.hull_planes {
        hp.smoothing_m *= scale;
    }
    b.control.mesh_bands = 0;
    b.label = format!("{} band {k}/{n}", job.label);
    b
}

/// Linear interpolation of (force, area) of `steps` (increasing depth,
/// starting from d = 0 with F = 0) at depth `d`; `None` beyond the last step.
fn at_depth(steps: &[StepRecord], d: f64) -> Option<(f64, f64)> {
    let mut prev = (0.0, 0.0, 0.0);
    for s in steps {
        if s.depth_m >= d {
            let t = if s.depth_m > prev.0 {
                (d - prev.0) / (s.depth_m - prev.0)
            } else {
                1.0
            };
            return Some((
                prev.1 + t * (s.force_n - prev.1),
                prev.2 + t * (s.area_m2 - prev.2),
            ));
        }
        prev = (s.depth_m, s.force_n, s.area_m2);
    }
    None
}

/// Joins the steps of consecutive bands (`bands[k]` = (h_k in m, steps of
/// band k)) into one curve, as the module docs say. A band that ends before
/// the blend window is complete ends the joined curve there. Points whose
/// force does not exceed every earlier one are dropped (the coarsest bands
/// carry a few elements across the contact and can dip by some per cent;
/// the library's monotone filter would drop them as well).
pub fn join_bands_steps(bands: &[(f64, Vec<StepRecord>)]) -> Vec<StepRecord> {
    let Some((_, first)) = bands.first() else {
        return Vec::new();
    };
    let mut out: Vec<StepRecord> = first.clone();
    for w in bands.windows(2) {
        let (lo, hi) = (&w[0].1, &w[1]);
        let (a, b) = (
            BLEND_START_PER_H_FINE * hi.0,
            BAND_DEPTH_PER_H_FINE / BAND_RATIO * hi.0,
        );
        let lo_end = lo.last().map_or(0.0, |s| s.depth_m);
        if lo_end < b * (1.0 - 1e-9) {
            break; // the coarser band starts only where the finer one is complete
        }
        out.retain(|s| s.depth_m < a);
        for s in &hi.1 {
            if s.depth_m < a {
                continue;
            }
            let mut s = *s;
            if s.depth_m <= b {
                if let Some((f_lo, area_lo)) = at_depth(lo, s.depth_m) {
                    let t = ((s.depth_m - a) / (b - a)).clamp(0.0, 1.0);
                    s.force_n = (1.0 - t) * f_lo + t * s.force_n;
                    s.area_m2 = (1.0 - t) * area_lo + t * s.area_m2;
                }
            }
            out.push(s);
        }
    }
    let mut f_max = f64::NEG_INFINITY;
    out.retain(|s| {
        let keep = s.force_n > f_max;
        f_max = f_max.max(s.force_n);
        keep
    });
    out
}

/// One output of the banded job from its bands' outputs (finest first):
/// the joined steps, the status of the last band that was needed (a failed
/// band fails the job, naming it), summed solver times, the finest band's
/// DOF count, and every band's timings.
pub fn join_bands(h_fine_m: &[f64], outputs: Vec<JobOutput>) -> JobOutput {
    let mut used = Vec::new();
    let mut status = JobStatus::Failed {
        reason: "banded job without bands".into(),
    };
    for (k, o) in outputs.iter().enumerate() {
        used.push((h_fine_m[k], o.steps.clone()));
        status = match &o.status {
            JobStatus::Failed { reason } => JobStatus::Failed {
                reason: format!(
                    "band {k} of {} (h_fine {:.3e} m): {reason}",
                    outputs.len(),
                    h_fine_m[k]
                ),
            },
            s => s.clone(),
        };
        let reached_target = matches!(
            o.status,
            JobStatus::Completed {
                reason: crate::fe::backend::StopReason::ForceTarget
            }
        );
        if matches!(o.status, JobStatus::Failed { .. }) || reached_target {
            break;
        }
    }
    let timings: Vec<serde_json::Value> = outputs.iter().map(|o| o.timings.clone()).collect();
    JobOutput {
        steps: join_bands_steps(&used),
        status,
        dofs: outputs.first().map_or(0, |o| o.dofs),
        solver_wall_s: outputs.iter().map(|o| o.solver_wall_s).sum(),
        solver_cpu_s: outputs.iter().map(|o| o.solver_cpu_s).sum(),
        timings: serde_json::json!({ "bands": timings }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn steps(ds: &[f64], f: impl Fn(f64) -> f64) -> Vec<StepRecord> {
        ds.iter()
            .map(|&d| StepRecord {
                depth_m: d,
                force_n: f(d),
                area_m2: d * d,
                newton_its: 1,
                cutbacks: 0,
            })
            .collect()
    }

    #[test]
    fn the_hashed_rule_states_the_constants() {
        let want = format!(
            "band ratio {BAND_RATIO}, band depth {BAND_DEPTH_PER_H_FINE} h_fine, blend from \
             {BLEND_START_PER_H_FINE} h_fine, at most {MAX_BANDS} bands, dips dropped"
        );
        assert_eq!(RULE, want);
    }

    #[test]
    fn band_count_covers_the_depth_range() {
        assert_eq!(bands_needed(5e-5, 1e-5), 1);
        assert_eq!(bands_needed(6e-5, 1e-5), 1);
        assert_eq!(bands_needed(1.7e-4, 1e-5), 2);
        assert_eq!(bands_needed(1.9e-4, 1e-5), 3);
        assert_eq!(bands_needed(1.0, 1e-5), MAX_BANDS);
    }

    #[test]
    fn joined_curve_is_each_band_outside_the_blend_and_a_blend_inside() {
        let h0 = 1e-5;
        let h1 = BAND_RATIO * h0;
        let fine: Vec<f64> = (1..=60).map(|i| i as f64 * 1e-6).collect();
        let coarse: Vec<f64> = (1..=30).map(|i| i as f64 * 1e-5).collect();
        let lo = steps(&fine, |d| 1e10 * d * d);
        let hi = steps(&coarse, |d| 1.1e10 * d * d);
        let j = join_bands_steps(&[(h0, lo), (h1, hi)]);
        let (a, b) = (1.5 * h1, 2.0 * h1);
        for s in &j {
            let (f_lo, f_hi) = (1e10 * s.depth_m.powi(2), 1.1e10 * s.depth_m.powi(2));
            let want = if s.depth_m < a {
                f_lo
            } else if s.depth_m > b {
                f_hi
            } else {
                let t = (s.depth_m - a) / (b - a);
                (1.0 - t) * f_lo + t * f_hi
            };
            assert!((s.force_n - want).abs() <= 1e-9 * want, "{s:?} vs {want}");
        }
        assert!(j.windows(2).all(|w| w[1].depth_m > w[0].depth_m));
        assert!(j.windows(2).all(|w| w[1].force_n > w[0].force_n));
        assert!((j.last().unwrap().depth_m - 3e-4).abs() < 1e-15);
    }

    #[test]
    fn a_dip_of_a_coarse_band_is_dropped() {
        let h0 = 1e-5;
        let lo = steps(
            &(1..=60).map(|i| i as f64 * 1e-6).collect::<Vec<_>>(),
            |d| 1e10 * d * d,
        );
        let mut hi = steps(&[3e-5, 6e-5, 9e-5, 1.2e-4, 1.5e-4], |d| 1e10 * d * d);
        hi[3].force_n = 0.9 * hi[2].force_n;
        let j = join_bands_steps(&[(h0, lo), (3.0 * h0, hi)]);
        assert!(j.windows(2).all(|w| w[1].force_n > w[0].force_n));
        assert!(!j.iter().any(|s| (s.depth_m - 1.2e-4).abs() < 1e-12));
        assert!((j.last().unwrap().depth_m - 1.5e-4).abs() < 1e-12);
    }

    #[test]
    fn a_finer_band_that_ends_early_ends_the_curve() {
        let h0 = 1e-5;
        let lo = steps(&[1e-5, 2e-5], |d| d);
        let hi = steps(&[3e-5, 6e-5, 9e-5], |d| d);
        let j = join_bands_steps(&[(h0, lo.clone()), (3.0 * h0, hi)]);
        assert_eq!(j, lo);
    }
}
