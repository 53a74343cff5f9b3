//! Convergence of the dynamics integrator under its tolerance (SPEC §2.2):
//! trajectories converge pointwise over a short horizon (before the
//! chaotic divergence of the many-particle system), and the statistics of
//! long runs pooled over seeds agree between the two tightest tolerances.

use tribo::curves::{analytic, eval::CurveTable, CurveLibrary};
use tribo::dynamics::{output, simulate, SimConfig};

fn ellipsoid() -> CurveLibrary {
    analytic::ellipsoid_library(1.06e-3, 1.6e-3, 2.45e-3, &analytic::default_force_grid_n())
        .unwrap()
}

fn run(t: &CurveTable, rtol: f64, travel: f64, seed: u64) -> tribo::dynamics::SimResult {
    let mut cfg = SimConfig {
        rtol,
        travel_m: travel,
        seed,
        output_dt_s: 1e-4,
        ..Default::default()
    };
    cfg.effects.particle_histories = false;
    simulate(&cfg, t).unwrap()
}

#[test]
fn trajectory_error_decreases_with_the_tolerance() {
    let lib = ellipsoid();
    let t = CurveTable::new(&lib, "analytic").unwrap();
    let travel = 0.012;
    let reference = run(&t, 1e-8, travel, 3);
    let mut errs = Vec::new();
    for rtol in [1e-4, 1e-5, 1e-6] {
        let r = run(&t, rtol, travel, 3);
        assert_eq!(r.timeseries.t_s.len(), reference.timeseries.t_s.len());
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
        println!("rtol {rtol:e}: max |h0 − h0_ref| = {e:.3e} m, max |F_N − F_N,ref| = {ef:.3e} N");
        errs.push(e);
    }
    assert!(errs[1] < 0.5 * errs[0] && errs[2] < 0.5 * errs[1], "{errs:?}");
    assert!(errs[2] < 1e-7, "{errs:?}");
}

/// Pooled statistics over 6 seeds of test 1 (0.5 m travel) at three
/// tolerances. Slow (~1 min): `cargo test --release --test dynamics_convergence -- --ignored --nocapture`
#[test]
#[ignore]
fn pooled_statistics_converge_under_the_tolerance() {
    let lib = ellipsoid();
    let t = CurveTable::new(&lib, "analytic").unwrap();
    let seeds = 1..=6u64;
    let mut table = Vec::new();
    for rtol in [1e-4, 1e-5, 1e-6] {
        let (mut fnv, mut h0, mut hd) = (Vec::new(), Vec::new(), Vec::new());
        let mut wall = 0.0;
        let mut mom: f64 = 0.0;
        for seed in seeds.clone() {
            let r = run(&t, rtol, 0.5, seed);
            wall += r.wall_time_s;
            mom = mom.max(r.momentum.relative_error);
            fnv.extend_from_slice(&r.timeseries.fn_n);
            h0.extend_from_slice(&r.timeseries.h0_m);
            hd.extend_from_slice(&r.timeseries.h0dot_m_per_s);
        }
        let (sf, sh, sd) = (output::stats(&fnv), output::stats(&h0), output::stats(&hd));
        println!(
            "rtol {rtol:e}: F_N mean {:.3} std {:.3} p99 {:.2} | h0 mean {:.5e} std {:.5e} p1 {:.5e} p99 {:.5e} | dh0 mean {:.3e} std {:.5e} | momentum err {mom:.1e} | wall {wall:.2} s",
            sf.mean, sf.std, sf.p99, sh.mean, sh.std, sh.p1, sh.p99, sd.mean, sd.std
        );
        table.push([sf.mean, sf.std, sf.p99, sh.mean, sh.std, sh.p99, sd.std]);
        assert!(mom < 1e-4);
    }
    let (a, b) = (&table[1], &table[2]);
    for (i, (x, y)) in a.iter().zip(b.iter()).enumerate() {
        assert!((x / y - 1.0).abs() < 0.01, "statistic {i}: {x} vs {y}");
    }
}
