//! Many particles: the similarity scaling of docs/validation/scaling.md
//! (grain scale s ∝ n_p^{-1/2} at a fixed covered area gives gaps ∝ s), the
//! machine scaling (the machine L times larger in plan with the grain kept
//! gives test 1's gap) and the bookkeeping of the particles at the
//! footprint.

use tribo::curves::eval::CurveTable;
use tribo::curves::{analytic, CurveLibrary};
use tribo::dynamics::{simulate_mixture, ParticleKind, SimConfig};
use tribo::particle::size::SizeDistribution;

fn ellipsoid() -> CurveLibrary {
    analytic::ellipsoid_library(1.06e-3, 1.6e-3, 2.45e-3, &analytic::default_force_grid_n())
        .unwrap()
}

/// Test 1's operating point with n_p grains of scale s (±0.1 %), 0.15 m of
/// travel, the first 0.05 m excluded; returns (mean h0 / s, mean F_N / F_g,
/// mean particles at the footprint, mean particles evaluated per rhs).
fn run(table: &CurveTable, n: usize, s: f64) -> (f64, f64, f64, f64) {
    let cfg = SimConfig {
        n_particles: n,
        h0_initial_m: 3.9e-3 * s,
        ..Default::default()
    };
    run_config(table, cfg, s, 0.15, 0.05)
}

/// `cfg` with grains of scale s (±0.1 %), `travel` m of travel, the first
/// `settle` m excluded; returns what [`run`] returns.
fn run_config(
    table: &CurveTable,
    cfg: SimConfig,
    s: f64,
    travel: f64,
    settle: f64,
) -> (f64, f64, f64, f64) {
    let n = cfg.n_particles;
    let d_ref = 1e-3;
    let kind = ParticleKind {
        name: "grain".into(),
        table,
        size: SizeDistribution::Table {
            sizes_m: vec![0.999 * s * d_ref, 1.001 * s * d_ref],
            cumulative: vec![0.0, 1.0],
        },
        reference_size_m: d_ref,
        fraction: 1.0,
    };
    let mut cfg = SimConfig {
        travel_m: travel,
        settle_travel_m: settle,
        ..cfg
    };
    cfg.effects.particle_histories = false;
    let r = simulate_mixture(&cfg, &[kind], &[]).unwrap();
    let ts = &r.timeseries;
    let i0 = r.stats_start_index;
    let m = (ts.h0_m.len() - i0) as f64;
    let h0 = ts.h0_m[i0..].iter().sum::<f64>() / m;
    let f = ts.fn_n[i0..].iter().sum::<f64>() / m;
    let c = &r.counters;
    let n_fp = c.footprint_particle_steps as f64 / c.steps_accepted as f64;
    let n_eval = c.particle_force_evaluations as f64 / c.rhs_evaluations as f64;
    assert!(n_fp <= n as f64 && n_fp > 0.0);
    (h0 / s, f / cfg.f_g_n, n_fp, n_eval)
}

/// The dead weight is carried in both runs (mean F_N / F_g within 2 % over
/// the window), and nine times the grains put about nine times as many at
/// the footprint.
fn carried_with_nine_times_the_footprint(f1: f64, f9: f64, fp1: f64, fp9: f64) {
    assert!(
        (f1 - 1.0).abs() < 0.02 && (f9 - 1.0).abs() < 0.02,
        "{f1} {f9}"
    );
    assert!(
        (fp9 / fp1 / 9.0 - 1.0).abs() < 0.25,
        "{fp1:.1} vs {fp9:.1} at the footprint"
    );
}

#[test]
fn similarity_scaled_grains_give_gaps_proportional_to_the_grain_size() {
    let lib = ellipsoid();
    let table = CurveTable::new(&lib, "analytic ellipsoid").unwrap();
    // Covered area n·s² fixed: 30 grains at s = 1 against 270 at s = 1/3.
    let (h1, f1, fp1, ev1) = run(&table, 30, 1.0);
    let (h9, f9, fp9, ev9) = run(&table, 270, 1.0 / 3.0);
    // The gap in grain units agrees within the statistical scatter of a
    // short run (mean h0 over 1 s; scatter of one run ≈ 3 %).
    assert!(
        (h9 / h1 - 1.0).abs() < 0.05,
        "h0/s: {h1:.4e} (30 grains) vs {h9:.4e} (270 grains)"
    );
    carried_with_nine_times_the_footprint(f1, f9, fp1, fp9);
    // Only part of them is evaluated per rhs (the carried ones far below the
    // gap sleep), and never more than are at the footprint.
    assert!(
        ev1 < fp1 && ev9 < fp9,
        "evaluated {ev1:.1}/{fp1:.1}, {ev9:.1}/{fp9:.1}"
    );
}

#[test]
fn machine_scaled_in_plan_keeps_test_1_gap_and_load() {
    let lib = ellipsoid();
    let table = CurveTable::new(&lib, "analytic ellipsoid").unwrap();
    // The same grains on a machine 3 times larger in plan: 9 times the
    // grains, F_g and specimen mass, the same grains per footprint area.
    let base = SimConfig::default();
    let big = base.scaled_in_plan(3.0);
    assert_eq!((big.n_particles, big.f_g_n), (270, 2700.0));
    // A sector pass is 0.0295·L m of travel: the window starts after two
    // passes of the larger machine, when the grains no longer keep the
    // orientations drawn to fit under the initial gap.
    let (h1, f1, fp1, _) = run_config(&table, base, 1.0, 0.45, 0.2);
    let (h9, f9, fp9, ev9) = run_config(&table, big, 1.0, 0.45, 0.2);
    // The gap is test 1's (not scaled: the grain is the same), within a
    // few per cent (docs/validation/scaling.md, "Machine scaling").
    assert!(
        (h9 / h1 - 1.0).abs() < 0.05,
        "h0: {h1:.4e} m (test 1) vs {h9:.4e} m (machine × 3)"
    );
    carried_with_nine_times_the_footprint(f1, f9, fp1, fp9);
    assert!(ev9 < fp9, "evaluated {ev9:.1}/{fp9:.1}");
}
