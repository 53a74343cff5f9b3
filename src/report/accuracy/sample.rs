//! The sample-size knob (statistical sample particles, docs/model.md §5.5):
//! one many-particle run per sample size k, its statistics and topography
//! against those of k = 1 (the exact model), and its CPU time.

use super::{rel_err, AccuracyError, KnobRow};
use crate::curves::eval::{CurveTable, InterpolationMode};
use crate::curves::CurveLibrary;
use crate::dynamics::{simulate, SimConfig};
use crate::report::stats::Summary;
use crate::topography::{stamp_tracks, DepthMap, TopographyConfig};
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

/// What one sample size gives.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SampleStats {
    /// Members per sample particle k.
    pub sample_size: usize,
    /// Moving bodies ⌈n_p / k⌉.
    pub bodies: usize,
    /// Mean h0 over the statistics window, m.
    pub h0_mean_m: f64,
    /// Standard deviation of h0, m.
    pub h0_std_m: f64,
    /// Mean F_N / F_g over the output times of the window.
    pub fn_mean_over_fg: f64,
    /// Standard deviation of F_N / F_g over the output times of the window.
    pub fn_std_over_fg: f64,
    /// Processed-area fraction of the topography (None: not stamped).
    pub processed_fraction: Option<f64>,
    /// Maximum imprint depth, m.
    pub max_depth_m: Option<f64>,
    /// Sa of the depth map about its mean plane, m.
    pub sa_m: Option<f64>,
    /// Sq of the depth map about its mean plane, m.
    pub sq_m: Option<f64>,
    /// CPU time of the dynamics run on its thread, s (wall time where the
    /// platform has no thread clock).
    pub cpu_time_s: f64,
    /// Wall time of the topography stamping (worker threads), s (0: not stamped).
    pub topography_time_s: f64,
    /// Accepted steps.
    pub steps: u64,
    /// Rejected steps (error test or non-finite state).
    pub steps_rejected: u64,
    /// Accepted steps cut short to end at a contact or hold event.
    pub steps_to_events: u64,
    /// Contact onsets + releases.
    pub flips: u64,
    /// Contact flips applied inside a step (`event_steps = "in_step"`;
    /// included in `flips`).
    pub flips_in_step: u64,
    /// Footprint entries + exits, re-entries and inlet holds.
    pub positional_events: u64,
    /// Particle (body) force evaluations.
    pub force_evaluations: u64,
    /// Of those, the grains (particles or members) looked into.
    pub grain_force_evaluations: u64,
}

/// On-CPU time of the calling thread, s (Linux schedstat; None elsewhere).
pub fn thread_cpu_time_s() -> Option<f64> {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map(|ns| ns * 1e-9)
}

/// The curve library of a grain scaled by `s` (docs/model.md §5.2, the
/// law of [`crate::curves::eval::similarity_scaling_eq52`]): forces × s²,
/// h_p, Δz1, Δz2 and h × s.
pub fn scaled_library(lib: &CurveLibrary, s: f64) -> CurveLibrary {
    let mut out = lib.clone();
    for f in out.force_grid_n.iter_mut() {
        *f *= s * s;
    }
    for o in out.orientations.iter_mut() {
        o.h_p_m *= s;
        for v in o
            .dz1_m
            .iter_mut()
            .chain(o.dz2_m.iter_mut())
            .chain(o.h_m.iter_mut())
        {
            *v *= s;
        }
    }
    out
}

/// Sa and Sq of a depth map about its mean plane, m (the surface height
/// is −depth at every grid point).
pub fn roughness_sa_sq_m(map: &DepthMap) -> (f64, f64) {
    let n = map.depth_m.len().max(1) as f64;
    let mean = map.depth_m.iter().map(|&d| d as f64).sum::<f64>() / n;
    let (mut sa, mut sq) = (0.0, 0.0);
    for &d in &map.depth_m {
        let e = d as f64 - mean;
        sa += e.abs();
        sq += e * e;
    }
    (sa / n, (sq / n).sqrt())
}

