//! The inlet hold carries load by default (`inlet_hold_load = "edge_gap"`,
//! model choice in `tribo::dynamics`): a specimen whose gap closes below
//! every particle's height comes to rest on the particles held at the inlet
//! edge instead of falling without limit. With `inlet_hold_load = "none"`
//! held particles carry nothing; runs without held particles do not depend
//! on the choice. Analytic ellipsoid library (never FE results).

use nalgebra::Vector3;
use tribo::curves::{analytic, eval::CurveTable};
use tribo::dynamics::{
    simulate, simulate_with, DynamicsError, InitialParticle, InletHoldLoad, SimConfig,
};

fn identity_rows() -> [[f64; 3]; 3] {
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
}

#[test]
fn specimen_rests_on_particles_held_at_the_inlet_edge() {
    // Three ellipsoids standing on their long axis (h*(0) = 2c = 4.9 mm),
    // just upstream of the inlet edge y = −10 mm; the gap at the edge starts
    // 1 µm below their height, so all three are held on arrival, and the
    // specimen (nothing else under it) falls onto them.
    let lib =
        analytic::ellipsoid_library(1.06e-3, 1.6e-3, 2.45e-3, &analytic::default_force_grid_n())
            .unwrap();
    let table = CurveTable::new(&lib, "analytic").unwrap();
    let curve = table.curve_at(&Vector3::z(), &mut 0);
    let h_star0 = curve.h0_m();
    assert!((h_star0 - 4.9e-3).abs() < 1e-9, "h*(0) = {h_star0}");
    let mut cfg = SimConfig {
        n_particles: 3,
        f_g_n: 300.0,
        travel_m: 0.05,
        rtol: 1e-6,
        ..Default::default()
    };
    let rise = cfg.chamfer_width_m * cfg.chamfer_angle_deg.to_radians().tan();
    cfg.h0_initial_m = h_star0 - rise - 1e-6;
    let half_y = 0.5 * cfg.specimen_length_y_m;
    let init: Vec<InitialParticle> = [0.095, 0.1, 0.105]
        .iter()
        .map(|&rho: &f64| InitialParticle {
            rho_m: rho,
            // 0.1 mrad (≈ 80 µs of disc travel) before the inlet edge.
            theta_rad: (-half_y / rho).asin() - 1e-4,
            rot_body_to_world: identity_rows(),
        })
        .collect();
    let r = simulate_with(&cfg, &table, &init).unwrap();
    let c = &r.counters;
    assert_eq!(c.inlet_holds, 3, "{c:?}");
    assert_eq!(c.held_force_share, 1.0, "only held particles carry: {c:?}");
    assert_eq!(c.inlet_releases, 0, "{c:?}");
    assert_eq!(c.footprint_entries, 0, "{c:?}");

    // Bounded below: no particle is pressed beyond F_load = 4·F_g, i.e.
    // h_edge = h0 + rise stays above h*(4·F_g) of the held orientation.
    let (h_at_4fg, extrapolated) = curve.h_star_m(4.0 * cfg.f_g_n);
    assert!(!extrapolated);
    let h0_bound = h_at_4fg - rise;
    let ts = &r.timeseries;
    let h0_min = ts.h0_m.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(
        h0_min >= h0_bound,
        "h0 fell to {h0_min} m, below the bound {h0_bound} m (h*(0) − rise = {} m)",
        h_star0 - rise
    );
    assert!(
        h0_min < cfg.h0_initial_m,
        "the specimen must settle onto the particles"
    );

    // Mean F_N ≈ F_g over the run (time-series mean and quadrature), the
    // momentum balance holds, and the specimen ends at rest.
    let n = ts.fn_n.len() as f64;
    let mean_fn = ts.fn_n.iter().sum::<f64>() / n;
    assert!(
        (mean_fn / cfg.f_g_n - 1.0).abs() < 0.02,
        "mean F_N {mean_fn} N vs F_g {} N",
        cfg.f_g_n
    );
    eprintln!(
        "h0 min {h0_min:e} m (bound {h0_bound:e} m, h*(0) − rise {:e} m), \
         mean F_N / F_g = {}",
        h_star0 - rise,
        mean_fn / cfg.f_g_n
    );
    let q = r.momentum.mean_fn_quadrature_n / cfg.f_g_n;
    assert!((q - 1.0).abs() < 0.02, "quadrature mean F_N / F_g = {q}");
    assert!(r.momentum.relative_error < 1e-6, "{:?}", r.momentum);

    // After the first 20 % of the run: all three held particles are loaded,
    // F_N is within 5 % of F_g and the gap velocity is small.
    let i_late = ts.t_s.len() / 5;
    for i in i_late..ts.t_s.len() {
        assert_eq!(ts.n_loaded[i], 3, "t = {}", ts.t_s[i]);
        assert!(
            (ts.fn_n[i] / cfg.f_g_n - 1.0).abs() < 0.05,
            "t = {}: F_N = {}",
            ts.t_s[i],
            ts.fn_n[i]
        );
    }
    // Held particles: at the inlet edge, λ = 1, F_k = q·F_load with the
    // gap h_edge, Δz2 that of F_load.
    let last_t = r.histories.last().expect("histories").t_s;
    let i_last = ts.t_s.iter().position(|&t| t == last_t).unwrap();
    assert!(i_last >= i_late);
    let h_edge_last = ts.h0_m[i_last] + rise;
    let mut seen = 0;
    for s in r.histories.iter().filter(|s| s.t_s == last_t) {
        seen += 1;
        assert_eq!(s.lambda, 1.0);
        assert!((s.y_m + half_y).abs() < 1e-12, "y = {}", s.y_m);
        let f = curve.force_load_n(h_edge_last, &mut 0).force_n;
        assert!((s.f_load_n / f - 1.0).abs() < 1e-9, "{} vs {f}", s.f_load_n);
        assert!(s.f_n > 0.0 && s.f_n <= s.f_load_n);
        assert!((s.dz2_m - curve.dz2_m(s.f_load_n).dz2_m).abs() < 1e-15);
        assert!(s.dz2_m > 0.0);
    }
    assert_eq!(seen, 3, "histories at the last output time");
}

