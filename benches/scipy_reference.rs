//! tribo against a straightforward scipy BDF implementation of the same
//! model (`scripts/scipy_reference.py`, what it simplifies is listed in
//! its docstring) on the paper's test 1: n_p = 30, v_T = 0.12 m/s,
//! F_g = 300 N, the example particle with the shipped FE library (paper
//! interpolation), rtol 1e-5, no particle histories, measured in one run.
//!
//! Prints each side's CPU time (tribo: the median of `REPEATS` runs,
//! default 3; Python: `time.process_time` of its one run), the ratio, and
//! the statistics of both (different random streams: compare them as
//! samples of the same model); tribo runs in both `integrator.event_steps`
//! modes (`in_step`, `exact`) with ROS2 and with `in_step` and ROS34PW2
//! (`integrator.method`). Environment: `TRAVEL` (m, default 0.5),
//! `REPEATS`, `PYTHON` (default /usr/bin/python3).
//! Run: `cargo bench --bench scipy_reference`.

use std::process::Command;
use std::time::Instant;
use tribo::curves::eval::CurveTable;
use tribo::curves::CurveLibrary;
use tribo::dynamics::{simulate, EventSteps, Method, SimConfig};

fn thread_cpu_time_s() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

fn env_f64(key: &str, default: f64) -> f64 {
    std::env::var(key)
        .ok()
        .map(|s| s.parse().unwrap_or_else(|_| panic!("{key}: a number")))
        .unwrap_or(default)
}

fn main() {
    let travel = env_f64("TRAVEL", 0.5);
    let repeats = env_f64("REPEATS", 3.0) as usize;
    let python = std::env::var("PYTHON").unwrap_or_else(|_| "/usr/bin/python3".into());
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let lib_path = root.join("results/example-particle/library.json");
    let lib = CurveLibrary::load(&lib_path).expect("shipped library");
    let table = CurveTable::new(&lib, "shipped library").expect("table");
    // tribo in both `integrator.event_steps` modes (in_step first: the
    // default) and with the third-order method.
    let mut tribo_cpu = Vec::new();
    for (events, method) in [
        (EventSteps::InStep, Method::Ros2),
        (EventSteps::Exact, Method::Ros2),
        (EventSteps::InStep, Method::Ros34pw2),
    ] {
        let mut cfg = SimConfig {
            travel_m: travel,
            event_steps: events,
            method,
            ..Default::default()
        };
        cfg.effects.particle_histories = false;
        let mut cpu = Vec::new();
        let mut wall = Vec::new();
        let mut last = None;
        for _ in 0..repeats.max(1) {
            let (t0, c0) = (Instant::now(), thread_cpu_time_s());
            let r = simulate(&cfg, &table).expect("simulate");
            cpu.push(thread_cpu_time_s() - c0);
            wall.push(t0.elapsed().as_secs_f64());
            last = Some(r);
        }
        let r = last.expect("one run");
        cpu.sort_by(f64::total_cmp);
        wall.sort_by(f64::total_cmp);
        let (tr_cpu, tr_wall) = (cpu[cpu.len() / 2], wall[wall.len() / 2]);
        let ts = &r.timeseries;
        let n = ts.fn_n.len() as f64;
        let mean = ts.fn_n.iter().sum::<f64>() / n / cfg.f_g_n;
        let hm = ts.h0_m.iter().sum::<f64>() / n;
        let hs = (ts.h0_m.iter().map(|h| (h - hm).powi(2)).sum::<f64>() / n).sqrt();
        let fs = (ts
            .fn_n
            .iter()
            .map(|f| (f / cfg.f_g_n - mean).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        let c = &r.counters;
        if tribo_cpu.is_empty() {
            println!(
                "test 1, travel {travel} m (shipped FE library, paper interpolation, rtol 1e-5, \
                 no histories)"
            );
        }
        println!(
            "tribo ({}, {}):  CPU {tr_cpu:.3} s (median of {repeats}), wall {tr_wall:.3} s; {} \
             steps, {} flips ({} in a step), {} rhs evaluations; mean F_N/F_g {mean:.5}, std \
             {fs:.4}, h0 mean {:.4} mm, std {:.1} µm",
            events.name(),
            method.name(),
            c.steps_accepted,
            c.contact_onsets + c.contact_releases,
            c.flips_in_step,
            c.rhs_evaluations,
            hm * 1e3,
            hs * 1e6
        );
        tribo_cpu.push((events, method, tr_cpu));
    }
    let out = Command::new(&python)
        .arg(root.join("scripts/scipy_reference.py"))
        .args(["--library", lib_path.to_str().expect("utf-8 path")])
        .args(["--travel", &travel.to_string()])
        .output()
        .expect("run the scipy reference (set PYTHON to a python3 with numpy and scipy)");
    if !out.status.success() {
        panic!(
            "scipy reference failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let line = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = serde_json::from_str(line.trim()).expect("JSON from the script");
    let py_cpu = v["cpu_s"].as_f64().expect("cpu_s");
    println!(
        "scipy:  CPU {py_cpu:.3} s, wall {:.3} s; {} BDF steps in {} restarts, {} flips, {} rhs \
         evaluations; mean F_N/F_g {:.5}, h0 mean {:.4} mm, std {:.1} µm",
        v["wall_s"].as_f64().unwrap_or(f64::NAN),
        v["bdf_steps"],
        v["segments"],
        v["flips"],
        v["rhs"],
        v["mean_fn_over_fg"].as_f64().unwrap_or(f64::NAN),
        v["h0_mean_mm"].as_f64().unwrap_or(f64::NAN),
        v["h0_std_um"].as_f64().unwrap_or(f64::NAN)
    );
    for (events, method, tr_cpu) in tribo_cpu {
        println!(
            "ratio scipy / tribo {}, {} (CPU): {:.0}×",
            events.name(),
            method.name(),
            py_cpu / tr_cpu
        );
    }
}
