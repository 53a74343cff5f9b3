//! Outputs of a dynamics run (docs/model.md §2.4): `timeseries.csv`,
//! `particles.npy` + `particles.json` (per-particle histories),
//! `summary.json` (statistics, checks, counters, provenance) and
//! `timeseries.png`; and the tracks for the topography stage ([`tracks`]).
//!
//! `particles.npy` is a float64 array of shape (n_samples, 20) in long
//! format, time-major; the columns are listed in `particles.json`
//! (`t_s, particle, x_m, y_m, r_x, r_y, r_z, R00 … R22, lambda, f_n, dz2_m`
//! with R row-major). In Python: `np.load("particles.npy")`.

use super::sim::{Counters, MomentumCheck, ParticleSample, SimResult};
use super::{DynamicsError, SimConfig};
use crate::topography::TrackSample;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Column names of `particles.npy`.
pub const HISTORY_COLUMNS: [&str; 20] = [
    "t_s", "particle", "x_m", "y_m", "r_x", "r_y", "r_z", "R00", "R01", "R02", "R10", "R11", "R12",
    "R20", "R21", "R22", "lambda", "f_n", "f_load_n", "dz2_m",
];

/// Extra columns of `particles.npy` in a run with several kinds or a size
/// distribution (after [`HISTORY_COLUMNS`]): the kind index and the grain
/// scale s against the kind's library particle (docs/model.md §5.2, §5.3).
pub const MIXTURE_HISTORY_COLUMNS: [&str; 2] = ["kind", "scale"];

/// Per-kind part of `summary.json` (docs/model.md §5.3), over the
/// statistics window.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct KindSummary {
    /// Kind name.
    pub name: String,
    /// Number fraction asked for.
    pub fraction: f64,
    /// Particles of this kind (fraction actually used: n / n_p).
    pub n_particles: usize,
    /// Size distribution (`single`, `lognormal`, `table`).
    pub size_distribution: String,
    /// Equivalent-volume diameter of the kind's library particle, m.
    pub reference_size_m: f64,
    /// Statistics of the drawn sizes (initial and re-entry), m.
    pub drawn_sizes: crate::particle::size::SizeStats,
    /// Time-mean of this kind's Σ F_k, N.
    pub mean_fn_n: f64,
    /// Its share of the time-mean total F_N (the shares sum to 1).
    pub fn_share: f64,
}

/// Statistics of one quantity over the uniformly spaced output times.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Stats {
    /// Number of samples.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Standard deviation.
    pub std: f64,
    /// Minimum.
    pub min: f64,
    /// Maximum.
    pub max: f64,
    /// Percentiles 1, 5, 50, 95, 99 (linear interpolation).
    pub p1: f64,
    /// 5th percentile.
    pub p5: f64,
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Histogram bin edges (41 edges, 40 bins between min and max).
    pub histogram_edges: Vec<f64>,
    /// Probability density per bin (integrates to 1).
    pub histogram_density: Vec<f64>,
    /// Gaussian kernel density estimate (Silverman bandwidth): points.
    pub kde_x: Vec<f64>,
    /// KDE density at `kde_x`.
    pub kde_density: Vec<f64>,
    /// KDE bandwidth.
    pub kde_bandwidth: f64,
    /// How the KDE was built: `gaussian` (over the whole sample) or
    /// `gaussian_reflected_at_0_positive_part` (non-negative quantities:
    /// the KDE covers only the values > 0, starts at 0 and integrates to
    /// `1 − zero_fraction`).
    pub kde_method: String,
    /// Non-negative quantities: share of samples exactly at 0 (for F_N: no
    /// particle loaded, loss of contact); `null` otherwise.
    pub zero_fraction: Option<f64>,
}

/// [`stats`] of a non-negative quantity with a point mass at 0 (F_N): the
/// KDE is [`crate::report::stats::density_with_zero_atom`] (values > 0,
/// reflected at 0) and `zero_fraction` holds the mass at 0.
pub fn stats_nonnegative(v: &[f64]) -> Stats {
    let mut s = stats(v);
    if let Some(d) = crate::report::stats::density_with_zero_atom(v, 100) {
        s.kde_x = d.x;
        s.kde_density = d.density;
        s.kde_bandwidth = d.bandwidth;
        s.kde_method = "gaussian_reflected_at_0_positive_part".into();
        s.zero_fraction = Some(d.zero_fraction);
    }
    s
}

