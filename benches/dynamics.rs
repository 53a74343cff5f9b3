//! Benchmark of the dynamics model: the paper's test 1 (n_p = 30,
//! v_T = 0.12 m/s, F_g = 300 N, 0.5 m travel) on the analytic ellipsoid
//! library, at several tolerances. Prints steps, events, force evaluations
//! per second and where the time goes. Run: `cargo bench --bench dynamics`.
//!
//! `wall_s` is the wall time of the default run (with particle histories),
//! `cpu_s` the time the thread spent on a CPU during it (Linux
//! schedstat; NaN elsewhere): on a loaded machine the wall time includes
//! the time the run waited for a core, the CPU time does not. Set
//! `RTOLS=1e-5,1e-6` to choose the tolerances.
//!
//! Then the cost of the interpolation modes (docs/model.md §1.4 `paper`, §5.1
//! `exact_height`) on the example particle with the shipped FE library:
//! test 1 at the last tolerance, the two modes alternated `MODE_REPEATS`
//! times (default 2) in the same process, CPU time per run and the ratio
//! of the medians; and the cost of one rolling-particle force evaluation
//! in each mode. `BENCH=modes` runs only this part.

use nalgebra::Vector3;
use std::time::Instant;
use tribo::curves::eval::{CurveTable, InterpolationMode};
use tribo::curves::{analytic, CurveLibrary};
use tribo::dynamics::{simulate, SimConfig};
use tribo::particle::Particle;

/// On-CPU time of the calling thread, s (first field of
/// /proc/thread-self/schedstat, ns); NaN where it is unavailable.
fn thread_cpu_time_s() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

fn main() {
    let lib =
        analytic::ellipsoid_library(1.06e-3, 1.6e-3, 2.45e-3, &analytic::default_force_grid_n())
            .expect("analytic library");
    let table = CurveTable::new(&lib, "analytic ellipsoid").expect("table");
    let rtols: Vec<f64> = std::env::var("RTOLS")
        .ok()
        .map(|s| {
            s.split(',')
                .map(|x| x.parse().expect("RTOLS: comma-separated numbers"))
                .collect()
        })
        .unwrap_or_else(|| vec![1e-4, 1e-5, 1e-6]);
    if std::env::var("BENCH").is_ok_and(|b| b == "modes") {
        modes(*rtols.last().unwrap());
        return;
    }
    println!(
        "test 1: n_p = 30, v_T = 0.12 m/s, F_g = 300 N, travel 0.5 m (analytic ellipsoid library)"
    );
    println!(
        "{:>8} {:>9} {:>9} {:>9} {:>8} {:>8} {:>10} {:>8} {:>10} {:>9} {:>9} {:>10} {:>10}",
        "rtol",
        "wall_s",
        "cpu_s",
        "no_hist_s",
        "steps",
        "rejected",
        "events",
        "flips",
        "rhs_evals",
        "Mforce/s",
        "mean/Fg",
        "h0_mean_mm",
        "h0_std_um"
    );
    for &rtol in &rtols {
        let cfg = SimConfig {
            rtol,
            ..Default::default()
        };
        let (t0, cpu0) = (Instant::now(), thread_cpu_time_s());
        let r = simulate(&cfg, &table).expect("simulate");
        let wall = t0.elapsed().as_secs_f64();
        let cpu = thread_cpu_time_s() - cpu0;
        let mut c2 = cfg.clone();
        c2.effects.particle_histories = false;
        let t1 = Instant::now();
        let r2 = simulate(&c2, &table).expect("simulate");
        let wall2 = t1.elapsed().as_secs_f64();
        let c = &r.counters;
        let ts = &r.timeseries;
        let n = ts.fn_n.len() as f64;
        let mean = ts.fn_n.iter().sum::<f64>() / n / cfg.f_g_n;
        let hm = ts.h0_m.iter().sum::<f64>() / n;
        let hs = (ts.h0_m.iter().map(|h| (h - hm).powi(2)).sum::<f64>() / n).sqrt();
        println!(
            "{:>8.0e} {:>9.3} {:>9.3} {:>9.3} {:>8} {:>8} {:>10} {:>8} {:>10} {:>9.2} {:>9.5} {:>10.5} {:>10.3}",
            rtol,
            wall,
            cpu,
            wall2,
            c.steps_accepted,
            c.steps_rejected,
            c.contact_onsets
                + c.contact_releases
                + c.footprint_entries
                + c.footprint_exits
                + c.reentries,
            c.contact_onsets + c.contact_releases,
            c.rhs_evaluations,
            c.particle_force_evaluations as f64 / wall2 / 1e6,
            mean,
            hm * 1e3,
            hs * 1e6
        );
        assert_eq!(
            r.timeseries.fn_n, r2.timeseries.fn_n,
            "histories must not change the result"
        );
    }
    // Where the time goes: the cost of one particle force evaluation
    // (weights with facet hint + inversion) against the whole run.
    let mut hint = 0;
    let mut seg = 0;
    let n_eval = 2_000_000;
    let t0 = Instant::now();
    let mut acc = 0.0;
    for i in 0..n_eval {
        let phi = i as f64 * 1e-5;
        let r = Vector3::new(phi.sin() * 0.6, 0.3, phi.cos());
        let c = table.curve_at(&r, &mut hint);
        acc += c.force_load_n(c.h0_m() - 1e-5, &mut seg).force_n;
    }
    let per_rolling = t0.elapsed().as_secs_f64() / n_eval as f64;
    let t0 = Instant::now();
    let c = table.curve_at(&Vector3::new(0.2, 0.3, 0.9), &mut hint);
    for i in 0..n_eval {
        acc += c
            .force_load_n(c.h0_m() - 1e-6 * (1.0 + (i % 50) as f64), &mut seg)
            .force_n;
    }
    let per_inverse = t0.elapsed().as_secs_f64() / n_eval as f64;
    println!(
        "rolling-particle force evaluation (weights + inversion): {:.1} ns; inversion alone: {:.1} ns (checksum {acc:.3e})",
        per_rolling * 1e9,
        per_inverse * 1e9
    );
    let cfg = SimConfig {
        rtol: *rtols.last().unwrap(),
        ..Default::default()
    };
    let mut c2 = cfg.clone();
    c2.effects.particle_histories = false;
    let t0 = Instant::now();
    let r = simulate(&c2, &table).expect("simulate");
    let wall = t0.elapsed().as_secs_f64();
    let c = &r.counters;
    println!(
        "rtol {:.0e}: {:.3} s wall without histories; per step {:.2} µs; per rhs evaluation {:.2} µs with {:.1} particles evaluated on average",
        cfg.rtol,
        wall,
        wall / c.steps_accepted as f64 * 1e6,
        wall / c.rhs_evaluations as f64 * 1e6,
        c.particle_force_evaluations as f64 / c.rhs_evaluations as f64
    );

    modes(*rtols.last().unwrap());
}