/// Runs `cfg` at sample size `k` on `table` and, with `topography` (grid
/// and the hull vertices of the grain, body frame, m), stamps its tracks
/// after the settling travel.
pub fn run_sample_size(
    cfg: &SimConfig,
    k: usize,
    table: &CurveTable,
    topography: Option<(&TopographyConfig, &[Point3<f64>])>,
) -> Result<SampleStats, AccuracyError> {
    let stage = |reason: String| AccuracyError::Stage {
        knob: "sample size".into(),
        reason,
    };
    let mut c = cfg.clone();
    c.sample_size = k;
    c.effects.particle_histories = topography.is_some();
    let wall = std::time::Instant::now();
    let cpu0 = thread_cpu_time_s();
    let r = simulate(&c, table).map_err(|e| stage(format!("dynamics at k = {k}: {e}")))?;
    let cpu = match (cpu0, thread_cpu_time_s()) {
        (Some(a), Some(b)) => b - a,
        _ => wall.elapsed().as_secs_f64(),
    };
    let i0 = r.stats_start_index.min(r.timeseries.t_s.len());
    let h = Summary::of(&r.timeseries.h0_m[i0..]);
    let f = Summary::of(&r.timeseries.fn_n[i0..]);
    let mut st = SampleStats {
        sample_size: k,
        bodies: c.n_bodies(),
        h0_mean_m: h.map_or(f64::NAN, |s| s.mean),
        h0_std_m: h.map_or(f64::NAN, |s| s.std),
        fn_mean_over_fg: f.map_or(f64::NAN, |s| s.mean) / c.f_g_n,
        fn_std_over_fg: f.map_or(f64::NAN, |s| s.std) / c.f_g_n,
        processed_fraction: None,
        max_depth_m: None,
        sa_m: None,
        sq_m: None,
        cpu_time_s: cpu,
        topography_time_s: 0.0,
        steps: r.counters.steps_accepted,
        steps_rejected: r.counters.steps_rejected,
        steps_to_events: r.counters.steps_to_events,
        flips: r.counters.contact_onsets + r.counters.contact_releases,
        flips_in_step: r.counters.flips_in_step,
        positional_events: r.counters.footprint_entries
            + r.counters.footprint_exits
            + r.counters.reentries
            + r.counters.inlet_holds,
        force_evaluations: r.counters.particle_force_evaluations,
        grain_force_evaluations: r.counters.grain_force_evaluations,
    };
    if let Some((tc, hull)) = topography {
        let t_settle = c.settle_travel_m / c.v_t_m_per_s;
        let tracks: Vec<_> = crate::dynamics::output::tracks(&r)
            .into_iter()
            .filter(|s| s.t_s >= t_settle)
            .collect();
        // The stamping runs on worker threads: its wall time is the cost seen.
        let wall = std::time::Instant::now();
        let map = stamp_tracks(tc, hull, &tracks)
            .map_err(|e| stage(format!("topography at k = {k}: {e}")))?;
        st.topography_time_s = wall.elapsed().as_secs_f64();
        let (sa, sq) = roughness_sa_sq_m(&map);
        st.processed_fraction = Some(map.processed_fraction());
        st.max_depth_m = Some(map.max_depth_m());
        st.sa_m = Some(sa);
        st.sq_m = Some(sq);
    }
    Ok(st)
}

/// The errors of `s` against the reference `r` (k = 1): relative errors of
/// mean h0, std h0, processed fraction, max depth, Sa, Sq, the absolute
/// error of mean F_N/F_g and the relative error of std F_N. Missing
/// topography counts as 0.
pub fn sample_errors(s: &SampleStats, r: &SampleStats) -> [f64; 8] {
    let opt = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) => rel_err(a, b),
        _ => 0.0,
    };
    [
        rel_err(s.h0_mean_m, r.h0_mean_m),
        rel_err(s.h0_std_m, r.h0_std_m),
        (s.fn_mean_over_fg - r.fn_mean_over_fg).abs(),
        opt(s.processed_fraction, r.processed_fraction),
        opt(s.max_depth_m, r.max_depth_m),
        opt(s.sa_m, r.sa_m),
        opt(s.sq_m, r.sq_m),
        rel_err(s.fn_std_over_fg, r.fn_std_over_fg),
    ]
}