/// Statistics of `v` (empty input gives NaNs).
pub fn stats(v: &[f64]) -> Stats {
    let n = v.len();
    let mut s: Vec<f64> = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let mean = v.iter().sum::<f64>() / n as f64;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n.max(2) - 1) as f64;
    let std = var.sqrt();
    let pct = |p: f64| -> f64 {
        if n == 0 {
            return f64::NAN;
        }
        let x = p / 100.0 * (n - 1) as f64;
        let i = x.floor() as usize;
        let j = (i + 1).min(n - 1);
        s[i] + (x - i as f64) * (s[j] - s[i])
    };
    let (min, max) = (
        s.first().copied().unwrap_or(f64::NAN),
        s.last().copied().unwrap_or(f64::NAN),
    );
    let nb = 40;
    let width = if max > min {
        (max - min) / nb as f64
    } else {
        1.0
    };
    let edges: Vec<f64> = (0..=nb).map(|i| min + width * i as f64).collect();
    let mut counts = vec![0usize; nb];
    for &x in v {
        let i = (((x - min) / width) as usize).min(nb - 1);
        counts[i] += 1;
    }
    let density = counts
        .iter()
        .map(|&c| c as f64 / (n as f64 * width))
        .collect();
    let iqr = pct(75.0) - pct(25.0);
    let spread = std.min(if iqr > 0.0 { iqr / 1.34 } else { std });
    let bw = (0.9 * spread * (n as f64).powf(-0.2)).max(1e-300);
    let nk = 100;
    let (lo, hi) = (min - 3.0 * bw, max + 3.0 * bw);
    let kde_x: Vec<f64> = (0..nk)
        .map(|i| lo + (hi - lo) * i as f64 / (nk - 1) as f64)
        .collect();
    let norm = 1.0 / (n as f64 * bw * (2.0 * std::f64::consts::PI).sqrt());
    let kde_density = kde_x
        .iter()
        .map(|&x| {
            v.iter()
                .map(|&xi| (-0.5 * ((x - xi) / bw).powi(2)).exp())
                .sum::<f64>()
                * norm
        })
        .collect();
    Stats {
        n,
        mean,
        std,
        min,
        max,
        p1: pct(1.0),
        p5: pct(5.0),
        p50: pct(50.0),
        p95: pct(95.0),
        p99: pct(99.0),
        histogram_edges: edges,
        histogram_density: density,
        kde_x,
        kde_density,
        kde_bandwidth: bw,
        kde_method: "gaussian".into(),
        zero_fraction: None,
    }
}

/// Inputs and versions recorded in the summary.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RunProvenance {
    /// The curve library file (or a description of a generated one).
    pub library: String,
    /// SHA-256 of the library file (`util::sha256_hex`).
    pub library_sha256: String,
    /// `provenance.source` of the library (`fe` or `analytic`).
    pub library_source: String,
    /// Description of the library.
    pub library_description: String,
    /// How h*(F) was interpolated over orientation (`paper`, docs/model.md §1.4, or
    /// `exact_height`, §5.1).
    pub interpolation: crate::curves::eval::InterpolationMode,
    /// Random seed.
    pub seed: u64,
    /// tribo version.
    pub tribo_version: String,
    /// The command line or caller.
    pub command: String,
}

/// The content of `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Format tag.
    pub format: String,
    /// The full configuration.
    pub config: SimConfig,
    /// Statistics window start, s.
    pub stats_t_start_s: f64,
    /// F_N statistics over the output times, N (density of F_N > 0 plus
    /// the share of time at F_N = 0, see [`stats_nonnegative`]).
    pub fn_n: Stats,
    /// h0 statistics, m.
    pub h0_m: Stats,
    /// ḣ0 statistics, m/s.
    pub h0dot_m_per_s: Stats,
    /// Number of loaded particles: mean.
    pub n_loaded_mean: f64,
    /// Mean F_N / F_g from the output samples.
    pub mean_fn_over_fg_samples: f64,
    /// Mean F_N / F_g from the quadrature state (statistics window).
    pub mean_fn_over_fg_quadrature: f64,
    /// Momentum balance over the whole run.
    pub momentum_check: MomentumCheck,
    /// Momentum balance over the statistics window.
    pub momentum_check_window: MomentumCheck,
    /// Counters (steps, events, redraws, extrapolations).
    pub counters: Counters,
    /// Physical sanity flags and their figures.
    pub sanity: Sanity,
    /// Per kind (only in a run with several kinds or a size distribution).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kinds: Option<Vec<KindSummary>>,
    /// Inputs and versions.
    pub provenance: RunProvenance,
    /// Wall time of the simulation, s. Not part of `summary.json` (which
    /// is byte-identical for the same inputs): written to `timings.json`.
    #[serde(skip)]
    pub wall_time_s: f64,
}

/// Name of the file that holds a run's wall times (kept out of the
/// deterministic results files).
pub const TIMINGS_FILE: &str = "timings.json";

/// Per kind (only in a run with several kinds or a size distribution):
/// counts, drawn sizes and the time-mean force of each kind over the
/// statistics window.
pub fn kind_summaries(result: &SimResult) -> Option<Vec<KindSummary>> {
    let ts = &result.timeseries;
    let i0 = result.stats_start_index.min(ts.t_s.len().saturating_sub(1));
    result.mixture.as_ref().map(|m| {
        let means: Vec<f64> = m
            .fn_by_kind_n
            .iter()
            .map(|f| {
                let w = &f[i0.min(f.len())..];
                w.iter().sum::<f64>() / w.len().max(1) as f64
            })
            .collect();
        let total: f64 = means.iter().sum();
        m.kinds
            .iter()
            .zip(&means)
            .map(|(k, &mean)| KindSummary {
                name: k.name.clone(),
                fraction: k.fraction,
                n_particles: k.n_particles,
                size_distribution: k.size_distribution.clone(),
                reference_size_m: k.reference_size_m,
                drawn_sizes: k.drawn_sizes,
                mean_fn_n: mean,
                fn_share: if total > 0.0 { mean / total } else { 0.0 },
            })
            .collect()
    })
}