/// Cost of the two interpolation modes on the example particle (module docs).
fn modes(rtol: f64) {
    let particle = Particle::builtin_example();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("results/example-particle/library.json");
    let lib = CurveLibrary::load(&path).expect("shipped library");
    let tables: Vec<(InterpolationMode, CurveTable)> = InterpolationMode::ALL
        .iter()
        .map(|&m| {
            let hull = particle.convex_support().expect("hull");
            let t = CurveTable::with_mode(&lib, "shipped library", m, Some(hull)).expect("table");
            (m, t)
        })
        .collect();
    let repeats: usize = std::env::var("MODE_REPEATS")
        .ok()
        .map(|s| s.parse().expect("MODE_REPEATS: a number"))
        .unwrap_or(2);
    let mut cfg = SimConfig {
        rtol,
        ..Default::default()
    };
    cfg.effects.particle_histories = false;
    println!(
        "\ninterpolation modes: example particle, shipped library ({} supports), test 1, rtol {rtol:.0e}, {repeats} alternating repeats",
        lib.orientations.len()
    );
    println!(
        "{:>13} {:>9} {:>9} {:>8} {:>10} {:>12} {:>10} {:>10} {:>10}",
        "mode",
        "wall_s",
        "cpu_s",
        "steps",
        "flips",
        "force_evals",
        "ns/eval",
        "mean/Fg",
        "h0_mean_mm"
    );
    let mut cpu: Vec<Vec<f64>> = vec![Vec::new(); tables.len()];
    for _ in 0..repeats {
        for (k, (m, t)) in tables.iter().enumerate() {
            let (t0, cpu0) = (Instant::now(), thread_cpu_time_s());
            let r = simulate(&cfg, t).expect("simulate");
            let wall = t0.elapsed().as_secs_f64();
            let c_s = thread_cpu_time_s() - cpu0;
            cpu[k].push(c_s);
            let c = &r.counters;
            let ts = &r.timeseries;
            let n = ts.fn_n.len() as f64;
            println!(
                "{:>13} {:>9.3} {:>9.3} {:>8} {:>10} {:>12} {:>10.1} {:>10.5} {:>10.5}",
                m.as_str(),
                wall,
                c_s,
                c.steps_accepted,
                c.contact_onsets + c.contact_releases,
                c.particle_force_evaluations,
                c_s / c.particle_force_evaluations as f64 * 1e9,
                ts.fn_n.iter().sum::<f64>() / n / cfg.f_g_n,
                ts.h0_m.iter().sum::<f64>() / n * 1e3
            );
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (p, e) = (median(&mut cpu[0]), median(&mut cpu[1]));
    println!(
        "median CPU: paper {p:.3} s, exact_height {e:.3} s, ratio exact_height/paper {:.3}",
        e / p
    );
    // One rolling-particle force evaluation (weights + h_p + inversion).
    for (m, t) in &tables {
        let (mut hint, mut seg) = (0, 0);
        let n_eval = 2_000_000;
        let mut acc = 0.0;
        let t0 = Instant::now();
        for i in 0..n_eval {
            let phi = i as f64 * 1e-5;
            let r = Vector3::new(phi.sin() * 0.6, 0.3, phi.cos());
            let c = t.curve_at(&r, &mut hint);
            acc += c.force_load_n(c.h0_m() - 1e-5, &mut seg).force_n;
        }
        println!(
            "{}: rolling-particle force evaluation {:.1} ns (checksum {acc:.3e})",
            m.as_str(),
            t0.elapsed().as_secs_f64() / n_eval as f64 * 1e9
        );
    }
}
