//! Statistical sample particles (docs/model.md §5.5): `sample_size` k
//! groups the particles into ⌈n_p/k⌉ bodies. Bookkeeping (every particle
//! is one member of one body, the last body takes the remainder, the body
//! force is the sum of its members', every member is reported and stamped),
//! the mean-force balance at k > 1, a body's contact flips inside the step
//! (`event_steps = "in_step"`) against the exact event scheme, and the
//! errors of a bad k. That k = 1
//! is the exact run bit for bit is checked in the library
//! (`dynamics::sim::sample`), where the grouped code path can be forced at
//! k = 1.

mod convergence_common;

use convergence_common::{ellipsoid, Study};
use nalgebra::Point3;
use std::collections::{BTreeMap, BTreeSet};
use tribo::curves::eval::CurveTable;
use tribo::dynamics::sim::ParticleSample;
use tribo::dynamics::{output::tracks, simulate, EventSteps, SimConfig, SimResult};
use tribo::scene::Scene;
use tribo::topography::{stamp_tracks, TopographyConfig};

/// Hull vertices of the library's ellipsoid (semi-axes 1.06, 1.6, 2.45 mm
/// along the body x, y, z), m.
fn ellipsoid_vertices() -> Vec<Point3<f64>> {
    let mut v = Vec::new();
    for i in 0..=12 {
        let polar = std::f64::consts::PI * i as f64 / 12.0;
        for j in 0..24 {
            let az = std::f64::consts::TAU * j as f64 / 24.0;
            v.push(Point3::new(
                1.06e-3 * polar.sin() * az.cos(),
                1.6e-3 * polar.sin() * az.sin(),
                2.45e-3 * polar.cos(),
            ));
        }
    }
    v
}

#[test]
fn bodies_hold_every_particle_once_and_every_member_is_reported_and_stamped() {
    let lib = ellipsoid();
    let table = CurveTable::new(&lib, "analytic").unwrap();
    // 23 = 4·5 + 3: four full bodies and a remainder body of three.
    let cfg = SimConfig {
        n_particles: 23,
        sample_size: 5,
        travel_m: 0.08,
        settle_travel_m: 0.0,
        history_stride: 1,
        ..Default::default()
    };
    assert_eq!(cfg.n_bodies(), 5);
    let mut c = cfg.clone();
    c.effects.particle_histories = true;
    let r = simulate(&c, &table).unwrap();
    assert!(r.counters.contact_onsets > 0, "{:?}", r.counters);

    // Every output time reports every particle exactly once.
    let mut at: BTreeMap<u64, Vec<&ParticleSample>> = BTreeMap::new();
    for s in &r.histories {
        at.entry(s.t_s.to_bits()).or_default().push(s);
    }
    assert_eq!(at.len(), r.timeseries.t_s.len());
    let [xc, yc] = c.disc_centre_m;
    let mut radii_differ = false;
    for (i, (&bits, samples)) in at.iter().enumerate() {
        assert_eq!(f64::from_bits(bits), r.timeseries.t_s[i]);
        let ids: BTreeSet<usize> = samples.iter().map(|s| s.particle).collect();
        assert_eq!(ids, (0..23).collect(), "t = {}", r.timeseries.t_s[i]);
        assert_eq!(samples.len(), 23);
        // The body force is the sum of its members' forces; loaded members count.
        let f: f64 = samples.iter().map(|s| s.f_n).sum();
        let fn_ts = r.timeseries.fn_n[i];
        assert!(
            (f - fn_ts).abs() <= 1e-12 * fn_ts.abs().max(1.0),
            "Σ member F_N {f} vs F_N {fn_ts}"
        );
        let loaded = samples.iter().filter(|s| s.f_load_n > 0.0).count() as u32;
        assert_eq!(loaded, r.timeseries.n_loaded[i]);
        // Members of one body (particles b·5 … b·5 + 4) share the angle about
        // the disc axis and the motion type; each sits on its own radius.
        for body in 0..5 {
            let m: Vec<_> = samples.iter().filter(|s| s.particle / 5 == body).collect();
            assert_eq!(m.len(), if body < 4 { 5 } else { 3 });
            let angle = |s: &&&ParticleSample| (s.y_m - yc).atan2(s.x_m - xc);
            let radius = |s: &&&ParticleSample| (s.y_m - yc).hypot(s.x_m - xc);
            for s in &m[1..] {
                assert!((angle(s) - angle(&m[0])).abs() < 1e-12);
                assert_eq!(s.lambda, m[0].lambda);
                radii_differ |= (radius(s) - radius(&m[0])).abs() > 1e-4;
            }
        }
    }
    assert!(radii_differ, "the members keep their own radii");

    // Every loaded member leaves its own imprint: stamping one member's
    // track alone processes some area, and the map of all tracks holds it.
    let verts = ellipsoid_vertices();
    let tc = TopographyConfig {
        resolution_m: 50e-6,
        ..Default::default()
    };
    let all = tracks(&r);
    let map = stamp_tracks(&tc, &verts, &all).unwrap();
    let (hx, hy) = (0.5 * tc.footprint_x_m, 0.5 * tc.footprint_y_m);
    let mut stamped = 0;
    for p in 0..23 {
        let own: Vec<_> = all.iter().filter(|s| s.particle == p).cloned().collect();
        let pressed_inside = own.iter().any(|s| {
            s.dz2_m > 5e-6
                && s.centre_world_m[0].abs() < hx - 3e-3
                && s.centre_world_m[1].abs() < hy - 3e-3
        });
        if !pressed_inside {
            continue;
        }
        let alone = stamp_tracks(&tc, &verts, &own).unwrap();
        assert!(alone.processed_fraction() > 0.0, "particle {p}");
        for (a, b) in alone.depth_m.iter().zip(&map.depth_m) {
            assert!(b >= a, "particle {p}: the full map lost its imprint");
        }
        stamped += 1;
    }
    // Members of several bodies, not only the first of each, press in.
    assert!(stamped > 5, "{stamped} members pressed in");
}