fn ellipsoid_table() -> CurveTable {
    let lib =
        analytic::ellipsoid_library(1.06e-3, 1.6e-3, 2.45e-3, &analytic::default_force_grid_n())
            .unwrap();
    CurveTable::new(&lib, "analytic").unwrap()
}

/// Three ellipsoids standing upright just before the inlet edge (held on
/// arrival: the edge gap is 1 µm below their height) and, with
/// `with_centre`, two more under the specimen centre.
fn held_setup(with_centre: bool) -> (SimConfig, Vec<InitialParticle>) {
    let mut cfg = SimConfig {
        n_particles: if with_centre { 5 } else { 3 },
        f_g_n: 300.0,
        travel_m: 0.01,
        rtol: 1e-6,
        ..Default::default()
    };
    let rise = cfg.chamfer_width_m * cfg.chamfer_angle_deg.to_radians().tan();
    cfg.h0_initial_m = 4.9e-3 - rise - 1e-6;
    let half_y = 0.5 * cfg.specimen_length_y_m;
    let mut init: Vec<InitialParticle> = [0.095, 0.1, 0.105]
        .iter()
        .map(|&rho: &f64| InitialParticle {
            rho_m: rho,
            theta_rad: (-half_y / rho).asin() - 1e-4,
            rot_body_to_world: identity_rows(),
        })
        .collect();
    if with_centre {
        // Lying on their side (h*(0) = 2·1.6 mm), well under the gap.
        let side = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]];
        for rho in [0.098, 0.102] {
            init.push(InitialParticle {
                rho_m: rho,
                theta_rad: 0.0,
                rot_body_to_world: side,
            });
        }
    }
    (cfg, init)
}

