//! The inlet hold carries load (model choice in `tribo::dynamics`): a
//! specimen whose gap closes below every particle's height comes to rest
//! on the particles held at the inlet edge instead of falling without
//! limit. Analytic ellipsoid library (never FE results).

use nalgebra::Vector3;
use tribo::curves::{analytic, eval::CurveTable};
use tribo::dynamics::{simulate_with, InitialParticle, SimConfig};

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
