//! Topography stamping benchmark: a synthetic test-1-like load (30
//! particles of one rock-like hull, 25 crossings of the 20 mm specimen each,
//! rolling and spinning, depths 1–20 µm, samples every 0.5 mm) on the
//! default 10 µm grid (3000 × 2000 points). Prints wall time, stamps and
//! stamped grid points per second, and A_pro/A_tot for a few accuracy
//! settings. Run: `cargo bench --bench topography` (goal: ≤ 2 s wall for the
//! default settings).

#[path = "../tests/topography_common/mod.rs"]
mod topography_common;

use std::time::Instant;
use tribo::topography::{stamp_tracks, TopographyConfig};

/// CPU time (user + system) of this process so far, s, from /proc (the
/// machine may be shared: wall time alone overstates the cost then).
fn cpu_time_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the parenthesised command name; utime and stime are the
    // 12th and 13th of them, in clock ticks (100 per second on Linux).
    let rest = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

fn main() {
    let pts = topography_common::rock(21, 120);
    let passes: usize = std::env::var("TOPO_BENCH_PASSES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(25);
    let tracks = topography_common::synthetic_passes(1, 30, passes, 0.5e-3, 1e-6, 20e-6);
    println!(
        "load: 30 particles × {passes} passes of 24 mm, {} samples, {} rayon threads",
        tracks.len(),
        rayon::current_num_threads()
    );
    // (name, resolution, substep_fraction, substep_cap_fraction)
    let settings: &[(&str, f64, f64, f64)] = &[
        ("default (10 µm, step ≤ h, cap 1/8)", 10e-6, 1.0, 0.125),
        ("cap rules off (step ≤ h only)", 10e-6, 1.0, 10.0),
        ("20 µm grid", 20e-6, 1.0, 0.125),
        ("fine steps (h/4, cap 1/16)", 10e-6, 0.25, 0.0625),
    ];
    for (i, &(name, res, f, cf)) in settings.iter().enumerate() {
        let cfg = TopographyConfig {
            resolution_m: res,
            substep_fraction: f,
            substep_cap_fraction: cf,
            ..Default::default()
        };
        let (t0, c0) = (Instant::now(), cpu_time_s());
        let map = stamp_tracks(&cfg, &pts, &tracks).expect("stamping");
        let wall = t0.elapsed().as_secs_f64();
        let cpu = cpu_time_s() - c0;
        println!(
            "{name:38}: {wall:6.3} s wall, {cpu:6.2} s CPU, {:>9} stamps, {:>11} points evaluated ({:.3e} points/s, {:.3e} stamps/s), \
             A_pro/A_tot = {:.5}, max depth = {:.2} µm",
            map.stats.n_stamps,
            map.stats.n_points_evaluated,
            map.stats.n_points_evaluated as f64 / wall,
            map.stats.n_stamps as f64 / wall,
            map.processed_fraction(),
            map.max_depth_m() * 1e6
        );
        if i == 0 {
            // The default map's files, for a look (not part of the timing).
            let dir = std::path::Path::new("target/topography-bench");
            map.write_png(&dir.join("depth.png"), "synthetic test-1-like load")
                .and_then(|_| map.write_npy(&dir.join("depth.npy")))
                .and_then(|_| map.write_vti(&dir.join("depth.vti")))
                .and_then(|_| map.write_summary_json(&dir.join("topography.json")))
                .expect("writing the bench outputs");
            println!(
                "  (wrote {}/depth.{{png,npy,vti}}, topography.json)",
                dir.display()
            );
        }
    }
}