/// Builds the summary of a run.
pub fn summary(result: &SimResult, provenance: RunProvenance) -> Summary {
    let ts = &result.timeseries;
    let i0 = result.stats_start_index.min(ts.t_s.len().saturating_sub(1));
    let fn_s = stats_nonnegative(&ts.fn_n[i0..]);
    let n_loaded_mean =
        ts.n_loaded[i0..].iter().map(|&x| x as f64).sum::<f64>() / (ts.t_s.len() - i0) as f64;
    let fg = result.config.f_g_n;
    let kinds = kind_summaries(result);
    Summary {
        kinds,
        format: "tribo-dynamics-summary/1".into(),
        config: result.config.clone(),
        stats_t_start_s: ts.t_s[i0],
        mean_fn_over_fg_samples: fn_s.mean / fg,
        mean_fn_over_fg_quadrature: result.momentum_window.mean_fn_quadrature_n / fg,
        fn_n: fn_s,
        h0_m: stats(&ts.h0_m[i0..]),
        h0dot_m_per_s: stats(&ts.h0dot_m_per_s[i0..]),
        n_loaded_mean,
        momentum_check: result.momentum.clone(),
        momentum_check_window: result.momentum_window.clone(),
        counters: result.counters.clone(),
        sanity: sanity(result),
        provenance,
        wall_time_s: result.wall_time_s,
    }
}

/// Which physical sanity check a run failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SanityKind {
    /// No particle ever carried the specimen.
    NoContact,
    /// Too many loaded force evaluations beyond the library's force range.
    Extrapolation,
    /// Part of the specimen footprint lies outside the particle sector.
    FootprintOutsideSector,
}

/// One raised sanity flag.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SanityFlag {
    /// The check.
    pub kind: SanityKind,
    /// What happened, with the figures and what to do.
    pub message: String,
}

/// The physical sanity checks of a run (`summary.json` → `sanity`): the
/// figures behind every check and the flags raised. A flagged run is still
/// written; `--strict` turns flags into a non-zero exit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sanity {
    /// Flags raised (empty: every check passed).
    pub flags: Vec<SanityFlag>,
    /// Time of the first particle contact, s (None: never).
    pub first_contact_t_s: Option<f64>,
    /// Time of the statistics window with no loaded particle, s.
    pub time_without_contact_s: f64,
    /// The same as a share of the statistics window.
    pub time_without_contact_fraction: f64,
    /// Loaded particle-force evaluations (F_load > 0).
    pub loaded_force_evaluations: u64,
    /// Of these, beyond the library's last force point.
    pub extrapolated_evaluations: u64,
    /// extrapolated / loaded evaluations (0 without loaded evaluations).
    pub extrapolated_fraction: f64,
    /// Threshold of `extrapolated_fraction`.
    pub max_extrapolated_fraction: f64,
    /// Largest loading force of one particle at an output time, N.
    pub max_particle_f_load_n: f64,
    /// Share of the specimen footprint area outside the particle sector.
    pub uncovered_footprint_fraction: f64,
    /// Threshold of `uncovered_footprint_fraction`.
    pub max_uncovered_footprint_fraction: f64,
}

impl Sanity {
    /// The flags' messages, one line each.
    pub fn messages(&self) -> Vec<String> {
        self.flags.iter().map(|f| f.message.clone()).collect()
    }
}

/// Share of the specimen footprint (|x| ≤ W/2, |y| ≤ L/2) outside the
/// annular particle sector, by the midpoint rule on a 400 × 400 grid.
pub fn uncovered_footprint_fraction(cfg: &SimConfig) -> f64 {
    let n = 400;
    let (w, l) = (cfg.specimen_width_x_m, cfg.specimen_length_y_m);
    let [xc, yc] = cfg.disc_centre_m;
    let mut outside = 0usize;
    for i in 0..n {
        let x = -0.5 * w + w * (i as f64 + 0.5) / n as f64;
        for j in 0..n {
            let y = -0.5 * l + l * (j as f64 + 0.5) / n as f64;
            let (dx, dy) = (x - xc, y - yc);
            let rho = dx.hypot(dy);
            let theta = dy.atan2(dx);
            let inside = rho >= cfg.sector_r_min_m
                && rho <= cfg.sector_r_max_m
                && theta >= cfg.sector_theta_min_rad
                && theta <= cfg.sector_theta_max_rad;
            if !inside {
                outside += 1;
            }
        }
    }
    outside as f64 / (n * n) as f64
}

