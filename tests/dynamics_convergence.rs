//! Convergence of the dynamics integrator under its tolerance (docs/model.md §2.2):
//! trajectories converge pointwise over a short horizon (before the
//! chaotic divergence of the many-particle system), the statistics of
//! test 1 agree between the two tightest tolerances (the big sample is an
//! ignored test, a small one runs always), and the motion type follows the
//! contact test within the switching band at every tolerance.

use nalgebra::Vector3;
use tribo::curves::{analytic, eval::CurveTable, CurveLibrary};
use tribo::dynamics::tribometer::Tribometer;
use tribo::dynamics::{output, simulate, simulate_with, InitialParticle, Method, SimConfig};

fn ellipsoid() -> CurveLibrary {
    analytic::ellipsoid_library(1.06e-3, 1.6e-3, 2.45e-3, &analytic::default_force_grid_n())
        .unwrap()
}

/// Test 1 (docs/model.md §2.5 defaults) with `travel` m of disc travel.
fn run(t: &CurveTable, rtol: f64, travel: f64, seed: u64) -> tribo::dynamics::SimResult {
    let mut cfg = SimConfig {
        rtol,
        travel_m: travel,
        seed,
        ..Default::default()
    };
    cfg.effects.particle_histories = false;
    simulate(&cfg, t).unwrap()
}

#[test]
fn trajectory_error_decreases_with_the_tolerance() {
    // Three ellipsoids under the flat face (no re-entry, no inlet decision
    // within the horizon): the specimen falls on them, they roll and lift
    // it. Pointwise convergence of h0(t) and F_N(t) to a tight reference.
    let lib = ellipsoid();
    let t = CurveTable::new(&lib, "analytic").unwrap();
    let rot = |a: f64, b: f64, g: f64| {
        let m = tribo::dynamics::particles::rot_z(g) * tribo::orient::rotation_star(a, b);
        [
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
        ]
    };
    let init = [
        InitialParticle {
            rho_m: 0.095,
            theta_rad: -0.06,
            rot_body_to_world: rot(0.4, 0.3, 0.1),
        },
        InitialParticle {
            rho_m: 0.100,
            theta_rad: -0.03,
            rot_body_to_world: rot(1.3, -0.6, 2.0),
        },
        InitialParticle {
            rho_m: 0.106,
            theta_rad: -0.045,
            rot_body_to_world: rot(-0.8, 1.1, 4.0),
        },
    ];
    let go = |rtol: f64| {
        let mut cfg = SimConfig {
            n_particles: 3,
            f_g_n: 100.0,
            h0_initial_m: 2.3e-3,
            rtol,
            travel_m: 0.008,
            output_dt_s: 1e-4,
            ..Default::default()
        };
        cfg.effects.initial_overlap_redraw = false;
        cfg.effects.particle_histories = false;
        simulate_with(&cfg, &t, &init).unwrap()
    };
    let reference = go(1e-9);
    assert!(reference.counters.contact_onsets >= 3);
    let mut errs = Vec::new();
    for rtol in [1e-4, 1e-5, 1e-6, 1e-7] {
        let r = go(rtol);
        let e = r
            .timeseries
            .h0_m
            .iter()
            .zip(&reference.timeseries.h0_m)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let ef = r
            .timeseries
            .fn_n
            .iter()
            .zip(&reference.timeseries.fn_n)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        println!(
            "rtol {rtol:e}: max |h0 − h0_ref| = {e:.3e} m, max |F_N − F_N,ref| = {ef:.3e} N, steps {}",
            r.counters.steps_accepted
        );
        errs.push(e);
    }
    for w in errs.windows(2) {
        assert!(w[1] < 0.5 * w[0], "{errs:?}");
    }
    assert!(errs[3] < 1e-8, "{errs:?}");
}

/// The compared statistics of one run.
const NAMES: [&str; 7] = [
    "F_N mean",
    "F_N std",
    "F_N p99",
    "h0 mean",
    "h0 std",
    "h0 p99",
    "dh0/dt std",
];

fn run_statistics(r: &tribo::dynamics::SimResult) -> [f64; 7] {
    let ts = &r.timeseries;
    let (a, b, c) = (
        output::stats(&ts.fn_n),
        output::stats(&ts.h0_m),
        output::stats(&ts.h0dot_m_per_s),
    );
    [a.mean, a.std, a.p99, b.mean, b.std, b.p99, c.std]
}

/// The statistics of test 1 over `seeds` at two tolerances: for each
/// statistic the seed mean at each tolerance, the relative change
/// `mean_b/mean_a − 1`, and the standard error of that change from the
/// scatter of the per-seed (paired) differences. Also the largest
/// momentum-balance error (the wall time of each tolerance is printed).
struct Comparison {
    mean: [[f64; 7]; 2],
    rel_change: [f64; 7],
    rel_se: [f64; 7],
    max_momentum_error: f64,
}

