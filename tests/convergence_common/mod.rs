//! Shared scaffolding of the event-scheme convergence tests
//! (`dynamics_event_steps`, `dynamics_sample`): the analytic ellipsoid, the
//! series differences, and the study "`in_step` against a tight `exact`
//! reference as rtol tightens".
#![allow(dead_code)]

use tribo::curves::{analytic, CurveLibrary};
use tribo::dynamics::{EventSteps, SimResult};

/// The analytic ellipsoid library (semi-axes 1.06, 1.6, 2.45 mm).
pub fn ellipsoid() -> CurveLibrary {
    analytic::ellipsoid_library(1.06e-3, 1.6e-3, 2.45e-3, &analytic::default_force_grid_n())
        .unwrap()
}

/// max |a_i − b_i| of two series of one length.
pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// The mean of a series.
pub fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// One tolerance of a [`Study`]: the `in_step` run and its distance to
/// the reference.
pub struct Point {
    pub rtol: f64,
    pub run: SimResult,
    /// max |Δh0(t)| against the reference, m.
    pub max_dh0_m: f64,
    /// max |ΔF_N(t)| against the reference, N.
    pub max_dfn_n: f64,
    /// |Δ mean F_N| against the reference, N.
    pub d_mean_fn_n: f64,
}

/// `in_step` runs at several tolerances against an `exact` reference at
/// rtol 1e-9 (the same output grid).
pub struct Study {
    pub reference: SimResult,
    pub points: Vec<Point>,
}

impl Study {
    /// Runs the reference `run(1e-9, Exact)` and `run(rtol, InStep)` for
    /// each of `rtols`.
    pub fn new(run: impl Fn(f64, EventSteps) -> SimResult, rtols: &[f64]) -> Self {
        let reference = run(1e-9, EventSteps::Exact);
        let tr = &reference.timeseries;
        let points = rtols
            .iter()
            .map(|&rtol| {
                let r = run(rtol, EventSteps::InStep);
                let ts = &r.timeseries;
                Point {
                    rtol,
                    max_dh0_m: max_abs_diff(&ts.h0_m, &tr.h0_m),
                    max_dfn_n: max_abs_diff(&ts.fn_n, &tr.fn_n),
                    d_mean_fn_n: (mean(&ts.fn_n) - mean(&tr.fn_n)).abs(),
                    run: r,
                }
            })
            .collect();
        Study { reference, points }
    }

    /// max |Δh0| per tolerance, m.
    pub fn dh0_m(&self) -> Vec<f64> {
        self.points.iter().map(|p| p.max_dh0_m).collect()
    }

    /// Asserts pointwise convergence of h0(t) to the reference: at least a
    /// factor 2 per decade of rtol (the tolerances a decade apart), and
    /// below `last_max_m` at the tightest.
    pub fn assert_converges(&self, last_max_m: f64) {
        let errs = self.dh0_m();
        for w in errs.windows(2) {
            assert!(w[1] < 0.5 * w[0], "max |Δh0| per rtol: {errs:?}");
        }
        let last = *errs.last().expect("tolerances");
        assert!(last < last_max_m, "max |Δh0| per rtol: {errs:?}");
    }
}