/// The physical sanity checks of a run: no contact at all, extrapolation
/// beyond the library on more than `sanity.max_extrapolated_fraction` of
/// the loaded force evaluations, a footprint share above
/// `sanity.max_uncovered_footprint_fraction` outside the particle sector.
pub fn sanity(result: &SimResult) -> Sanity {
    let cfg = &result.config;
    let c = &result.counters;
    let ts = &result.timeseries;
    let i0 = result.stats_start_index.min(ts.t_s.len());
    let n_window = ts.n_loaded.len() - i0;
    let n_free = ts.n_loaded[i0..].iter().filter(|&&n| n == 0).count();
    let free_fraction = if n_window > 0 {
        n_free as f64 / n_window as f64
    } else {
        0.0
    };
    let window_s = ts.t_s.last().copied().unwrap_or(0.0) - ts.t_s.get(i0).copied().unwrap_or(0.0);
    let extrapolated_fraction = if c.loaded_force_evaluations > 0 {
        c.extrapolated_evaluations as f64 / c.loaded_force_evaluations as f64
    } else {
        0.0
    };
    let uncovered = uncovered_footprint_fraction(cfg);
    let lim = &cfg.sanity;
    let mut flags = Vec::new();
    let no_contact = c.first_contact_t_s.is_none() && c.loaded_force_evaluations == 0;
    if no_contact {
        flags.push(SanityFlag {
            kind: SanityKind::NoContact,
            message: format!(
                "no particle touched the specimen in {:.4} s: it fell from h0 = {:.4e} m to \
                 {:.4e} m without contact; lower tribometer.h0_initial_m, raise travel_m or \
                 check the sector",
                cfg.duration_s(),
                cfg.h0_initial_m,
                ts.h0_m.last().copied().unwrap_or(f64::NAN)
            ),
        });
    }
    if extrapolated_fraction > lim.max_extrapolated_fraction {
        flags.push(SanityFlag {
            kind: SanityKind::Extrapolation,
            message: format!(
                "{:.2} % of the loaded force evaluations ({} of {}) lay beyond the curve \
                 library's last force point (sanity.max_extrapolated_fraction = {} %); the \
                 largest particle load was {:.4e} N: use a library with a higher force target, \
                 more particles or a lower F_g",
                100.0 * extrapolated_fraction,
                c.extrapolated_evaluations,
                c.loaded_force_evaluations,
                100.0 * lim.max_extrapolated_fraction,
                c.max_particle_f_load_unweighted_n
            ),
        });
    }
    if uncovered > lim.max_uncovered_footprint_fraction {
        flags.push(SanityFlag {
            kind: SanityKind::FootprintOutsideSector,
            message: format!(
                "{:.2} % of the specimen footprint lies outside the particle sector (ρ ∈ [{}, \
                 {}] m, θ ∈ [{}, {}] rad about ({}, {}) m), where no particle ever passes \
                 (sanity.max_uncovered_footprint_fraction = {} %); widen the sector or move the \
                 disc centre",
                100.0 * uncovered,
                cfg.sector_r_min_m,
                cfg.sector_r_max_m,
                cfg.sector_theta_min_rad,
                cfg.sector_theta_max_rad,
                cfg.disc_centre_m[0],
                cfg.disc_centre_m[1],
                100.0 * lim.max_uncovered_footprint_fraction
            ),
        });
    }
    Sanity {
        flags,
        first_contact_t_s: c.first_contact_t_s,
        time_without_contact_s: free_fraction * window_s,
        time_without_contact_fraction: free_fraction,
        loaded_force_evaluations: c.loaded_force_evaluations,
        extrapolated_evaluations: c.extrapolated_evaluations,
        extrapolated_fraction,
        max_extrapolated_fraction: lim.max_extrapolated_fraction,
        max_particle_f_load_n: c.max_particle_f_load_unweighted_n,
        uncovered_footprint_fraction: uncovered,
        max_uncovered_footprint_fraction: lim.max_uncovered_footprint_fraction,
    }
}

/// The per-particle history as topography tracks (all samples of particle
/// 0 in time order, then particle 1, …; loaded or not).
pub fn tracks(result: &SimResult) -> Vec<TrackSample> {
    let mut v: Vec<TrackSample> = result
        .histories
        .iter()
        .map(|s: &ParticleSample| TrackSample {
            t_s: s.t_s,
            particle: s.particle,
            centre_world_m: [s.x_m, s.y_m],
            rot_body_to_world: s.rot_body_to_world,
            dz2_m: s.dz2_m,
        })
        .collect();
    v.sort_by(|a, b| a.particle.cmp(&b.particle).then(a.t_s.total_cmp(&b.t_s)));
    v
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> DynamicsError + '_ {
    move |source| crate::util::OutputFileError::io(path)(source).into()
}

/// Serialises a 2-D float64 array (`n_rows` × `n_cols`, row-major) as
/// NumPy `.npy` ([`crate::util::npy_bytes`]).
pub fn npy_bytes(data: &[f64], n_rows: usize, n_cols: usize) -> Vec<u8> {
    crate::util::npy_bytes(data, &[n_rows as u64, n_cols as u64])
}

/// Writes every output of `result` into `dir` (created): timeseries.csv,
/// particles.npy + particles.json (when histories are on), summary.json,
/// timeseries.png. Returns the summary. Same as
/// [`write_outputs_with`]`(…, plots = true)`.
pub fn write_outputs(
    result: &SimResult,
    dir: &Path,
    provenance: RunProvenance,
) -> Result<Summary, DynamicsError> {
    write_outputs_with(result, dir, provenance, true)
}

/// [`write_outputs`] with the plot optional: `plots = false` skips
/// timeseries.png (batch runs over many seeds); every other file is written.
pub fn write_outputs_with(
    result: &SimResult,
    dir: &Path,
    provenance: RunProvenance,
    plots: bool,
) -> Result<Summary, DynamicsError> {
    let files = OutputFiles {
        histories: result.config.effects.particle_histories,
        plots,
    };
    write_selected_outputs(result, dir, provenance, files).map(|(s, _)| s)
}

/// Which of the optional output files [`write_selected_outputs`] writes
/// (`timeseries.csv` and `summary.json` are always written).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OutputFiles {
    /// `particles.npy` + `particles.json` (needs recorded histories; a run
    /// may record them for the topography tracks without asking for the files).
    pub histories: bool,
    /// `timeseries.png`.
    pub plots: bool,
}

