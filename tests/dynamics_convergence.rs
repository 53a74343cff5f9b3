//! Convergence of the dynamics integrator under its tolerance (SPEC §2.2):
//! trajectories converge pointwise over a short horizon (before the
//! chaotic divergence of the many-particle system), and the statistics of
//! long runs pooled over seeds agree between the two tightest tolerances.

use tribo::curves::{analytic, eval::CurveTable, CurveLibrary};
use tribo::dynamics::{output, simulate, simulate_with, InitialParticle, SimConfig};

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

/// Pooled statistics over 6 seeds of test 1 (0.5 m travel) at three
/// tolerances; a statistic passes when it changes by < 1 % between the two
/// tightest tolerances or by less than 3 standard errors of its seed-to-seed
/// scatter (the system is chaotic: trajectories of different tolerances
/// decorrelate, only their statistics can agree).
/// Slow (~30 s release): `cargo test --release --test dynamics_convergence -- --ignored --nocapture`
#[test]
#[ignore]
fn pooled_statistics_converge_under_the_tolerance() {
    let lib = ellipsoid();
    let t = CurveTable::new(&lib, "analytic").unwrap();
    let seeds: Vec<u64> = (1..=6).collect();
    let names = [
        "F_N mean",
        "F_N std",
        "F_N p99",
        "h0 mean",
        "h0 std",
        "h0 p99",
        "dh0/dt std",
    ];
    let mut pooled = Vec::new();
    let mut se = Vec::new();
    for rtol in [1e-4, 1e-5, 1e-6] {
        let (mut fnv, mut h0, mut hd) = (Vec::new(), Vec::new(), Vec::new());
        let mut per_seed: Vec<[f64; 7]> = Vec::new();
        let mut wall = 0.0;
        let mut mom: f64 = 0.0;
        for &seed in &seeds {
            let r = run(&t, rtol, 0.5, seed);
            wall += r.wall_time_s;
            mom = mom.max(r.momentum.relative_error);
            let ts = &r.timeseries;
            let (a, b, c) = (
                output::stats(&ts.fn_n),
                output::stats(&ts.h0_m),
                output::stats(&ts.h0dot_m_per_s),
            );
            per_seed.push([a.mean, a.std, a.p99, b.mean, b.std, b.p99, c.std]);
            fnv.extend_from_slice(&ts.fn_n);
            h0.extend_from_slice(&ts.h0_m);
            hd.extend_from_slice(&ts.h0dot_m_per_s);
        }
        let (sf, sh, sd) = (output::stats(&fnv), output::stats(&h0), output::stats(&hd));
        let row = [sf.mean, sf.std, sf.p99, sh.mean, sh.std, sh.p99, sd.std];
        let n = seeds.len() as f64;
        let err: Vec<f64> = (0..7)
            .map(|i| {
                let m = per_seed.iter().map(|s| s[i]).sum::<f64>() / n;
                (per_seed.iter().map(|s| (s[i] - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
                    / n.sqrt()
            })
            .collect();
        println!(
            "rtol {rtol:e}: wall {wall:.2} s for {} seeds, momentum error ≤ {mom:.1e}",
            seeds.len()
        );
        for i in 0..7 {
            println!(
                "    {:>12}: {:.6e} ± {:.1e} (standard error over seeds)",
                names[i], row[i], err[i]
            );
        }
        assert!(mom < 1e-4);
        pooled.push(row);
        se.push(err);
    }
    for i in 0..7 {
        let (x, y) = (pooled[1][i], pooled[2][i]);
        let rel = (x / y - 1.0).abs();
        let allowed = (3.0 * (se[1][i].powi(2) + se[2][i].powi(2)).sqrt()).max(0.01 * y.abs());
        println!(
            "{:>12}: change {:.3} % between rtol 1e-5 and 1e-6",
            names[i],
            100.0 * rel
        );
        assert!(
            (x - y).abs() <= allowed,
            "{}: {x} vs {y} (allowed {allowed})",
            names[i]
        );
    }
}
