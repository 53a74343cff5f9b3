//! The two ways contact flips meet the integrator's steps
//! (`integrator.event_steps`, docs/validation/scaling.md): `in_step`
//! applies a flip inside the step to the flipped particle, `exact` ends a
//! step at every flip. Both integrate the same model, so they converge to
//! the same trajectory as the tolerance tightens, and their statistics agree.

mod convergence_common;

use convergence_common::{ellipsoid, max_abs_diff, mean, Study};
use tribo::curves::eval::CurveTable;
use tribo::dynamics::{
    simulate, simulate_mixture, simulate_with, EventSteps, InitialParticle, Method, ParticleKind,
    SimConfig, SimResult,
};
use tribo::particle::size::SizeDistribution;

fn rot(a: f64, b: f64, g: f64) -> [[f64; 3]; 3] {
    let m = tribo::dynamics::particles::rot_z(g) * tribo::orient::rotation_star(a, b);
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

/// The five ellipsoids' initial states (ρ, θ, rotation).
const FIVE: [(f64, f64, (f64, f64, f64)); 5] = [
    (0.095, -0.060, (0.4, 0.3, 0.1)),
    (0.100, -0.030, (1.3, -0.6, 2.0)),
    (0.106, -0.045, (-0.8, 1.1, 4.0)),
    (0.098, -0.015, (0.2, -1.2, 1.0)),
    (0.103, -0.070, (2.1, 0.5, 5.5)),
];

/// The configuration of the five-ellipsoid runs with `n` particles: the
/// specimen (100 N) starts 2.3 mm above the disc, 12 mm of travel, the
/// particles are prescribed (no redraw), no histories.
fn five_config(n: usize, rtol: f64, events: EventSteps) -> SimConfig {
    let mut cfg = SimConfig {
        n_particles: n,
        f_g_n: 100.0,
        h0_initial_m: 2.3e-3,
        rtol,
        travel_m: 0.012,
        output_dt_s: 1e-4,
        event_steps: events,
        ..Default::default()
    };
    cfg.effects.initial_overlap_redraw = false;
    cfg.effects.particle_histories = false;
    cfg
}

/// Five ellipsoids under the flat face (no re-entry within the horizon):
/// the specimen falls on them, they roll, lift it and release.
fn five(t: &CurveTable, rtol: f64, events: EventSteps) -> SimResult {
    five_by(t, rtol, events, Method::Ros2)
}

/// [`five`] with the integrator `method`.
fn five_by(t: &CurveTable, rtol: f64, events: EventSteps, method: Method) -> SimResult {
    let init: Vec<InitialParticle> = FIVE
        .into_iter()
        .map(|(rho_m, theta_rad, (a, b, g))| InitialParticle {
            rho_m,
            theta_rad,
            rot_body_to_world: rot(a, b, g),
        })
        .collect();
    let cfg = SimConfig {
        method,
        ..five_config(init.len(), rtol, events)
    };
    simulate_with(&cfg, t, &init).unwrap()
}

/// Both integrator methods (`integrator.method`) on the five-ellipsoid
/// horizon against one tight reference (ROS2, `exact`, rtol 1e-9): the
/// two methods agree at the tight tolerance, ROS34PW2 with `in_step`
/// converges to it like ROS2 (a factor 2 per decade of rtol, below 10 nm
/// at 1e-7), and both keep the linear invariant m2·ż2 − Q + m2·g·t (the
/// momentum balance from Q) to round-off. The errors, steps and
/// right-hand sides per method are printed (docs/validation/scaling.md).
#[test]
fn both_methods_converge_to_one_reference_and_keep_the_invariant() {
    let lib = ellipsoid();
    let t = CurveTable::new(&lib, "analytic").unwrap();
    let reference = five_by(&t, 1e-9, EventSteps::Exact, Method::Ros2);
    let tr = &reference.timeseries;
    let tight = five_by(&t, 1e-9, EventSteps::Exact, Method::Ros34pw2);
    let d_tight = max_abs_diff(&tight.timeseries.h0_m, &tr.h0_m);
    println!(
        "rtol 1e-9 exact: ROS34PW2 vs ROS2 max |Δh0| {d_tight:.3e} m; steps {} vs {}, rhs {} vs {}",
        tight.counters.steps_accepted,
        reference.counters.steps_accepted,
        tight.counters.rhs_evaluations,
        reference.counters.rhs_evaluations
    );
    assert!(d_tight < 1e-9, "{d_tight:e}");
    let rtols = [1e-4, 1e-5, 1e-6, 1e-7];
    for method in [Method::Ros2, Method::Ros34pw2] {
        let mut errs = Vec::new();
        for rtol in rtols {
            let r = five_by(&t, rtol, EventSteps::InStep, method);
            let ts = &r.timeseries;
            let e_h = max_abs_diff(&ts.h0_m, &tr.h0_m);
            let d_mean_h = (mean(&ts.h0_m) - mean(&tr.h0_m)).abs();
            let d_mean_f = (mean(&ts.fn_n) - mean(&tr.fn_n)).abs();
            let c = &r.counters;
            println!(
                "{} rtol {rtol:e}: max |Δh0| {e_h:.3e} m, |Δ mean h0| {d_mean_h:.3e} m, \
                 |Δ mean F_N| {d_mean_f:.3e} N; steps {} (+{} rejected), rhs {}, particle \
                 evaluations {}; momentum error {:.1e}",
                method.name(),
                c.steps_accepted,
                c.steps_rejected,
                c.rhs_evaluations,
                c.particle_force_evaluations,
                r.momentum.relative_error
            );
            assert!(
                r.momentum.relative_error < 1e-9,
                "{method:?} rtol {rtol:e}: {:?}",
                r.momentum
            );
            errs.push(e_h);
        }
        for w in errs.windows(2) {
            assert!(w[1] < 0.5 * w[0], "{method:?}: max |Δh0| per rtol {errs:?}");
        }
        assert!(errs[3] < 1e-8, "{method:?}: max |Δh0| per rtol {errs:?}");
    }
}

#[test]
fn in_step_converges_to_the_exact_scheme_as_the_tolerance_tightens() {
    let lib = ellipsoid();
    let t = CurveTable::new(&lib, "analytic").unwrap();
    let study = Study::new(
        |rtol, events| five(&t, rtol, events),
        &[1e-4, 1e-5, 1e-6, 1e-7],
    );
    let c = &study.reference.counters;
    assert!(
        c.contact_onsets >= 5 && c.contact_releases >= 1,
        "the horizon has flips: {c:?}"
    );
    assert_eq!(c.flips_in_step, 0, "exact mode ends a step at every flip");
    let mut errs = Vec::new();
    for p in &study.points {
        let (rtol, r, e_h, e_f) = (p.rtol, &p.run, p.max_dh0_m, p.max_dfn_n);
        let x = five(&t, rtol, EventSteps::Exact);
        let (ts, tx) = (&r.timeseries, &x.timeseries);
        let d_h = max_abs_diff(&ts.h0_m, &tx.h0_m);
        let d_mean_h = (mean(&ts.h0_m) - mean(&tx.h0_m)).abs();
        let d_mean_f = (mean(&ts.fn_n) - mean(&tx.fn_n)).abs();
        println!(
            "rtol {rtol:e}: in_step vs reference max |Δh0| {e_h:.3e} m, max |ΔF_N| {e_f:.3e} N; \
             vs exact at the same rtol max |Δh0| {d_h:.3e} m, |Δ mean h0| {d_mean_h:.3e} m, \
             |Δ mean F_N| {d_mean_f:.3e} N; flips in step {} of {}, steps {} vs {}",
            r.counters.flips_in_step,
            r.counters.contact_onsets + r.counters.contact_releases,
            r.counters.steps_accepted,
            x.counters.steps_accepted,
        );
        assert!(
            r.counters.flips_in_step > 0,
            "rtol {rtol:e}: no flip in a step"
        );
        errs.push((e_h, d_mean_h, d_mean_f, r.counters.clone(), x.counters));
    }
    // Pointwise convergence of h0(t) to the tight reference, by at least a
    // factor 2 per decade of rtol, down to 10 nm at rtol 1e-7.
    study.assert_converges(1e-8);
    // The two modes at the same tolerance: the gap in mean h0 and mean F_N
    // within a tolerance that shrinks with rtol (10·rtol·1 mm, 10·rtol·F_g),
    // and the same contact counts once the steps resolve every flip.
    for (rtol, e) in [1e-4, 1e-5, 1e-6, 1e-7].iter().zip(&errs) {
        assert!(
            e.1 < 10.0 * rtol * 1e-3,
            "rtol {rtol:e}: Δ mean h0 {:e} m",
            e.1
        );
        assert!(
            e.2 < 10.0 * rtol * 100.0,
            "rtol {rtol:e}: Δ mean F_N {:e} N",
            e.2
        );
    }
    let (ri, rx) = (&errs[3].3, &errs[3].4);
    assert_eq!(
        (ri.contact_onsets, ri.contact_releases),
        (rx.contact_onsets, rx.contact_releases)
    );
}

/// Test 1's operating point with 100 grains of scale (30/100)^(1/2)
/// (±0.1 %), 0.15 m of travel, the first 0.05 m excluded.
fn hundred(t: &CurveTable, rtol: f64, events: EventSteps) -> SimResult {
    let s = (30.0_f64 / 100.0).sqrt();
    let d_ref = 1e-3;
    let kind = ParticleKind {
        name: "grain".into(),
        table: t,
        size: SizeDistribution::Table {
            sizes_m: vec![0.999 * s * d_ref, 1.001 * s * d_ref],
            cumulative: vec![0.0, 1.0],
        },
        reference_size_m: d_ref,
        fraction: 1.0,
    };
    let mut cfg = SimConfig {
        n_particles: 100,
        travel_m: 0.15,
        settle_travel_m: 0.05,
        h0_initial_m: 3.9e-3 * s,
        rtol,
        event_steps: events,
        ..Default::default()
    };
    cfg.effects.particle_histories = false;
    simulate_mixture(&cfg, &[kind], &[]).unwrap()
}

#[test]
fn with_many_grains_in_step_carries_the_weight_and_matches_the_exact_statistics() {
    let lib = ellipsoid();
    let t = CurveTable::new(&lib, "analytic").unwrap();
    let stats = |r: &SimResult| {
        let i0 = r.stats_start_index;
        let ts = &r.timeseries;
        (mean(&ts.h0_m[i0..]), mean(&ts.fn_n[i0..]))
    };
    let fg = SimConfig::default().f_g_n;
    let r = hundred(&t, 1e-5, EventSteps::InStep);
    let x = hundred(&t, 1e-5, EventSteps::Exact);
    let ((hi, fi), (hx, fx)) = (stats(&r), stats(&x));
    let (ci, cx) = (&r.counters, &x.counters);
    println!(
        "in_step: mean h0 {hi:.5e} m, mean F_N/F_g {:.5}, onsets {}, releases {}, flips in step {}, \
         steps {}; exact: mean h0 {hx:.5e} m, mean F_N/F_g {:.5}, onsets {}, releases {}, steps {}",
        fi / fg,
        ci.contact_onsets,
        ci.contact_releases,
        ci.flips_in_step,
        ci.steps_accepted,
        fx / fg,
        cx.contact_onsets,
        cx.contact_releases,
        cx.steps_accepted,
    );
    // The dead weight is carried over the settled window (Q balance).
    assert!(
        (fi / fg - 1.0).abs() < 0.01,
        "in_step mean F_N / F_g {}",
        fi / fg
    );
    assert!(
        (r.momentum_window.mean_fn_quadrature_n / fg - 1.0).abs() < 0.01,
        "{:?}",
        r.momentum_window
    );
    // Most flips stay inside their step, and the steps are fewer.
    assert!(ci.flips_in_step > 0 && ci.flips_in_step <= ci.contact_onsets + ci.contact_releases);
    assert!(
        ci.steps_accepted < cx.steps_accepted,
        "{} vs {}",
        ci.steps_accepted,
        cx.steps_accepted
    );
    let rel = |a: u64, b: u64| (a as f64 / b as f64 - 1.0).abs();
    // Footprint entries and exits of grains that carry no force across
    // them fall inside a step in `in_step` (never in `exact`), and the
    // grains' counts agree: no entry or exit is lost or doubled.
    println!(
        "in_step: entries {}, exits {}, re-entries {}, inside a step {}, retakes {}; \
         exact: entries {}, exits {}",
        ci.footprint_entries,
        ci.footprint_exits,
        ci.reentries,
        ci.positional_in_step,
        ci.positional_in_step_retakes,
        cx.footprint_entries,
        cx.footprint_exits,
    );
    assert_eq!(
        cx.positional_in_step, 0,
        "exact mode ends a step at every entry and exit"
    );
    assert!(
        ci.positional_in_step > 0
            && ci.positional_in_step <= ci.footprint_entries + ci.footprint_exits,
        "{ci:?}"
    );
    assert!(
        rel(ci.footprint_entries, cx.footprint_entries) < 0.01
            && rel(ci.footprint_exits, cx.footprint_exits) < 0.01,
        "entries {} / {}, exits {} / {}",
        ci.footprint_entries,
        cx.footprint_entries,
        ci.footprint_exits,
        cx.footprint_exits
    );
    // The trajectories decorrelate (many particles: chaotic), so the
    // statistics agree within the scatter of one short run (h0 ≈ 3 %,
    // contact counts ≈ 5 %).
    assert!((hi / hx - 1.0).abs() < 0.05, "mean h0 {hi:e} vs {hx:e}");
    assert!(rel(ci.contact_onsets, cx.contact_onsets) < 0.1, "onsets");
    assert!(
        rel(ci.contact_releases, cx.contact_releases) < 0.1,
        "releases"
    );
}

#[test]
fn an_in_step_run_is_reproducible() {
    let lib = ellipsoid();
    let t = CurveTable::new(&lib, "analytic").unwrap();
    let cfg = SimConfig {
        travel_m: 0.05,
        rtol: 1e-4,
        event_steps: EventSteps::InStep,
        ..Default::default()
    };
    let a = simulate(&cfg, &t).unwrap();
    let b = simulate(&cfg, &t).unwrap();
    assert!(a.counters.flips_in_step > 0, "{:?}", a.counters);
    assert_eq!(a.timeseries.h0_m, b.timeseries.h0_m);
    assert_eq!(a.timeseries.fn_n, b.timeseries.fn_n);
    assert_eq!(a.histories, b.histories);
    assert_eq!(a.counters, b.counters);
}

/// The four small grains of [`five_with_small`]: 0.3× the ellipsoids'
/// size (h*(0) ≤ 1.5 mm, far below the gap); three placed before the inlet
/// enter the footprint within the horizon, one near the outlet leaves it.
const LITTLE: [(f64, f64, (f64, f64, f64)); 4] = [
    (0.097, -0.115, (0.7, 0.2, 3.0)),
    (0.102, -0.130, (-0.3, 0.9, 1.5)),
    (0.099, -0.160, (1.9, -0.4, 0.5)),
    (0.102, 0.050, (1.1, 0.8, 2.5)),
];

/// The five ellipsoids of [`five`] and `grains` (ρ, θ, rotation) of a
/// second kind at `scale`× their size.
fn five_with(
    t: &CurveTable,
    rtol: f64,
    events: EventSteps,
    grains: &[(f64, f64, (f64, f64, f64))],
    scale: f64,
) -> SimResult {
    let d_ref = 2.0e-3;
    let mut kinds = vec![ParticleKind {
        name: "ellipsoid".into(),
        table: t,
        size: SizeDistribution::Single,
        reference_size_m: d_ref,
        fraction: 1.0,
    }];
    let n = FIVE.len() + grains.len();
    if !grains.is_empty() {
        kinds[0].fraction = FIVE.len() as f64 / n as f64;
        kinds.push(ParticleKind {
            name: "grain".into(),
            table: t,
            size: SizeDistribution::Table {
                sizes_m: vec![(scale - 1e-4) * d_ref, (scale + 1e-4) * d_ref],
                cumulative: vec![0.0, 1.0],
            },
            reference_size_m: d_ref,
            fraction: grains.len() as f64 / n as f64,
        });
    }
    let fractions: Vec<f64> = kinds.iter().map(|k| k.fraction).collect();
    let cfg = five_config(n, rtol, events);
    let (mut b, mut l) = (FIVE.iter(), grains.iter());
    let init: Vec<InitialParticle> = tribo::dynamics::assign_kinds(n, &fractions, cfg.seed)
        .into_iter()
        .map(|kind| {
            let &(rho_m, theta_rad, (a, b_, g)) = if kind == 0 {
                b.next().unwrap()
            } else {
                l.next().unwrap()
            };
            InitialParticle {
                rho_m,
                theta_rad,
                rot_body_to_world: rot(a, b_, g),
            }
        })
        .collect();
    simulate_mixture(&cfg, &kinds, &init).unwrap()
}

/// [`five_with`] the small grains [`LITTLE`] (or without them): none of
/// them ever touches the specimen.
fn five_with_small(t: &CurveTable, rtol: f64, events: EventSteps, small: bool) -> SimResult {
    let grains: &[_] = if small { &LITTLE } else { &[] };
    five_with(t, rtol, events, grains, 0.3)
}

/// Grains that enter and leave the footprint without touching the
/// specimen change nothing physical. In `in_step` their entries and exits
/// fall inside the steps and the run is the run without them, number for
/// number; in `exact` every entry and exit ends a step, so the run differs
/// from the one without them at the tolerance level only.
#[test]
fn entries_and_exits_without_force_fall_inside_the_steps_and_change_nothing() {
    let lib = ellipsoid();
    let t = CurveTable::new(&lib, "analytic").unwrap();
    let rtol = 1e-6;
    let r = five_with_small(&t, rtol, EventSteps::InStep, true);
    let r0 = five_with_small(&t, rtol, EventSteps::InStep, false);
    let x = five_with_small(&t, rtol, EventSteps::Exact, true);
    let x0 = five_with_small(&t, rtol, EventSteps::Exact, false);
    let (c, c0, cx) = (&r.counters, &r0.counters, &x.counters);
    println!(
        "in_step: entries {}, exits {}, inside a step {}, retakes {}, steps {} (without the \
         small grains {}); exact: entries {}, exits {}, steps {} ({})",
        c.footprint_entries,
        c.footprint_exits,
        c.positional_in_step,
        c.positional_in_step_retakes,
        c.steps_accepted,
        c0.steps_accepted,
        cx.footprint_entries,
        cx.footprint_exits,
        cx.steps_accepted,
        x0.counters.steps_accepted,
    );
    // Three small grains enter, one leaves; none of them carries force.
    let extra = c.footprint_entries + c.footprint_exits - c0.footprint_entries - c0.footprint_exits;
    assert_eq!(c.footprint_entries, c0.footprint_entries + 3, "{c:?}");
    assert_eq!(c.footprint_exits, c0.footprint_exits + 1, "{c:?}");
    // Here no entry or exit carries force (the ellipsoid that leaves is
    // carried, its h*(0) below the gap), so all of them fall inside a step.
    assert_eq!(c.positional_in_step, c0.positional_in_step + extra, "{c:?}");
    assert_eq!(
        c.positional_in_step,
        c.footprint_entries + c.footprint_exits,
        "{c:?}"
    );
    assert_eq!(c.positional_in_step_retakes, 0);
    assert_eq!(cx.positional_in_step, 0);
    assert_eq!(
        cx.footprint_entries + cx.footprint_exits,
        c.footprint_entries + c.footprint_exits
    );
    let fn_small = |r: &SimResult| {
        r.mixture.as_ref().unwrap().fn_by_kind_n[1]
            .iter()
            .fold(0.0_f64, |m, &f| m.max(f.abs()))
    };
    assert_eq!(fn_small(&r), 0.0);
    assert_eq!(fn_small(&x), 0.0);
    // in_step: the same steps and the same numbers as without the grains.
    assert_eq!(c.steps_accepted, c0.steps_accepted);
    assert_eq!(r.timeseries.h0_m, r0.timeseries.h0_m);
    assert_eq!(r.timeseries.fn_n, r0.timeseries.fn_n);
    assert_eq!(c.contact_onsets, c0.contact_onsets);
    // exact: more steps (each entry and exit ends one), the same motion
    // within the tolerance (means within 10·rtol·1 mm and 10·rtol·F_g).
    assert!(cx.steps_accepted > x0.counters.steps_accepted);
    let (ts, t0) = (&x.timeseries, &x0.timeseries);
    let d_h = (mean(&ts.h0_m) - mean(&t0.h0_m)).abs();
    let d_f = (mean(&ts.fn_n) - mean(&t0.fn_n)).abs();
    println!("exact with and without: |Δ mean h0| {d_h:.3e} m, |Δ mean F_N| {d_f:.3e} N");
    assert!(d_h < 10.0 * rtol * 1e-3, "{d_h:e}");
    assert!(d_f < 10.0 * rtol * 100.0, "{d_f:e}");
    // And in_step against exact, as in the convergence test.
    let d_h = (mean(&r.timeseries.h0_m) - mean(&ts.h0_m)).abs();
    let d_f = (mean(&r.timeseries.fn_n) - mean(&ts.fn_n)).abs();
    assert!(d_h < 10.0 * rtol * 1e-3, "{d_h:e}");
    assert!(d_f < 10.0 * rtol * 100.0, "{d_f:e}");
}

/// Four grains at 1.1× the ellipsoids' size: three placed before the inlet
/// enter within the horizon, one in the outlet chamfer leaves it (it starts
/// loaded and lifts the specimen). Some of them are taller than the gap but
/// clear it at the event point under the chamfer.
const MEDIUM: [(f64, f64, (f64, f64, f64)); 4] = [
    (0.097, -0.112, (0.7, 0.2, 3.0)),
    (0.102, -0.125, (-0.3, 0.9, 1.5)),
    (0.099, -0.140, (1.9, -0.4, 0.5)),
    (0.101, 0.0965, (0.0, 1.57, 0.0)),
];

/// Entries and exits of grains that the gap reaches but that carry no
/// force at the event point (under a chamfer) fall inside the step in
/// `in_step`, the grain evaluated across the event: the force is
/// continuous there, so `in_step` converges to the `exact` reference as
/// the tolerance tightens, like the flips inside a step.
#[test]
fn entries_and_exits_under_the_chamfers_inside_the_step_converge_to_the_exact_scheme() {
    let lib = ellipsoid();
    let t = CurveTable::new(&lib, "analytic").unwrap();
    let run = |rtol, events| five_with(&t, rtol, events, &MEDIUM, 1.1);
    let study = Study::new(run, &[1e-5, 1e-6, 1e-7]);
    let cr = &study.reference.counters;
    assert_eq!((cr.positional_in_step, cr.positional_transits), (0, 0));
    for p in &study.points {
        let (rtol, c) = (p.rtol, &p.run.counters);
        let (e_h, d_mean_f) = (p.max_dh0_m, p.d_mean_fn_n);
        println!(
            "rtol {rtol:e}: max |Δh0| {e_h:.3e} m, |Δ mean F_N| {d_mean_f:.3e} N against the \
             reference; entries {}, exits {}, inside a step {} (evaluated across {}), \
             retakes {}, onsets {}, steps {} (reference {})",
            c.footprint_entries,
            c.footprint_exits,
            c.positional_in_step,
            c.positional_transits,
            c.positional_in_step_retakes,
            c.contact_onsets,
            c.steps_accepted,
            cr.steps_accepted
        );
        // The grains' entries and exits all happen, in both schemes.
        assert_eq!(
            (c.footprint_entries, c.footprint_exits),
            (cr.footprint_entries, cr.footprint_exits)
        );
        // An entry and an exit under a chamfer fall inside a step with
        // the grain evaluated across them.
        assert!(c.positional_transits >= 2, "rtol {rtol:e}: {c:?}");
    }
    study.assert_converges(1e-8);
    let d_mean_f = study.points[2].d_mean_fn_n;
    assert!(
        d_mean_f < 1e-5 * 100.0,
        "|Δ mean F_N| {d_mean_f:e} N at rtol 1e-7"
    );
}

/// 270 grains of test 1's size on the machine 3 times larger in plan
/// (`SimConfig::scaled_in_plan`), `travel_m` of travel, the first third
/// excluded from the statistics.
fn machine_x3(t: &CurveTable, travel_m: f64, rtol: f64, events: EventSteps) -> SimResult {
    let mut cfg = SimConfig {
        travel_m,
        settle_travel_m: travel_m / 3.0,
        rtol,
        event_steps: events,
        ..Default::default()
    }
    .scaled_in_plan(3.0);
    cfg.effects.particle_histories = false;
    simulate(&cfg, t).unwrap()
}

#[test]
fn rolling_spells_shorter_than_a_step_stay_inside_it_and_converge_to_the_exact_scheme() {
    let lib = ellipsoid();
    let t = CurveTable::new(&lib, "analytic").unwrap();
    // Statistics over 0.15 m: the same model in both modes.
    let r = machine_x3(&t, 0.15, 1e-5, EventSteps::InStep);
    let x = machine_x3(&t, 0.15, 1e-5, EventSteps::Exact);
    let (ci, cx) = (&r.counters, &x.counters);
    let stats = |r: &SimResult| {
        let i0 = r.stats_start_index;
        (
            mean(&r.timeseries.h0_m[i0..]),
            mean(&r.timeseries.fn_n[i0..]),
        )
    };
    let ((hi, fi), (hx, fx)) = (stats(&r), stats(&x));
    println!(
        "in_step: spells {}, flips in step {}, onsets {}, releases {}, steps {} ({} to an \
         event), mean h0 {hi:.5e} m, F_N {fi:.2} N; exact: onsets {}, releases {}, steps {}, \
         mean h0 {hx:.5e} m, F_N {fx:.2} N",
        ci.spells_in_step,
        ci.flips_in_step,
        ci.contact_onsets,
        ci.contact_releases,
        ci.steps_accepted,
        ci.steps_to_events,
        cx.contact_onsets,
        cx.contact_releases,
        cx.steps_accepted,
    );
    let fg = r.config.f_g_n;
    assert!(ci.spells_in_step > 0 && 2 * ci.spells_in_step <= ci.flips_in_step);
    assert_eq!(cx.spells_in_step, 0);
    assert!((fi / fg - 1.0).abs() < 0.01 && (fx / fg - 1.0).abs() < 0.01);
    assert!((hi / hx - 1.0).abs() < 0.05, "mean h0 {hi:e} vs {hx:e}");
    let rel = |a: u64, b: u64| (a as f64 / b as f64 - 1.0).abs();
    assert!(rel(ci.contact_onsets, cx.contact_onsets) < 0.1, "onsets");
    assert!(rel(ci.contact_releases, cx.contact_releases) < 0.1);
    // Trajectories over 20 mm: in_step converges to a tight exact run.
    let reference = machine_x3(&t, 0.02, 1e-9, EventSteps::Exact);
    let mut errs = Vec::new();
    for rtol in [1e-5, 1e-6, 1e-7] {
        let a = machine_x3(&t, 0.02, rtol, EventSteps::InStep);
        let d = max_abs_diff(&a.timeseries.h0_m, &reference.timeseries.h0_m);
        println!(
            "rtol {rtol:e}: max |Δh0| {d:.3e} m, spells {}, flips in step {}, steps {}",
            a.counters.spells_in_step, a.counters.flips_in_step, a.counters.steps_accepted
        );
        errs.push((d, a.counters.spells_in_step));
    }
    // Spells fit inside the longer steps of the loosest tolerance only.
    assert!(errs[0].1 > 0, "{errs:?}");
    assert!(
        errs[1].0 < errs[0].0 && errs[2].0 < errs[1].0,
        "no convergence: {errs:?}"
    );
}