/// Writes `timeseries.csv`, `summary.json` and the optional files chosen by
/// `files` into `dir` (created). Returns the summary and the paths written,
/// in writing order.
pub fn write_selected_outputs(
    result: &SimResult,
    dir: &Path,
    provenance: RunProvenance,
    files: OutputFiles,
) -> Result<(Summary, Vec<PathBuf>), DynamicsError> {
    let mut written = Vec::new();
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let ts = &result.timeseries;
    let mut csv = String::with_capacity(ts.t_s.len() * 80);
    csv.push_str("t_s,h0_m,h0dot_m_per_s,fn_n,n_loaded");
    if let Some(m) = &result.mixture {
        for k in &m.kinds {
            csv.push_str(&format!(",fn_{}_n", k.name));
        }
    }
    csv.push('\n');
    for i in 0..ts.t_s.len() {
        csv.push_str(&format!(
            "{:.9e},{:.12e},{:.9e},{:.9e},{}",
            ts.t_s[i], ts.h0_m[i], ts.h0dot_m_per_s[i], ts.fn_n[i], ts.n_loaded[i]
        ));
        if let Some(m) = &result.mixture {
            for f in &m.fn_by_kind_n {
                csv.push_str(&format!(",{:.9e}", f[i]));
            }
        }
        csv.push('\n');
    }
    let p = dir.join("timeseries.csv");
    crate::util::atomic_write(&p, csv.as_bytes()).map_err(io_err(&p))?;
    written.push(p);

    if files.histories {
        let mixed = result.mixture.is_some();
        let mut columns: Vec<&str> = HISTORY_COLUMNS.to_vec();
        if mixed {
            columns.extend(MIXTURE_HISTORY_COLUMNS);
        }
        let nc = columns.len();
        let mut data = Vec::with_capacity(result.histories.len() * nc);
        for s in &result.histories {
            data.extend_from_slice(&[s.t_s, s.particle as f64, s.x_m, s.y_m]);
            data.extend_from_slice(&s.r_body);
            for i in 0..3 {
                for j in 0..3 {
                    data.push(s.rot_body_to_world[(i, j)]);
                }
            }
            data.extend_from_slice(&[s.lambda, s.f_n, s.f_load_n, s.dz2_m]);
            if mixed {
                data.extend_from_slice(&[s.kind as f64, s.scale]);
            }
        }
        let p = dir.join("particles.npy");
        crate::util::atomic_write(&p, &npy_bytes(&data, result.histories.len(), nc))
            .map_err(io_err(&p))?;
        written.push(p);
        let p = dir.join("particles.json");
        let meta = serde_json::json!({
            "format": "tribo-particle-histories/1",
            "file": "particles.npy",
            "layout": "long format, time-major: one row per (output time, particle)",
            "columns": columns,
            "units": "SI (s, m, N); R = rotation body -> world, row-major; r = R^T e_z (body frame)",
            "n_particles": result.config.n_particles,
            "n_rows": result.histories.len(),
            "load_in_python": "np.load('particles.npy')",
        });
        crate::util::atomic_write_json(&p, &meta).map_err(io_err(&p))?;
        written.push(p);
    }
    let s = summary(result, provenance);
    let p = dir.join("summary.json");
    crate::util::atomic_write_json(&p, &s).map_err(io_err(&p))?;
    written.push(p);
    let p = dir.join(TIMINGS_FILE);
    let timings = serde_json::json!({
        "format": "tribo-timings/1",
        "dynamics_wall_time_s": s.wall_time_s,
    });
    crate::util::atomic_write_json(&p, &timings).map_err(io_err(&p))?;
    written.push(p);
    if files.plots {
        let p = dir.join("timeseries.png");
        written.extend(plot_timeseries(result, &p)?);
    }
    Ok((s, written))
}

/// Number of particles drawn as individual traces in `timeseries.png` (the
/// most loaded by time-mean q·F_load); the others form one grey band.
pub const TRACED_PARTICLES: usize = 5;

/// Draws `timeseries.png` and `timeseries.svg` (see [`TimeseriesFigure`]).
pub fn plot_timeseries(result: &SimResult, path: &Path) -> Result<[PathBuf; 2], DynamicsError> {
    crate::report::plot::write_figure(&TimeseriesFigure { result }, path).map_err(|e| {
        DynamicsError::from(match e {
            crate::report::plot::FigureError::Io { path, source } => {
                crate::util::OutputFileError::Io { path, source }
            }
            crate::report::plot::FigureError::Draw { path, reason } => {
                crate::util::OutputFileError::Plot { path, reason }
            }
        })
    })
}

/// The time histories of a run, one panel each: total force F_N with F_g and
/// its window mean, the forces of the [`TRACED_PARTICLES`] most loaded
/// particles (q·F_load) over a grey band holding all others, the number of
/// loaded particles, h0 and ḣ0. The title carries the run's parameters; the
/// statistics window start is marked.
pub struct TimeseriesFigure<'a> {
    /// The run.
    pub result: &'a SimResult,
}

/// Min–max decimation of a time series to about `2·n_bins` points: each of
/// `n_bins` equal slices keeps its smallest and largest value (in time
/// order), so spikes survive thinning.
pub fn decimate_min_max(pts: &[(f64, f64)], n_bins: usize) -> Vec<(f64, f64)> {
    if pts.len() <= 2 * n_bins.max(1) {
        return pts.to_vec();
    }
    let per = pts.len().div_ceil(n_bins);
    let mut out = Vec::with_capacity(2 * n_bins + 2);
    for chunk in pts.chunks(per) {
        let lo = chunk.iter().min_by(|a, b| a.1.total_cmp(&b.1)).copied();
        let hi = chunk.iter().max_by(|a, b| a.1.total_cmp(&b.1)).copied();
        if let (Some(lo), Some(hi)) = (lo, hi) {
            if lo.0 <= hi.0 {
                out.extend([lo, hi]);
            } else {
                out.extend([hi, lo]);
            }
        }
    }
    out
}

/// The particles ranked by time-mean specimen force q·F_load (largest first)
/// and, per particle, its (t, q·F_load) samples.
fn particle_traces(result: &SimResult) -> (Vec<usize>, Vec<Vec<(f64, f64)>>) {
    let np = result.config.n_particles;
    let mut per: Vec<Vec<(f64, f64)>> = vec![Vec::new(); np];
    for s in &result.histories {
        if s.particle < np {
            per[s.particle].push((s.t_s, s.f_n));
        }
    }
    let mean = |v: &Vec<(f64, f64)>| v.iter().map(|p| p.1).sum::<f64>() / v.len().max(1) as f64;
    let mut order: Vec<usize> = (0..np).filter(|&k| !per[k].is_empty()).collect();
    order.sort_by(|&a, &b| mean(&per[b]).total_cmp(&mean(&per[a])).then(a.cmp(&b)));
    (order, per)
}