#[test]
fn mean_normal_force_equals_the_dead_weight_with_sample_particles() {
    let lib = ellipsoid();
    let table = CurveTable::new(&lib, "analytic").unwrap();
    for k in [3, 7] {
        let cfg = SimConfig {
            sample_size: k,
            travel_m: 0.4,
            rtol: 1e-5,
            settle_travel_m: 0.02,
            ..Default::default()
        };
        let r = simulate(&cfg, &table).unwrap();
        let ts = &r.timeseries;
        let i0 = r.stats_start_index;
        let mean_fn = ts.fn_n[i0..].iter().sum::<f64>() / (ts.t_s.len() - i0) as f64;
        assert!(
            (mean_fn / cfg.f_g_n - 1.0).abs() < 1e-2,
            "k = {k}: mean F_N {mean_fn} vs F_g {}",
            cfg.f_g_n
        );
        let q = r.momentum_window.mean_fn_quadrature_n / cfg.f_g_n;
        assert!(
            (q - 1.0).abs() < 5e-3,
            "k = {k}: quadrature mean / F_g = {q}"
        );
        assert!(
            r.momentum.relative_error < 1e-4,
            "k = {k}: {:?}",
            r.momentum
        );
        assert!(r.counters.contact_onsets > 20, "k = {k}: {:?}", r.counters);
        // The default event mode keeps a body's flips inside the step.
        let c = &r.counters;
        assert_eq!(c.body_flips_in_step, c.flips_in_step);
        assert!(
            c.body_flips_in_step > (c.contact_onsets + c.contact_releases) / 2,
            "k = {k}: {c:?}"
        );
    }
}

/// Ten bodies of three (k = 3) on test 1's tribometer with f_g = 100 N,
/// 12 mm of travel from a gap the bodies reach at once: the specimen
/// falls on them, they roll, lift it and release.
fn bodies(t: &CurveTable, rtol: f64, event_steps: EventSteps) -> SimResult {
    let mut cfg = SimConfig {
        n_particles: 30,
        sample_size: 3,
        f_g_n: 100.0,
        rtol,
        travel_m: 0.012,
        settle_travel_m: 0.0,
        output_dt_s: 1e-4,
        event_steps,
        ..Default::default()
    };
    cfg.effects.particle_histories = false;
    simulate(&cfg, t).unwrap()
}

#[test]
fn body_flips_inside_the_step_converge_to_the_exact_scheme_as_rtol_tightens() {
    let lib = ellipsoid();
    let t = CurveTable::new(&lib, "analytic").unwrap();
    let study = Study::new(
        |rtol, events| bodies(&t, rtol, events),
        &[1e-4, 1e-5, 1e-6, 1e-7],
    );
    let c = &study.reference.counters;
    assert!(
        c.contact_onsets >= 5 && c.contact_releases >= 1,
        "the horizon has flips: {c:?}"
    );
    assert_eq!(c.flips_in_step, 0, "exact mode ends a step at every flip");
    for p in &study.points {
        let (rtol, e_h, e_f) = (p.rtol, p.max_dh0_m, p.max_dfn_n);
        let x = bodies(&t, rtol, EventSteps::Exact);
        let rc = &p.run.counters;
        let flips = rc.contact_onsets + rc.contact_releases;
        println!(
            "rtol {rtol:e}: in_step vs reference max |Δh0| {e_h:.3e} m, max |ΔF_N| {e_f:.3e} N; \
             body flips in step {} of {flips}, steps to events {}, steps {} (exact mode {})",
            rc.body_flips_in_step, rc.steps_to_events, rc.steps_accepted, x.counters.steps_accepted,
        );
        // Every slot is a body: every in-step flip is a body's, and most
        // flips stay inside the step.
        assert_eq!(rc.body_flips_in_step, rc.flips_in_step);
        assert!(
            2 * rc.body_flips_in_step > flips,
            "rtol {rtol:e}: {} of {flips} flips in a step",
            rc.body_flips_in_step
        );
        assert!(rc.steps_accepted < x.counters.steps_accepted);
    }
    // Pointwise convergence of h0(t) to the tight reference, by at least a
    // factor 2 per decade of rtol, down to 10 nm at rtol 1e-7.
    study.assert_converges(1e-8);
}

#[test]
fn a_bad_sample_size_is_one_clear_error_naming_the_key() {
    let lib = ellipsoid();
    let table = CurveTable::new(&lib, "analytic").unwrap();
    for k in [0, 31] {
        let cfg = SimConfig {
            sample_size: k,
            ..Default::default()
        };
        let e = simulate(&cfg, &table).unwrap_err().to_string();
        assert!(
            e.contains("sample_size") && e.contains("n_particles = 30"),
            "{e}"
        );

        let text = format!(
            "effects = []\n[operating]\nn_particles = 30\n[integrator]\nsample_size = {k}\n"
        );
        let e = Scene::parse(&text, "bad.toml", "bad")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bad.toml") && e.contains("integrator.sample_size"),
            "{e}"
        );
        assert!(
            e.contains(&format!("{k}")) && e.contains("1 … n_particles = 30"),
            "{e}"
        );
    }
    // The upper end is allowed: one body of all particles.
    let s = Scene::parse(
        "effects = []\n[integrator]\nsample_size = 30\n",
        "ok.toml",
        "ok",
    )
    .unwrap();
    assert_eq!(s.sim_config().n_bodies(), 1);
}