fn compare(t: &CurveTable, rtols: [f64; 2], travel: f64, seeds: &[u64]) -> Comparison {
    let mut per: [Vec<[f64; 7]>; 2] = [Vec::new(), Vec::new()];
    let mut mom: f64 = 0.0;
    let mut wall = [0.0; 2];
    for &seed in seeds {
        for (i, &rtol) in rtols.iter().enumerate() {
            let r = run(t, rtol, travel, seed);
            wall[i] += r.wall_time_s;
            mom = mom.max(r.momentum.relative_error);
            per[i].push(run_statistics(&r));
        }
    }
    let n = seeds.len() as f64;
    let mut c = Comparison {
        mean: [[0.0; 7]; 2],
        rel_change: [0.0; 7],
        rel_se: [0.0; 7],
        max_momentum_error: mom,
    };
    for j in 0..7 {
        for (i, p) in per.iter().enumerate() {
            c.mean[i][j] = p.iter().map(|s| s[j]).sum::<f64>() / n;
        }
        let d: Vec<f64> = (0..seeds.len())
            .map(|s| per[1][s][j] - per[0][s][j])
            .collect();
        let md = d.iter().sum::<f64>() / n;
        let var = d.iter().map(|x| (x - md).powi(2)).sum::<f64>() / (n - 1.0);
        c.rel_change[j] = md / c.mean[0][j];
        c.rel_se[j] = (var / n).sqrt() / c.mean[0][j].abs();
    }
    println!(
        "{} seeds × {travel} m, rtol {:e}: {:.1} s wall, rtol {:e}: {:.1} s wall; momentum error ≤ {mom:.1e}",
        seeds.len(),
        rtols[0],
        wall[0],
        rtols[1],
        wall[1]
    );
    for (j, name) in NAMES.iter().enumerate() {
        println!(
            "{:>11}: {:.6e} → {:.6e}, change {:+.3} % ± {:.3} % (standard error)",
            name,
            c.mean[0][j],
            c.mean[1][j],
            100.0 * c.rel_change[j],
            100.0 * c.rel_se[j]
        );
    }
    c
}

/// Every statistic of `c` changes by less than `rel` (relative).
fn assert_changes_below(c: &Comparison, rel: f64) {
    for (j, name) in NAMES.iter().enumerate() {
        assert!(
            c.rel_change[j].abs() < rel,
            "{name}: {:.6e} vs {:.6e} ({:+.3} %)",
            c.mean[0][j],
            c.mean[1][j],
            100.0 * c.rel_change[j]
        );
    }
}

/// Issue 5's criterion on a sample big enough to decide it: 40 seeds of
/// test 1 (0.5 m travel each) at rtol 1e-5 (the default) and 1e-6. Every
/// statistic (seed means of the per-run F_N mean/std/p99, h0 mean/std/p99,
/// ḣ0 std) changes by < 1 %, and the standard error of each change, from
/// the scatter of the per-seed differences, is < 0.3 % (so that the 1 %
/// bound is more than 3 standard errors from a zero change and the test
/// decides something); momentum balance ≤ 1e-4 in every run. (With the
/// 2 µm switching band 24 seeds gave standard errors up to 0.31 %, F_N
/// p99, hence 40.) Measured: changes ≤ 0.35 % (F_N p99, the others
/// ≤ 0.06 %), standard errors ≤ 0.24 % (F_N p99).
/// Slow (~1 min release): `cargo test --release --test dynamics_convergence -- --ignored --nocapture`
#[test]
#[ignore]
fn pooled_statistics_converge_under_the_tolerance() {
    let lib = ellipsoid();
    let t = CurveTable::new(&lib, "analytic").unwrap();
    let seeds: Vec<u64> = (1..=40).collect();
    let c = compare(&t, [1e-5, 1e-6], 0.5, &seeds);
    assert!(c.max_momentum_error <= 1e-4, "{}", c.max_momentum_error);
    for (name, se) in NAMES.iter().zip(&c.rel_se) {
        assert!(
            *se < 3e-3,
            "{name}: standard error {:.3} % too large to decide",
            100.0 * se
        );
    }
    assert_changes_below(&c, 0.01);
}

/// A small, always-run version of the criterion: 3 seeds of test 1 with
/// 0.1 m travel each at rtol 1e-5 and 1e-6; every statistic changes by
/// < 1 % (seeds 1–3, measured: ≤ 0.15 %, F_N p99), momentum balance
/// ≤ 1e-4. Over 0.1 m this is a pointwise check as much as a statistical
/// one: with the 2 µm band, 7 of 8 groups of 3 seeds change by ≤ 0.15 %,
/// but in seeds 10–12 two rtol-1e-5 trajectories part from the 1e-6 ones
/// (which agree with 1e-7) after ~0.47 s, and seed 11's F_N p99 then
/// differs by 29 % (the group's by 8 %): a different event sequence, not
/// a bias (the 40-seed test above). The band does not make this earlier:
/// over 24 seeds the rtol-1e-5 and 1e-6 trajectories part (|Δh0| > 1 µm)
/// after a median ~0.8 s with either band, 0.6 or 2 µm (0.13–2.1 s). It
/// is why this test keeps seeds 1–3 and the decision rests on the pooled
/// test.
#[test]
fn short_run_statistics_agree_between_tolerances() {
    let lib = ellipsoid();
    let t = CurveTable::new(&lib, "analytic").unwrap();
    let c = compare(&t, [1e-5, 1e-6], 0.1, &[1, 2, 3]);
    assert!(c.max_momentum_error <= 1e-4, "{}", c.max_momentum_error);
    assert_changes_below(&c, 0.01);
}