/// Colours of the traced particles (colour-blind-safe Okabe–Ito).
const TRACE_COLOURS: [plotters::style::RGBColor; 5] = [
    plotters::style::RGBColor(0, 114, 178),
    plotters::style::RGBColor(213, 94, 0),
    plotters::style::RGBColor(0, 158, 115),
    plotters::style::RGBColor(204, 121, 167),
    plotters::style::RGBColor(230, 159, 0),
];

/// A time-series chart.
type TimeChart<'a, DB> = plotters::prelude::ChartContext<
    'a,
    DB,
    plotters::prelude::Cartesian2d<
        plotters::coord::types::RangedCoordf64,
        plotters::coord::types::RangedCoordf64,
    >,
>;

/// A chart over t ∈ [0, t_end] with the time-series panels' caption,
/// margins and label areas.
fn time_chart<'a, DB: plotters::prelude::DrawingBackend>(
    area: &'a plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    caption: &str,
    t_end: f64,
    y: std::ops::Range<f64>,
) -> Result<TimeChart<'a, DB>, String> {
    use crate::report::plot::{msg, CAPTION_PX};
    plotters::prelude::ChartBuilder::on(area)
        .caption(caption, ("sans-serif", CAPTION_PX))
        .margin(12)
        .x_label_area_size(60)
        .y_label_area_size(110)
        .build_cartesian_2d(0.0..t_end, y)
        .map_err(msg)
}

/// The time-series panels' mesh: the t axis, `y_desc`, fonts and grid
/// lines; the caller adds its y labels and draws.
fn time_mesh<'c, 'a, DB: plotters::prelude::DrawingBackend>(
    chart: &'c mut TimeChart<'a, DB>,
    y_desc: &str,
) -> plotters::chart::MeshStyle<
    'a,
    'c,
    plotters::coord::types::RangedCoordf64,
    plotters::coord::types::RangedCoordf64,
    DB,
> {
    use crate::report::plot::{fmt_tick, AXIS_PX, TICK_PX};
    use plotters::prelude::*;
    let mut mesh = chart.configure_mesh();
    mesh.x_desc("t / s")
        .y_desc(y_desc)
        .label_style(("sans-serif", TICK_PX))
        .axis_desc_style(("sans-serif", AXIS_PX))
        .light_line_style(TRANSPARENT)
        .bold_line_style(BLACK.mix(0.12))
        .x_label_formatter(&|v| fmt_tick(*v));
    mesh
}

/// The time-series panels' legend (upper right, translucent box).
fn draw_legend<'a, DB: plotters::prelude::DrawingBackend + 'a>(
    chart: &mut TimeChart<'a, DB>,
) -> Result<(), String> {
    use crate::report::plot::{msg, NOTE_PX};
    use plotters::prelude::*;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", NOTE_PX))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(msg)
}