/// Rows of the sample-size knob; k = 1 (the smallest k given) is the
/// reference. The error is the largest of [`sample_errors`]; the time the
/// dynamics' CPU time plus the stamping's wall time.
pub fn sample_size_rows(runs: &[SampleStats], scene: &str) -> Vec<KnobRow> {
    let Some(reference) = runs.iter().min_by_key(|s| s.sample_size).copied() else {
        return Vec::new();
    };
    let mut sorted = runs.to_vec();
    sorted.sort_by_key(|s| std::cmp::Reverse(s.sample_size));
    sorted
        .iter()
        .map(|s| {
            let e = sample_errors(s, &reference);
            let topo = match (s.processed_fraction, s.max_depth_m, s.sa_m, s.sq_m) {
                (Some(a), Some(d), Some(sa), Some(sq)) => format!(
                    ", processed {:.3} % (err {:.1e}), max depth {:.3} µm (err {:.1e}), Sa {:.4} µm (err {:.1e}), Sq {:.4} µm (err {:.1e})",
                    a * 100.0,
                    e[3],
                    d * 1e6,
                    e[4],
                    sa * 1e6,
                    e[5],
                    sq * 1e6,
                    e[6]
                ),
                _ => String::new(),
            };
            KnobRow {
                knob: "sample size".into(),
                setting: format!("k = {} ({} bodies)", s.sample_size, s.bodies),
                error: Some(e.iter().copied().fold(0.0, f64::max)),
                error_measure:
                    "max of rel. errors of mean h0, std h0, std F_N, topography; abs. error of mean F_N/F_g"
                        .into(),
                wall_time_s: Some(s.cpu_time_s + s.topography_time_s),
                note: format!(
                    "{scene}; time: dynamics {:.3} s CPU + topography {:.3} s wall; mean h0 {:.5} mm (err {:.1e}), std h0 {:.3} µm (err {:.1e}), mean F_N/F_g {:.4} (err {:.1e}), std F_N/F_g {:.4} (err {:.1e}){topo}; {} steps ({} ended at an event), {} flips ({} inside a step), {} positional events, {} grains looked into",
                    s.cpu_time_s,
                    s.topography_time_s,
                    s.h0_mean_m * 1e3,
                    e[0],
                    s.h0_std_m * 1e6,
                    e[1],
                    s.fn_mean_over_fg,
                    e[2],
                    s.fn_std_over_fg,
                    e[7],
                    s.steps,
                    s.steps_to_events,
                    s.flips,
                    s.flips_in_step,
                    s.positional_events,
                    s.grain_force_evaluations
                ),
            }
        })
        .collect()
}

/// The many-particle scene of the knob: `base` (test 1's geometry) with
/// `n_p` grains scaled by `s = (30 / n_p)^{1/2}` (the area the grains
/// cover stays test 1's; docs/validation/scaling.md), initial gap 3.9 mm·s.
/// Returns the configuration, the table of the scaled grain and s.
pub fn many_particle_scene(
    base: &SimConfig,
    n_p: usize,
    lib: &CurveLibrary,
    label: &str,
    mode: InterpolationMode,
    hull_vertices_body_m: &[Point3<f64>],
) -> Result<(SimConfig, CurveTable, f64), AccuracyError> {
    let s = (30.0 / n_p as f64).sqrt();
    let cfg = SimConfig {
        n_particles: n_p,
        h0_initial_m: 3.9e-3 * s,
        ..base.clone()
    };
    let scaled = scaled_library(lib, s);
    let hull = match mode {
        InterpolationMode::Paper => None,
        InterpolationMode::ExactHeight => {
            let v: Vec<Point3<f64>> = hull_vertices_body_m
                .iter()
                .map(|p| Point3::from(p.coords * s))
                .collect();
            Some(
                crate::particle::convex::ConvexSupport::new(&v).map_err(|e| {
                    AccuracyError::Stage {
                        knob: "sample size".into(),
                        reason: format!("hull of the scaled grain: {e}"),
                    }
                })?,
            )
        }
    };
    let table =
        CurveTable::with_mode(&scaled, label, mode, hull).map_err(|e| AccuracyError::Stage {
            knob: "sample size".into(),
            reason: e.to_string(),
        })?;
    Ok((cfg, table, s))
}