/// Width of the switching band, m: `SWITCH_BAND_M` in src/dynamics/sim/mod.rs
/// (private; the test below fails on both sides if the two disagree).
const SWITCH_BAND_M: f64 = 2e-6;

/// docs/model.md §2.3: "loaded" and "rolling" never disagree, and the switching
/// band is what the integrator uses. A particle starts rolling as soon as
/// it is loaded (clearance `h_local − h*(0)` < 0) and rolls on, force-free,
/// through a band of B = `SWITCH_BAND_M` of clearance before it is carried
/// again. So at every output time
/// * a carried particle (λ = 0) under the footprint is loaded at most by
///   the step's local error in z2 (≤ rtol·1 mm): its loading force stays
///   below that of its curve at an interference of 0.15 µm (the rule
///   before the band doubled its threshold at every flip; carried
///   particles then reached interferences of 0.1 mm, i.e. carried full
///   loads);
/// * a rolling particle (λ = 1/2) has a clearance ≤ 1.05·B (it is carried
///   again once its clearance exceeds B, the event located to a local
///   error), and some rolling particles reach a clearance > 0.8·B (the
///   band is used: a smaller band fails here, a larger one above).
///
/// Checked over test 1's first 0.06 m, with the settling impact and
/// hundreds of contact flips: ROS2 at a loose and the default tolerance,
/// ROS34PW2 at the tight ones it is for (at 1e-4 and 1e-5 its steps are
/// long enough to miss some releases inside them: a rolling particle
/// then reaches 1.3–1.6·B; docs/validation/scaling.md).
#[test]
fn carried_particles_stay_within_the_switching_band() {
    let band_m = SWITCH_BAND_M;
    let lib = ellipsoid();
    let t = CurveTable::new(&lib, "analytic").unwrap();
    for (method, rtol) in [
        (Method::Ros2, 1e-4),
        (Method::Ros2, 1e-5),
        (Method::Ros34pw2, 1e-6),
        (Method::Ros34pw2, 1e-7),
    ] {
        let cfg = SimConfig {
            rtol,
            travel_m: 0.06,
            history_stride: 1,
            method,
            ..Default::default()
        };
        let tri = Tribometer::new(&cfg);
        let r = simulate(&cfg, &t).unwrap();
        assert!(r.counters.contact_onsets > 100, "{:?}", r.counters);
        let ts = &r.timeseries;
        let (mut hint, mut seg) = (0, 0);
        let (mut carried_loaded, mut worst) = (0, 0.0_f64);
        let (mut rolling_loaded, mut rolling_free) = (0, 0);
        let mut max_rolling_clearance = f64::NEG_INFINITY;
        for s in &r.histories {
            let curve = t.curve_at(&Vector3::from(s.r_body), &mut hint);
            if s.lambda == 0.5 {
                if s.f_load_n > 0.0 {
                    rolling_loaded += 1;
                    continue;
                }
                let i = ts.t_s.partition_point(|&x| x < s.t_s);
                assert_eq!(ts.t_s[i], s.t_s);
                let Some(h) = tri.gap_height_m(ts.h0_m[i], s.x_m, s.y_m) else {
                    continue;
                };
                rolling_free += 1;
                let clearance = h - curve.h0_m();
                max_rolling_clearance = max_rolling_clearance.max(clearance);
                assert!(
                    clearance <= 1.05 * band_m,
                    "{method:?} rtol {rtol:e}: particle {} at t = {} s rolls with clearance {clearance:e} m > B = {band_m:e} m",
                    s.particle,
                    s.t_s
                );
                continue;
            }
            if s.lambda != 0.0 || s.f_load_n <= 0.0 {
                continue;
            }
            carried_loaded += 1;
            let limit = curve.force_load_n(curve.h0_m() - 1.5e-7, &mut seg).force_n;
            worst = worst.max(s.f_load_n / limit);
            assert!(
                s.f_load_n <= limit,
                "rtol {rtol:e}: carried particle {} at t = {} s loaded with {} N (> {limit} N at 0.15 µm)",
                s.particle,
                s.t_s,
                s.f_load_n
            );
        }
        println!(
            "{} rtol {rtol:e}: {rolling_loaded} loaded and {rolling_free} force-free rolling samples \
             (largest clearance {:.3}·B), {carried_loaded} loaded carried samples, \
             worst F_load/F(0.15 µm) = {worst:.3}",
            method.name(),
            max_rolling_clearance / band_m
        );
        assert!(rolling_loaded > 1000);
        assert!(
            max_rolling_clearance > 0.8 * band_m,
            "rtol {rtol:e}: largest clearance of a rolling particle {max_rolling_clearance:e} m \
             is well below the band B = {band_m:e} m"
        );
    }
}