impl crate::report::plot::Figure for TimeseriesFigure<'_> {
    fn size_px(&self) -> (u32, u32) {
        (1600, 2400)
    }

    fn draw<DB: plotters::prelude::DrawingBackend>(
        &self,
        root: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), String> {
        use crate::report::plot::{fmt_count_tick, fmt_tick, fmt_value, msg};
        use crate::report::plot::{NOTE_PX, TITLE_PX};
        use plotters::prelude::*;
        let result = self.result;
        let cfg = &result.config;
        let ts = &result.timeseries;
        let n = ts.t_s.len();
        let t_end = ts.t_s.last().copied().unwrap_or(1.0).max(1e-9);
        let i0 = result.stats_start_index.min(n.saturating_sub(1));
        let t_window = ts.t_s.get(i0).copied().unwrap_or(0.0);
        let title = format!(
            "Gap dynamics: n_p = {}, v_T = {} m/s, F_g = {} N, travel s = {} m, seed {}",
            cfg.n_particles,
            fmt_value(cfg.v_t_m_per_s),
            fmt_value(cfg.f_g_n),
            fmt_value(cfg.travel_m),
            cfg.seed
        );
        let body = root.titled(&title, ("sans-serif", TITLE_PX)).map_err(msg)?;
        let (order, per) = particle_traces(result);
        let with_particles = !order.is_empty();
        let heights: Vec<u32> = if with_particles {
            vec![520, 520, 380, 400, 400]
        } else {
            vec![560, 420, 500, 500]
        };
        let mut rows = Vec::new();
        let mut rest = body;
        for &hgt in &heights[..heights.len() - 1] {
            let (a, b) = rest.split_vertically(hgt);
            rows.push(a);
            rest = b;
        }
        rows.push(rest);
        let n_bins = 1200;
        let series = |f: &dyn Fn(usize) -> f64| -> Vec<(f64, f64)> {
            let pts: Vec<(f64, f64)> = (0..n).map(|i| (ts.t_s[i], f(i))).collect();
            decimate_min_max(&pts, n_bins)
        };
        let range = |pts: &[(f64, f64)], from_zero: bool| {
            let lo = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
            let hi = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
            let lo = if from_zero { lo.min(0.0) } else { lo };
            if lo.is_finite() && hi > lo {
                let pad = 0.05 * (hi - lo);
                (if from_zero { lo } else { lo - pad }, hi + pad)
            } else if lo.is_finite() {
                (lo - 1.0, lo + 1.0)
            } else {
                (0.0, 1.0)
            }
        };
        let window_line = |lo: f64, hi: f64| {
            PathElement::new(
                vec![(t_window, lo), (t_window, hi)],
                BLACK.mix(0.5).stroke_width(2),
            )
        };
        let mut row = rows.iter();

        // F_N with F_g and the window mean.
        let fn_pts = series(&|i| ts.fn_n[i]);
        let (lo, hi) = range(&fn_pts, true);
        let mean_fn = ts.fn_n[i0..].iter().sum::<f64>() / (n - i0).max(1) as f64;
        let area = row.next().ok_or("no panel")?;
        let mut chart = time_chart(
            area,
            "total normal force on the specimen F_N",
            t_end,
            lo..hi,
        )?;
        time_mesh(&mut chart, "F_N / N")
            .y_label_formatter(&|v| fmt_tick(*v))
            .draw()
            .map_err(msg)?;
        chart
            .draw_series(LineSeries::new(fn_pts, BLUE.stroke_width(1)))
            .map_err(msg)?
            .label("F_N")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], BLUE.stroke_width(3)));
        // A mixture: each kind's Σ F_k (they sum to F_N), with its mean share.
        if let Some(m) = self.result.mixture.as_ref().filter(|m| m.kinds.len() > 1) {
            const KIND_COLOURS: [RGBColor; 4] = [
                RGBColor(230, 120, 0),
                RGBColor(140, 60, 170),
                RGBColor(0, 160, 170),
                RGBColor(120, 120, 120),
            ];
            let means: Vec<f64> = m
                .fn_by_kind_n
                .iter()
                .map(|f| f[i0.min(f.len())..].iter().sum::<f64>() / (n - i0).max(1) as f64)
                .collect();
            let total: f64 = means.iter().sum();
            for (i, (k, f)) in m.kinds.iter().zip(&m.fn_by_kind_n).enumerate() {
                let colour = KIND_COLOURS[i % KIND_COLOURS.len()];
                let pts = series(&|j| f[j]);
                let share = if total > 0.0 { means[i] / total } else { 0.0 };
                chart
                    .draw_series(LineSeries::new(pts, colour.stroke_width(1)))
                    .map_err(msg)?
                    .label(format!(
                        "kind {}: {} particles, {:.1} % of mean F_N",
                        k.name,
                        k.n_particles,
                        100.0 * share
                    ))
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 30, y)], colour.stroke_width(3))
                    });
            }
        }
        let green = RGBColor(0, 150, 60);
        let window_text = if t_window > 0.0 {
            format!(" (t ≥ {t_window:.2} s)")
        } else {
            String::new()
        };
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(t_window, mean_fn), (t_end, mean_fn)],
                green.stroke_width(4),
            )))
            .map_err(msg)?
            .label(format!(
                "mean F_N{window_text} = {mean_fn:.1} N = {:.3}·F_g",
                mean_fn / cfg.f_g_n
            ))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 30, y)], green.stroke_width(4))
            });
        chart
            .draw_series(DashedLineSeries::new(
                vec![(0.0, cfg.f_g_n), (t_end, cfg.f_g_n)],
                14,
                8,
                RED.stroke_width(2),
            ))
            .map_err(msg)?
            .label(format!("dead weight F_g = {} N", fmt_value(cfg.f_g_n)))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], RED.stroke_width(2)));
        if t_window > 0.0 {
            chart
                .draw_series(std::iter::once(window_line(lo, hi)))
                .map_err(msg)?
                .label("statistics window starts (after settling)")
                .legend(|(x, y)| {
                    PathElement::new(
                        vec![(x + 15, y - 10), (x + 15, y + 10)],
                        BLACK.mix(0.5).stroke_width(2),
                    )
                });
        }
        draw_legend(&mut chart)?;

        // Particle forces: the most loaded individually, the others as a band.
        if with_particles {
            let k_traced = TRACED_PARTICLES.min(order.len());
            let traced = &order[..k_traced];
            // Band: at each recorded time the largest force among the others.
            let mut band: Vec<(f64, f64)> = Vec::new();
            {
                let mut i = 0;
                let hs = &result.histories;
                while i < hs.len() {
                    let t = hs[i].t_s;
                    let mut m = 0.0f64;
                    while i < hs.len() && hs[i].t_s == t {
                        if !traced.contains(&hs[i].particle) {
                            m = m.max(hs[i].f_n);
                        }
                        i += 1;
                    }
                    band.push((t, m));
                }
                band.sort_by(|a, b| a.0.total_cmp(&b.0));
            }
            let all_hi = per
                .iter()
                .flatten()
                .map(|p| p.1)
                .fold(0.0f64, f64::max)
                .max(1e-9);
            let area = row.next().ok_or("no panel")?;
            let mut chart = time_chart(
                area,
                "force of each particle on the specimen F_k = q·F_load",
                t_end,
                0.0..all_hi * 1.05,
            )?;
            time_mesh(&mut chart, "q·F_load / N")
                .y_label_formatter(&|v| fmt_tick(*v))
                .draw()
                .map_err(msg)?;
            if order.len() > k_traced {
                let grey = RGBColor(150, 150, 150);
                let band_pts = decimate_min_max(&band, n_bins);
                chart
                    .draw_series(AreaSeries::new(band_pts, 0.0, grey.mix(0.45)))
                    .map_err(msg)?
                    .label(format!(
                        "other {} particles: 0 … their largest force",
                        order.len() - k_traced
                    ))
                    .legend(move |(x, y)| {
                        Rectangle::new([(x, y - 8), (x + 30, y + 8)], grey.mix(0.45).filled())
                    });
            }
            for (rank, &k) in traced.iter().enumerate() {
                let c = TRACE_COLOURS[rank % TRACE_COLOURS.len()];
                let pts = decimate_min_max(&per[k], n_bins);
                let mean = per[k].iter().map(|p| p.1).sum::<f64>() / per[k].len().max(1) as f64;
                // Separate segments (a polyline's miter joins spike at sharp
                // reversals), only where the particle carries load.
                chart
                    .draw_series(
                        pts.windows(2)
                            .filter(|w| w[0].1 > 0.0 || w[1].1 > 0.0)
                            .map(|w| PathElement::new(vec![w[0], w[1]], c.stroke_width(2))),
                    )
                    .map_err(msg)?
                    .label(format!("particle {k} (mean {mean:.1} N)"))
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 30, y)], c.stroke_width(3))
                    });
            }
            draw_legend(&mut chart)?;
            let note = format!(
                "{k_traced} most loaded particles by time-mean q·F_load; q = load/unload \
                 weight; sampled every {} output times",
                cfg.history_stride
            );
            let (px, py) = chart.plotting_area().get_pixel_range();
            area.draw_text(
                &note,
                &("sans-serif", NOTE_PX).into_font().color(&BLACK.mix(0.75)),
                (
                    px.start - area.get_base_pixel().0 + 10,
                    py.start - area.get_base_pixel().1 + 6,
                ),
            )
            .map_err(msg)?;
        }

        // Loaded particles: a count, integer ticks.
        let nl_pts = series(&|i| ts.n_loaded[i] as f64);
        let nl_max = ts.n_loaded.iter().copied().max().unwrap_or(0) as f64;
        let nl_mean =
            ts.n_loaded[i0..].iter().map(|&x| x as f64).sum::<f64>() / (n - i0).max(1) as f64;
        let y_hi = nl_max + 1.0;
        let area = row.next().ok_or("no panel")?;
        let mut chart = time_chart(area, "loaded particles (F_load > 0)", t_end, 0.0..y_hi)?;
        let step = ((y_hi / 6.0).ceil()).max(1.0);
        let count_ticks = (y_hi / step).floor() as usize + 1;
        time_mesh(&mut chart, "loaded particles")
            .y_labels(count_ticks.max(2))
            .y_label_formatter(&|v| {
                if (v / step).fract().abs() < 1e-9 {
                    fmt_count_tick(*v)
                } else {
                    String::new()
                }
            })
            .draw()
            .map_err(msg)?;
        chart
            .draw_series(LineSeries::new(nl_pts, BLUE.stroke_width(1)))
            .map_err(msg)?
            .label("loaded particles")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], BLUE.stroke_width(3)));
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(t_window, nl_mean), (t_end, nl_mean)],
                green.stroke_width(3),
            )))
            .map_err(msg)?
            .label(format!("mean {nl_mean:.2} (statistics window)"))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 30, y)], green.stroke_width(3))
            });
        if t_window > 0.0 {
            chart
                .draw_series(std::iter::once(window_line(0.0, y_hi)))
                .map_err(msg)?;
        }
        draw_legend(&mut chart)?;

        // h0 and ḣ0.
        type Row<'b> = (&'b str, &'b str, Vec<(f64, f64)>);
        let rows_hz: [Row; 2] = [
            ("gap height h0", "h0 / mm", series(&|i| ts.h0_m[i] * 1e3)),
            (
                "gap velocity dh0/dt",
                "dh0/dt / (mm/s)",
                series(&|i| ts.h0dot_m_per_s[i] * 1e3),
            ),
        ];
        for (title, ylab, pts) in rows_hz {
            let (lo, hi) = range(&pts, false);
            let area = row.next().ok_or("no panel")?;
            let mut chart = time_chart(area, title, t_end, lo..hi)?;
            time_mesh(&mut chart, ylab)
                .y_label_formatter(&|v| fmt_tick(*v))
                .draw()
                .map_err(msg)?;
            chart
                .draw_series(LineSeries::new(pts, BLUE.stroke_width(1)))
                .map_err(msg)?;
            if t_window > 0.0 {
                chart
                    .draw_series(std::iter::once(window_line(lo, hi)))
                    .map_err(msg)?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_and_density_of_a_uniform_sample() {
        let v: Vec<f64> = (0..=1000).map(|i| i as f64 / 1000.0).collect();
        let s = stats(&v);
        assert!((s.mean - 0.5).abs() < 1e-12);
        assert!((s.p50 - 0.5).abs() < 1e-12 && (s.p1 - 0.01).abs() < 1e-12);
        let w = s.histogram_edges[1] - s.histogram_edges[0];
        let total: f64 = s.histogram_density.iter().map(|d| d * w).sum();
        assert!((total - 1.0).abs() < 1e-12);
    }

    #[test]
    fn npy_reads_back_with_its_shape_and_values() {
        let data = [1.0, -2.5, 3e-9, 4.0, f64::MAX, 0.0];
        let b = npy_bytes(&data, 3, 2);
        let hl = u16::from_le_bytes([b[8], b[9]]) as usize;
        assert_eq!((10 + hl) % 64, 0, "header aligned to 64 bytes");
        let f = npyz::NpyFile::new(&b[..]).unwrap();
        assert_eq!(f.shape(), &[3, 2]);
        assert_eq!(f.order(), npyz::Order::C);
        assert_eq!(f.into_vec::<f64>().unwrap(), data);
    }
}