#[test]
fn without_hold_load_held_particles_carry_nothing() {
    let table = ellipsoid_table();
    // Only held particles: with no hold load nothing carries the specimen,
    // and its landing on the disc is a detected error, not z2 < 0.
    let (mut cfg, init) = held_setup(false);
    cfg.effects.inlet_hold_load = InletHoldLoad::None;
    match simulate_with(&cfg, &table, &init) {
        Err(DynamicsError::SpecimenOnDisc { z2_m, .. }) => assert!(z2_m <= 0.0),
        other => panic!(
            "expected SpecimenOnDisc, got {:?}",
            other.map(|r| r.counters)
        ),
    }

    // Held particles (4.9 mm) plus two lying ones (3.2 mm) under the
    // centre: under "none" the held ones carry 0 (every held sample: λ = 1,
    // F = 0) and the specimen sinks onto the lying ones; under "edge_gap"
    // it rests on the taller held ones, which carry (nearly) all of it.
    let (mut cfg, init) = held_setup(true);
    cfg.effects.inlet_hold_load = InletHoldLoad::None;
    let none = simulate_with(&cfg, &table, &init).unwrap();
    assert_eq!(none.counters.inlet_holds, 3, "{:?}", none.counters);
    assert_eq!(none.counters.held_force_share, 0.0);
    let held: Vec<_> = none.histories.iter().filter(|s| s.lambda == 1.0).collect();
    assert!(!held.is_empty());
    assert!(held
        .iter()
        .all(|s| s.f_n == 0.0 && s.f_load_n == 0.0 && s.dz2_m == 0.0));
    let mean = |r: &tribo::dynamics::SimResult| {
        r.timeseries.fn_n.iter().sum::<f64>() / r.timeseries.fn_n.len() as f64
    };
    assert!(
        (mean(&none) / cfg.f_g_n - 1.0).abs() < 0.05,
        "{}",
        mean(&none)
    );

    cfg.effects.inlet_hold_load = InletHoldLoad::EdgeGap;
    let edge = simulate_with(&cfg, &table, &init).unwrap();
    let share = edge.counters.held_force_share;
    assert!(share > 0.9, "held share {share}");
    let min_h0 = |r: &tribo::dynamics::SimResult| {
        r.timeseries
            .h0_m
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min)
    };
    assert!(
        min_h0(&edge) > min_h0(&none),
        "{} vs {}",
        min_h0(&edge),
        min_h0(&none)
    );
}

#[test]
fn the_choice_changes_nothing_without_held_particles_and_defaults_to_edge_gap() {
    let table = ellipsoid_table();
    // The inlet restraint off: no particle is ever held, so both choices
    // give bit-identical runs.
    let mut cfg = SimConfig {
        n_particles: 10,
        travel_m: 0.05,
        ..Default::default()
    };
    cfg.effects.inlet_restraint = false;
    let a = simulate(&cfg, &table).unwrap();
    cfg.effects.inlet_hold_load = InletHoldLoad::None;
    let b = simulate(&cfg, &table).unwrap();
    assert_eq!(a.counters.inlet_holds, 0);
    assert_eq!(a.timeseries.fn_n, b.timeseries.fn_n);
    assert_eq!(a.timeseries.h0_m, b.timeseries.h0_m);
    // The default, also of a configuration written before the key existed.
    assert_eq!(
        SimConfig::default().effects.inlet_hold_load,
        InletHoldLoad::EdgeGap
    );
    let old: SimConfig = serde_json::from_str(r#"{"effects": {"rolling": true}}"#).unwrap();
    assert_eq!(old.effects.inlet_hold_load, InletHoldLoad::EdgeGap);
    let none: SimConfig =
        serde_json::from_str(r#"{"effects": {"inlet_hold_load": "none"}}"#).unwrap();
    assert_eq!(none.effects.inlet_hold_load, InletHoldLoad::None);
    // The scene key, recorded in the scene's JSON and the dynamics config.
    let s = tribo::scene::Scene::parse(
        "effects = [\"inlet_restraint\"]\ninlet_hold_load = \"none\"\n",
        "t.toml",
        "t",
    )
    .unwrap();
    assert_eq!(s.sim_config().effects.inlet_hold_load, InletHoldLoad::None);
    assert_eq!(s.to_json()["inlet_hold_load"], "none");
    let e = tribo::scene::Scene::parse("effects = []\ninlet_hold_load = \"half\"\n", "t.toml", "t")
        .unwrap_err()
        .to_string();
    assert!(e.contains("t.toml:2") && e.contains("edge_gap"), "{e}");
}
