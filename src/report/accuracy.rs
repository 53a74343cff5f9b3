//! What accuracy costs in time (SPEC §4): for every accuracy knob, the
//! error against the finest setting and the wall time, as one table
//! ([`KnobRow`]) and one plot.
//!
//! Knobs:
//! * **FE level** (draft/standard/fine): read from the FE ladder files
//!   `results/ladder-*.json` that the FE stage writes; when none exist the
//!   table says so — nothing is invented.
//! * **Support orientations** (critical points only vs + k extra pairs):
//!   error of the interpolated curve h*(F) (SPEC §1.4) against a direct
//!   evaluation of the same contact model at test orientations that are not
//!   support points. With no FE runs at hand this uses the analytic contact
//!   model (labelled `analytic` in the table): the direct curve at r is
//!   Eq. 1 with the exact h_p(r) and the paraboloid-fit face radii at ±r.
//!   With an FE library, [`fe_orientation_row`] adds the row
//!   `support orientations (FE)`: the direct curve at each test orientation
//!   is Eq. 1 of a direct FE job pair (copper at r, steel at −r, planned by
//!   `fe::prepare::plan_orientation_pair` with the library's level and run
//!   through the cached FE runner with the library's solver).
//! * **Integrator tolerance** (rtol ladder on a fixed scene), two ways:
//!   on the trajectory over a short horizon (max |h0(t) − h0_ref(t)|), where
//!   the runs still follow the same path, and on the statistics of a longer
//!   run (mean and standard deviation of F_N, mean h0) — the particle
//!   dynamics is chaotic, so statistics of a finite run differ between
//!   tolerances by trajectory divergence plus sampling noise, not by
//!   integration error alone.
//! * **Topography resolution**: processed fraction and maximum depth
//!   against the finest grid, for the same particle tracks.

use super::stats::Summary;
use super::ReportFileError;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Errors of the accuracy study.
#[derive(Debug, thiserror::Error)]
pub enum AccuracyError {
    /// Writing a file or drawing the plot failed.
    #[error(transparent)]
    File(#[from] ReportFileError),
    /// A stage failed while measuring a knob.
    #[error("accuracy knob {knob}: {reason}")]
    Stage {
        /// The knob.
        knob: String,
        /// What failed.
        reason: String,
    },
}

/// One setting of one knob.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KnobRow {
    /// Knob name (`FE level`, `support orientations`, `integrator rtol`,
    /// `topography resolution`).
    pub knob: String,
    /// The setting (e.g. `draft`, `+2 pairs (48)`, `1e-5`, `20 µm`).
    pub setting: String,
    /// Relative error against the finest setting (None: not available;
    /// 0 for the reference itself).
    pub error: Option<f64>,
    /// What the error measures.
    pub error_measure: String,
    /// Wall time of this setting, s (None: not measured).
    pub wall_time_s: Option<f64>,
    /// Source and remarks (`analytic model`, `FE ladder file …`, …).
    pub note: String,
}

/// Reads every `ladder-*.json` in `results_dir` as FE-level rows. The file
/// format is the FE stage's; this reader takes any JSON with an array of
/// objects (top level or under `levels`/`rows`), the level named by
/// `level`/`accuracy`, the wall time by the first key containing `wall`,
/// and the error by the first key containing `err` (relative). When no
/// file exists, one row says so.
pub fn fe_ladder_rows(results_dir: &Path) -> Vec<KnobRow> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(results_dir)
        .map(|d| {
            d.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    let n = p.file_name().unwrap_or_default().to_string_lossy();
                    n.starts_with("ladder-") && n.ends_with(".json")
                })
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    let mut rows = Vec::new();
    for f in &files {
        let parsed: Option<serde_json::Value> = std::fs::read_to_string(f)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
        let mut note = format!("FE ladder file {}", f.display());
        if let Some(v) = &parsed {
            for k in ["backend", "indenter", "fit"] {
                if let Some(x) = v.get(k).and_then(|x| x.as_str()) {
                    note.push_str(&format!("; {k}: {x}"));
                }
            }
            if let Some(d) = v.get("probe_depths_mm").and_then(|x| x.as_array()) {
                let d: Vec<String> = d
                    .iter()
                    .filter_map(|x| x.as_f64())
                    .map(|x| x.to_string())
                    .collect();
                note.push_str(&format!("; probe depths {} mm", d.join(", ")));
            }
        }
        let Some(v) = parsed else {
            rows.push(KnobRow {
                knob: "FE level".into(),
                setting: "?".into(),
                error: None,
                error_measure: "unreadable ladder file".into(),
                wall_time_s: None,
                note,
            });
            continue;
        };
        let arr = v
            .as_array()
            .or_else(|| v.get("levels").and_then(|x| x.as_array()))
            .or_else(|| v.get("rows").and_then(|x| x.as_array()))
            .or_else(|| v.get("runs").and_then(|x| x.as_array()))
            .cloned()
            .unwrap_or_default();
        for item in arr {
            let Some(obj) = item.as_object() else {
                continue;
            };
            let mut setting = ["level", "accuracy", "name"]
                .iter()
                .find_map(|k| obj.get(*k).and_then(|x| x.as_str()).map(str::to_owned))
                .unwrap_or_else(|| "?".into());
            if let Some(m) = obj.get("material").and_then(|x| x.as_str()) {
                setting = format!("{setting} ({m})");
            }
            // A number, or the largest |value| of an array of numbers
            // (e.g. errors at several probe depths; nulls skipped).
            let find = |pat: &str| {
                obj.iter()
                    .filter(|(k, _)| k.to_lowercase().contains(pat))
                    .find_map(|(k, x)| match x {
                        serde_json::Value::Array(a) => a
                            .iter()
                            .filter_map(|y| y.as_f64())
                            .map(f64::abs)
                            .reduce(f64::max)
                            .map(|m| (format!("max over entries of {k}"), m)),
                        _ => x.as_f64().map(|x| (k.clone(), x)),
                    })
            };
            let err = find("err");
            let wall = find("wall");
            rows.push(KnobRow {
                knob: "FE level".into(),
                setting,
                error: err.as_ref().map(|e| e.1),
                error_measure: err.map_or("no error field in the file".into(), |e| e.0),
                wall_time_s: wall.map(|w| w.1),
                note: note.clone(),
            });
        }
    }
    if rows.is_empty() {
        rows.push(KnobRow {
            knob: "FE level".into(),
            setting: "draft / standard / fine".into(),
            error: None,
            error_measure: "not available".into(),
            wall_time_s: None,
            note: format!(
                "no FE ladder file ({}/ladder-*.json) found: the FE accuracy ladder has not been run",
                results_dir.display()
            ),
        });
    }
    rows
}

/// Relative error |a − b| / |b| (absolute when b = 0).
pub fn rel_err(a: f64, b: f64) -> f64 {
    if b == 0.0 {
        (a - b).abs()
    } else {
        ((a - b) / b).abs()
    }
}

/// Statistics of one dynamics run used by the rtol knob.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunStats {
    /// Mean F_N, N.
    pub fn_mean_n: f64,
    /// Standard deviation of F_N, N.
    pub fn_std_n: f64,
    /// Mean h0, m.
    pub h0_mean_m: f64,
    /// Wall time, s.
    pub wall_time_s: f64,
    /// Accepted steps.
    pub steps: u64,
}

impl RunStats {
    /// From a dynamics result (statistics window only).
    pub fn of(r: &crate::dynamics::SimResult) -> RunStats {
        let i0 = r.stats_start_index.min(r.timeseries.t_s.len());
        let f = Summary::of(&r.timeseries.fn_n[i0..]);
        let h = Summary::of(&r.timeseries.h0_m[i0..]);
        RunStats {
            fn_mean_n: f.map_or(f64::NAN, |s| s.mean),
            fn_std_n: f.map_or(f64::NAN, |s| s.std),
            h0_mean_m: h.map_or(f64::NAN, |s| s.mean),
            wall_time_s: r.wall_time_s,
            steps: r.counters.steps_accepted,
        }
    }
}

/// Rows of the rtol knob from (rtol, stats) pairs; the smallest rtol is the
/// reference. The error is the largest of the relative errors of mean F_N,
/// std F_N and mean h0; `scene` describes the fixed scene.
pub fn rtol_rows(runs: &[(f64, RunStats)], scene: &str) -> Vec<KnobRow> {
    let Some(reference) = runs.iter().min_by(|a, b| a.0.total_cmp(&b.0)).map(|r| r.1) else {
        return Vec::new();
    };
    let mut sorted = runs.to_vec();
    sorted.sort_by(|a, b| b.0.total_cmp(&a.0));
    sorted
        .iter()
        .map(|(rtol, s)| {
            let e_mean = rel_err(s.fn_mean_n, reference.fn_mean_n);
            let e_std = rel_err(s.fn_std_n, reference.fn_std_n);
            let e_h0 = rel_err(s.h0_mean_m, reference.h0_mean_m);
            KnobRow {
                knob: "integrator rtol (statistics)".into(),
                setting: format!("{rtol:.0e}"),
                error: Some(e_mean.max(e_std).max(e_h0)),
                error_measure: "max rel. error of mean F_N, std F_N, mean h0".into(),
                wall_time_s: Some(s.wall_time_s),
                note: format!(
                    "{scene}; mean F_N {:.3} N (err {e_mean:.1e}), std F_N {:.3} N (err {e_std:.1e}), mean h0 {:.5} mm (err {e_h0:.1e}), {} steps",
                    s.fn_mean_n,
                    s.fn_std_n,
                    s.h0_mean_m * 1e3,
                    s.steps
                ),
            }
        })
        .collect()
}

/// Rows of the rtol knob measured on the trajectory over a short horizon
/// (before the chaotic particle dynamics lets runs at different
/// tolerances drift apart): `runs` holds (rtol, h0 at the common uniform
/// output times, wall time, steps); the error is
/// `max_t |h0(t) − h0_ref(t)| / mean h0_ref` against the smallest rtol.
pub fn rtol_trajectory_rows(runs: &[(f64, Vec<f64>, f64, u64)], scene: &str) -> Vec<KnobRow> {
    let Some(reference) = runs.iter().min_by(|a, b| a.0.total_cmp(&b.0)) else {
        return Vec::new();
    };
    let h_ref = &reference.1;
    let scale = h_ref.iter().sum::<f64>() / h_ref.len().max(1) as f64;
    let mut sorted: Vec<&(f64, Vec<f64>, f64, u64)> = runs.iter().collect();
    sorted.sort_by(|a, b| b.0.total_cmp(&a.0));
    sorted
        .iter()
        .map(|(rtol, h, wall, steps)| {
            let n = h.len().min(h_ref.len());
            let e = (0..n).map(|i| (h[i] - h_ref[i]).abs()).fold(0.0, f64::max);
            KnobRow {
                knob: "integrator rtol (trajectory)".into(),
                setting: format!("{rtol:.0e}"),
                error: Some(e / scale),
                error_measure: "max_t |h0(t) − h0_ref(t)| / mean h0_ref".into(),
                wall_time_s: Some(*wall),
                note: format!(
                    "{scene}; max |Δh0| = {:.3e} µm, {n} output times, {steps} steps",
                    e * 1e6
                ),
            }
        })
        .collect()
}

/// Result of one topography resolution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TopoStats {
    /// Grid spacing used, m.
    pub resolution_m: f64,
    /// Processed-area fraction.
    pub processed_fraction: f64,
    /// Maximum depth, m.
    pub max_depth_m: f64,
    /// Stamping wall time, s.
    pub wall_time_s: f64,
    /// Grid points.
    pub n_points: usize,
}

/// Rows of the topography knob; the finest grid is the reference. The
/// error is the larger of the relative errors of processed fraction and
/// maximum depth.
pub fn topography_rows(runs: &[TopoStats], tracks: &str) -> Vec<KnobRow> {
    let Some(reference) = runs
        .iter()
        .min_by(|a, b| a.resolution_m.total_cmp(&b.resolution_m))
        .copied()
    else {
        return Vec::new();
    };
    let mut sorted = runs.to_vec();
    sorted.sort_by(|a, b| b.resolution_m.total_cmp(&a.resolution_m));
    sorted
        .iter()
        .map(|t| {
            let e_a = rel_err(t.processed_fraction, reference.processed_fraction);
            let e_d = rel_err(t.max_depth_m, reference.max_depth_m);
            KnobRow {
                knob: "topography resolution".into(),
                setting: format!("{:.1} µm", t.resolution_m * 1e6),
                error: Some(e_a.max(e_d)),
                error_measure: "max rel. error of processed fraction, max depth".into(),
                wall_time_s: Some(t.wall_time_s),
                note: format!(
                    "{tracks}; {} points, processed {:.4} % (err {e_a:.1e}), max depth {:.3} µm (err {e_d:.1e})",
                    t.n_points,
                    t.processed_fraction * 100.0,
                    t.max_depth_m * 1e6
                ),
            }
        })
        .collect()
}

/// Rows of the support-orientation knob: for each number of extra pairs
/// in `extra_pairs`, an analytic library of `particle` (scene materials and
/// effects) is interpolated at `n_test` seeded uniform random orientations
/// and compared with the direct analytic curve there (module docs). The
/// error is the mean over the test orientations of
/// `max_F |h*(F) − h(F)| / h_p(r)` (the curve's gap-height error relative
/// to the particle height); the note adds the mean relative force error at
/// the gap that the direct curve gives for 300 N,
/// |F*_load(h(300 N)) − 300 N| / 300 N (gap errors of µm are large force
/// errors on these stiff curves). `per_job_s`, when
/// known (from an FE library's provenance), turns the number of FE jobs
/// (2 per orientation: copper and steel) into an estimated FE wall time;
/// otherwise the wall time is that of building the analytic library.
pub fn orientation_rows(
    particle: &crate::particle::Particle,
    materials: &crate::scene::MaterialsSpec,
    effects: &crate::scene::EffectSet,
    extra_pairs: &[usize],
    n_test: usize,
    seed: u64,
    per_job_s: Option<(f64, String)>,
) -> Result<Vec<KnobRow>, AccuracyError> {
    use crate::curves::eval::CurveTable;
    use crate::scene::analytic as an;
    use nalgebra::Vector3;
    use rand::{Rng, SeedableRng};
    const F_REF_N: f64 = 300.0;
    let (disc, spec) = an::analytic_materials(materials, effects);
    let grid = crate::curves::analytic::default_force_grid_n();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let tests: Vec<Vector3<f64>> = (0..n_test)
        .map(|_| {
            let z: f64 = rng.random_range(-1.0..1.0);
            let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let rho = (1.0 - z * z).sqrt();
            Vector3::new(rho * phi.cos(), rho * phi.sin(), z)
        })
        .collect();
    // Direct curves at the test orientations: exact h_p, fitted radii;
    // (h_p, h(F_ref), h(F) on the force grid).
    let direct: Vec<(f64, f64, Vec<f64>)> = tests
        .iter()
        .map(|r| {
            let h_p = particle.height_m(r);
            let rb = an::face_radius_m(&particle.vertices_body_m, &(-r));
            let rt = an::face_radius_m(&particle.vertices_body_m, r);
            let h = |f: f64| h_p - disc.depth_m(rb, f) - spec.depth_m(rt, f);
            (h_p, h(F_REF_N), grid.iter().map(|&f| h(f)).collect())
        })
        .collect();
    let mut rows = Vec::new();
    for &k in extra_pairs {
        let t0 = std::time::Instant::now();
        let o = an::support_orientation_list(particle, k);
        let supports = an::mesh_supports(&particle.vertices_body_m, &o);
        let lib = an::library(
            &supports,
            &disc,
            &spec,
            &grid,
            &format!("accuracy study, {} + {k} extra pairs", particle.name),
            &particle.hash,
        )
        .map_err(|e| AccuracyError::Stage {
            knob: "support orientations".into(),
            reason: e.to_string(),
        })?;
        let table = CurveTable::new(&lib, "accuracy analytic library").map_err(|e| {
            AccuracyError::Stage {
                knob: "support orientations".into(),
                reason: e.to_string(),
            }
        })?;
        let build_s = t0.elapsed().as_secs_f64();
        let (mut e_force, mut e_h0, mut e_curve, mut e_curve_max) = (0.0, 0.0, 0.0, 0.0f64);
        let mut hint = 0usize;
        for (r, (h_p, h_ref, h_grid)) in tests.iter().zip(&direct) {
            let c = table.curve_at(r, &mut hint);
            let mut seg = 0usize;
            let f = c.force_load_n(*h_ref, &mut seg).force_n;
            e_force += ((f - F_REF_N) / F_REF_N).abs();
            e_h0 += (c.h0_m() - h_p).abs();
            let worst = grid
                .iter()
                .zip(h_grid)
                .map(|(&f, &h)| (c.h_star_m(f).0 - h).abs())
                .fold(0.0, f64::max)
                / h_p;
            e_curve += worst;
            e_curve_max = e_curve_max.max(worst);
        }
        let n = tests.len().max(1) as f64;
        let n_orient = lib.orientations.len();
        let (wall, cost_note) = match &per_job_s {
            Some((t, src)) => (
                Some(t * 2.0 * n_orient as f64),
                format!(
                    "est. FE time = {} jobs × {t:.1} s/job ({src})",
                    2 * n_orient
                ),
            ),
            None => (
                Some(build_s),
                format!(
                    "wall = analytic build; FE cost would be {} jobs",
                    2 * n_orient
                ),
            ),
        };
        rows.push(KnobRow {
            knob: "support orientations".into(),
            setting: format!("+{k} pairs ({n_orient})"),
            error: Some(e_curve / n),
            error_measure: format!(
                "mean of max_F |h*(F) − h(F)| / h_p over {} random orientations",
                tests.len()
            ),
            wall_time_s: wall,
            note: format!(
                "ANALYTIC contact model (no FE runs); worst orientation {:.2e}; mean |h*(0) − h_p| = {:.1} µm; mean rel. force error at h(300 N) = {:.2}; {cost_note}",
                e_curve_max,
                e_h0 / n * 1e6,
                e_force / n
            ),
        });
    }
    Ok(rows)
}

/// Settings of the FE support-orientation knob ([`fe_orientation_row`]).
#[derive(Debug, Clone)]
pub struct FeOrientationOptions {
    /// Number of seeded random test orientations (none is a support point).
    pub n_test: usize,
    /// Seed of the test orientations.
    pub seed: u64,
    /// Smallest angle between a test orientation and any support
    /// orientation of the library, rad (closer candidates are redrawn).
    pub min_angle_rad: f64,
    /// Project root: a relative manifest path in the library's provenance
    /// is resolved against it.
    pub root: PathBuf,
    /// How the direct jobs run (use `parallel: 1` on a loaded machine).
    pub runner: crate::fe::run::RunnerOptions,
}

/// A planned direct FE pair with its content hashes.
#[derive(Debug, Clone)]
pub struct DirectPairPlan {
    /// The pair (copper job of r, steel job of −r).
    pub pair: crate::fe::prepare::PlannedPair,
    /// Hash of the copper job (its cache key).
    pub copper_hash: String,
    /// Hash of the steel job (its cache key).
    pub steel_hash: String,
}

/// Plans the direct FE pair at every (r, h_p(r) in m) of `orientations`
/// with the sizing of the manifest (`manifest`: level, force target,
/// largest height) and the hashes of backend `backend_name` at
/// `backend_version` with `templates`: equal to the manifest's hashes at
/// a support orientation.
pub fn plan_direct_pairs(
    particle: &crate::particle::Particle,
    manifest: &crate::fe::manifest::Manifest,
    orientations: &[(nalgebra::Vector3<f64>, f64)],
    backend_version: &str,
    templates: &std::collections::BTreeMap<String, String>,
) -> Result<Vec<DirectPairPlan>, AccuracyError> {
    use crate::fe::prepare::{plan_orientation_pair, planned_job_hash};
    use rayon::prelude::*;
    let stage = |reason: String| AccuracyError::Stage {
        knob: FE_KNOB.into(),
        reason,
    };
    let level: crate::fe::levels::AccuracyLevel = manifest.accuracy.parse().map_err(|e| {
        stage(format!(
            "manifest accuracy {:?} is not a level: {e}",
            manifest.accuracy
        ))
    })?;
    let force_target_n = manifest
        .jobs
        .first()
        .map(|j| j.control.force_target_n)
        .ok_or_else(|| stage("the manifest has no jobs".into()))?;
    Ok(orientations
        .par_iter()
        .enumerate()
        .map(|(k, (r, h_p))| {
            let pair = plan_orientation_pair(
                particle,
                r,
                *h_p,
                manifest.h_max_m,
                level,
                force_target_n,
                &format!("{} accuracy-direct t{k:02}", particle.name),
            );
            let copper_hash =
                planned_job_hash(&pair.copper, &manifest.solver, backend_version, templates);
            let steel_hash =
                planned_job_hash(&pair.steel, &manifest.solver, backend_version, templates);
            DirectPairPlan {
                pair,
                copper_hash,
                steel_hash,
            }
        })
        .collect())
}

/// Error of the interpolated curve against a direct FE pair at one orientation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DirectCurveError {
    /// max over the compared forces of |h*(F) − h(F)| / h_p (dimensionless).
    pub gap_error_per_hp: f64,
    /// max over the compared forces F ≥ F_top/100 of |F*(h(F)) − F| / F,
    /// with F* = F_load of the interpolated curve (dimensionless).
    pub force_error_rel: f64,
    /// |h*(0) − h_p(r)| / h_p: the geometric part (interpolated particle height).
    pub h0_error_per_hp: f64,
    /// max over the compared forces of |Δz*(F) − Δz(F)| / Δz(F_top), with
    /// Δz = Δz1 + Δz2 = h_p − h(F) and Δz* = h*(0) − h*(F): the deformation part.
    pub depth_error_rel: f64,
    /// Largest compared force F_top, N.
    pub f_top_n: f64,
    /// Number of compared forces.
    pub n_forces: usize,
}

/// Compares the interpolated curve of `table` at `r_body` with the direct
/// Eq. 1 curve h(F) = h_p − Δz1(F) − Δz2(F) of the copper steps and steel
/// steps (depth curves as in `fe::post`: monotone filter, origin, linear
/// in (F, Δz)). Compared at the library's grid forces F with
/// 0 < F ≤ min(last force of either direct curve, last grid force), the
/// common force range, so neither curve is extended. `None` if a direct
/// curve has no valid step.
pub fn direct_curve_error(
    table: &crate::curves::eval::CurveTable,
    r_body: &nalgebra::Vector3<f64>,
    h_p_m: f64,
    copper: &[crate::fe::job::StepRecord],
    steel: &[crate::fe::job::StepRecord],
) -> Option<DirectCurveError> {
    use crate::fe::post::{gap_height_eq1, DepthCurve};
    let cu = DepthCurve::from_steps(copper)?;
    let st = DepthCurve::from_steps(steel)?;
    let grid = table.force_grid_n();
    let top = cu
        .max_force_n()
        .min(st.max_force_n())
        .min(*grid.last().expect("grid has points"));
    let mut hint = 0usize;
    let c = table.curve_at(r_body, &mut hint);
    let (mut e_h, mut e_f, mut e_d, mut n) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    let mut seg = 0usize;
    let h0 = c.h0_m();
    let dz_top = h_p_m - gap_height_eq1(h_p_m, cu.depth_at(top).0, st.depth_at(top).0);
    for &f in grid.iter().filter(|&&f| f > 0.0 && f <= top) {
        let h = gap_height_eq1(h_p_m, cu.depth_at(f).0, st.depth_at(f).0);
        let h_star = c.h_star_m(f).0;
        e_h = e_h.max((h_star - h).abs() / h_p_m);
        e_d = e_d.max(((h0 - h_star) - (h_p_m - h)).abs() / dz_top);
        if f >= top / 100.0 {
            e_f = e_f.max(rel_err(c.force_load_n(h, &mut seg).force_n, f));
        }
        n += 1;
    }
    (n > 0).then_some(DirectCurveError {
        gap_error_per_hp: e_h,
        force_error_rel: e_f,
        h0_error_per_hp: (h0 - h_p_m).abs() / h_p_m,
        depth_error_rel: e_d,
        f_top_n: top,
        n_forces: n,
    })
}

/// Name of the FE orientation knob in the table.
pub const FE_KNOB: &str = "support orientations (FE)";

/// What [`fe_orientation_row`] measured at one test orientation.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DirectTest {
    /// Test orientation r (unit, body frame).
    pub r_body: [f64; 3],
    /// Angle to the nearest support orientation, rad.
    pub nearest_support_rad: f64,
    /// Hashes of the copper and steel jobs.
    pub hashes: [String; 2],
    /// The errors.
    pub error: DirectCurveError,
    /// Solver wall time of the two jobs, s.
    pub solver_wall_s: f64,
}

/// Seeded uniform random unit vectors at least `min_angle_rad` away from
/// every one of `supports` (unit vectors).
pub fn test_orientations(
    n: usize,
    seed: u64,
    supports: &[nalgebra::Vector3<f64>],
    min_angle_rad: f64,
) -> Vec<nalgebra::Vector3<f64>> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let cos_min = min_angle_rad.cos();
    let mut out = Vec::with_capacity(n);
    let mut tries = 0usize;
    while out.len() < n && tries < 10_000 * (n + 1) {
        tries += 1;
        let z: f64 = rng.random_range(-1.0..1.0);
        let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let rho = (1.0 - z * z).sqrt();
        let r = nalgebra::Vector3::new(rho * phi.cos(), rho * phi.sin(), z);
        if supports.iter().all(|s| s.dot(&r) < cos_min) {
            out.push(r);
        }
    }
    out
}

/// The FE row of the support-orientation knob (issue 7): the library `lib`
/// (an FE library whose provenance names its manifest) is interpolated at
/// `opts.n_test` seeded random orientations that are not support points
/// and compared ([`direct_curve_error`]) with a direct FE pair there,
/// planned by `fe::prepare::plan_orientation_pair` with the manifest's
/// level and run through the cached runner (results in the manifest's
/// results folder, so a rerun costs nothing) with the manifest's solver.
/// Fails with a clear reason if the library has no manifest, the manifest
/// is of another particle or no longer plans the library's jobs (a
/// re-planned support pair must hash to the library's jobs), or the solver
/// is missing or of another version. The row's wall time is the direct
/// jobs' solver time.
pub fn fe_orientation_row(
    particle: &crate::particle::Particle,
    lib: &crate::curves::CurveLibrary,
    lib_label: &str,
    opts: &FeOrientationOptions,
) -> Result<(KnobRow, Vec<DirectTest>), AccuracyError> {
    use crate::curves::eval::CurveTable;
    use crate::fe::manifest::{Body, Manifest};
    use crate::fe::run::{self, RunnerJob};
    use nalgebra::Vector3;
    let stage = |reason: String| AccuracyError::Stage {
        knob: FE_KNOB.into(),
        reason,
    };
    let mrel = lib.provenance.details["manifest"]
        .as_str()
        .ok_or_else(|| {
            stage(format!(
                "library {lib_label} names no manifest in provenance.details.manifest (source {:?}): only an FE library built by fe-run can be checked against direct FE runs",
                lib.provenance.source
            ))
        })?;
    let mpath = if Path::new(mrel).is_absolute() {
        PathBuf::from(mrel)
    } else {
        opts.root.join(mrel)
    };
    let manifest = Manifest::load(&mpath).map_err(|e| stage(e.to_string()))?;
    if manifest.particle_hash != particle.hash {
        return Err(stage(format!(
            "manifest {} is of particle hash {}, not of the scene's particle {} ({})",
            mpath.display(),
            manifest.particle_hash,
            particle.name,
            particle.hash
        )));
    }
    let base = Manifest::base_dir(&mpath);
    let results_dir = base.join(&manifest.results_dir);
    let backend = run::backend_by_name(&manifest.solver).map_err(|e| stage(e.to_string()))?;
    let version = backend.version().map_err(|e| {
        stage(format!(
            "solver {} is needed for the direct FE runs and is not usable: {e}",
            manifest.solver
        ))
    })?;
    if version != manifest.solver_version {
        return Err(stage(format!(
            "the solver is now {version:?} but the library's jobs were prepared with {:?}: rebuild the library (tribo fe-prepare, fe-run)",
            manifest.solver_version
        )));
    }
    let templates = backend.templates();
    let table = CurveTable::new(lib, lib_label).map_err(|e| stage(e.to_string()))?;

    // The sizing rules still plan the library's jobs: re-plan support 0.
    let lib_hashes: std::collections::BTreeSet<&str> = lib.provenance.details["jobs"]
        .as_array()
        .map(|a| a.iter().filter_map(|j| j["hash"].as_str()).collect())
        .unwrap_or_default();
    let o0 = manifest
        .orientations
        .first()
        .ok_or_else(|| stage("the manifest has no orientations".into()))?;
    let check = plan_direct_pairs(
        particle,
        &manifest,
        &[(Vector3::from(o0.r_body), o0.h_p_m)],
        &version,
        &templates,
    )?;
    if !lib_hashes.contains(check[0].copper_hash.as_str())
        || !lib_hashes.contains(check[0].steel_hash.as_str())
    {
        return Err(stage(format!(
            "re-planning support orientation 0 does not give the hashes of the library's jobs: the library {lib_label} was built with other sizing rules, steps or solver than this tribo plans; rebuild it (tribo fe-prepare, fe-run) first"
        )));
    }

    let supports: Vec<Vector3<f64>> = lib
        .orientations
        .iter()
        .map(|o| Vector3::from(o.r_body).normalize())
        .collect();
    let tests = test_orientations(opts.n_test, opts.seed, &supports, opts.min_angle_rad);
    if tests.len() < opts.n_test {
        return Err(stage(format!(
            "found only {} of {} test orientations at least {:.1}° from every support orientation",
            tests.len(),
            opts.n_test,
            opts.min_angle_rad.to_degrees()
        )));
    }
    let with_hp: Vec<(Vector3<f64>, f64)> =
        tests.iter().map(|r| (*r, particle.height_m(r))).collect();
    let plans = plan_direct_pairs(particle, &manifest, &with_hp, &version, &templates)?;

    // Write and run the jobs that have no cached result.
    let dir_name = format!(
        "{}-direct",
        base.file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "jobs".into())
    );
    let direct_base = base.parent().unwrap_or(&base).join(dir_name);
    let mut todo: Vec<(RunnerJob, String)> = Vec::new();
    let mut queued = std::collections::BTreeSet::new();
    for (k, p) in plans.iter().enumerate() {
        for (job, hash, body) in [
            (&p.pair.copper, &p.copper_hash, Body::Copper),
            (&p.pair.steel, &p.steel_hash, Body::Steel),
        ] {
            if run::load_cached(&results_dir, hash).is_some() || !queued.insert(hash.clone()) {
                continue;
            }
            let id = format!("t{k:02}-{}", body.tag());
            let dir = direct_base.join(&id);
            let cmds = backend
                .write_job(&job.input, &dir)
                .map_err(|e| stage(e.to_string()))?;
            let commands = cmds
                .iter()
                .map(|c| crate::fe::manifest::JobCommand::from_command(c, &dir))
                .collect();
            todo.push((
                RunnerJob {
                    id,
                    dir,
                    commands,
                    depth_max_m: job.input.control.depth_max_m,
                    force_target_n: job.input.control.force_target_n,
                },
                hash.clone(),
            ));
        }
    }
    let n_ran = todo.len();
    if !todo.is_empty() {
        let jobs: Vec<RunnerJob> = todo.iter().map(|t| t.0.clone()).collect();
        run::check_programs(&jobs).map_err(|e| stage(e.to_string()))?;
        let hash_of: std::collections::BTreeMap<&str, &str> = todo
            .iter()
            .map(|(j, h)| (j.id.as_str(), h.as_str()))
            .collect();
        let reports = run::run_jobs(&jobs, &opts.runner, |rj, how, wall_s| {
            let mut result = run::cached_result_of(
                backend.as_ref(),
                &manifest,
                &rj.id,
                hash_of[rj.id.as_str()],
                &rj.dir,
                how,
            )?;
            result.runner_wall_s = wall_s;
            let csv = rj.dir.join(&opts.runner.progress_file);
            run::store_cached(&results_dir, &result, csv.exists().then_some(csv.as_path()))
                .map(|_| ())
                .map_err(|e| format!("cannot store the result in the cache: {e}"))
        });
        let failed: Vec<String> = reports
            .iter()
            .filter(|r| r.outcome != run::JobOutcome::Succeeded)
            .map(|r| format!("{} ({:?})", r.id, r.outcome))
            .collect();
        if !failed.is_empty() {
            return Err(stage(format!(
                "direct FE jobs failed under {}: {}",
                direct_base.display(),
                failed.join("; ")
            )));
        }
    }

    // Errors.
    let mut out = Vec::with_capacity(plans.len());
    for (r, p) in tests.iter().zip(&plans) {
        let get = |h: &str| {
            run::load_cached(&results_dir, h).ok_or_else(|| {
                stage(format!(
                    "no cached result for direct job {h} in {}",
                    results_dir.display()
                ))
            })
        };
        let (cu, st) = (get(&p.copper_hash)?, get(&p.steel_hash)?);
        let error =
            direct_curve_error(&table, r, p.pair.h_p_m, &cu.steps, &st.steps).ok_or_else(|| {
                stage(format!(
                    "direct jobs {} / {} have no step with positive force and depth",
                    p.copper_hash, p.steel_hash
                ))
            })?;
        let nearest = supports
            .iter()
            .map(|s| s.dot(r).clamp(-1.0, 1.0).acos())
            .fold(f64::INFINITY, f64::min);
        out.push(DirectTest {
            r_body: p.pair.r_body,
            nearest_support_rad: nearest,
            hashes: [p.copper_hash.clone(), p.steel_hash.clone()],
            error,
            solver_wall_s: cu.solver_wall_s + st.solver_wall_s,
        });
    }
    let n = out.len().max(1) as f64;
    let mean = |f: &dyn Fn(&DirectTest) -> f64| out.iter().map(f).sum::<f64>() / n;
    let worst = |f: &dyn Fn(&DirectTest) -> f64| out.iter().map(f).fold(0.0, f64::max);
    let gap = |t: &DirectTest| t.error.gap_error_per_hp;
    let force = |t: &DirectTest| t.error.force_error_rel;
    let geo = |t: &DirectTest| t.error.h0_error_per_hp;
    let depth = |t: &DirectTest| t.error.depth_error_rel;
    let cost: f64 = out.iter().map(|t| t.solver_wall_s).sum();
    let n_jobs = lib_hashes.len().max(1);
    let row = KnobRow {
        knob: FE_KNOB.into(),
        setting: format!("{} supports, {} tests", lib.orientations.len(), out.len()),
        error: Some(mean(&gap)),
        error_measure: format!(
            "mean of max_F abs(h*(F) − h(F)) / h_p over {} random non-support orientations, h(F) from direct FE pairs (Eq. 1)",
            out.len()
        ),
        wall_time_s: Some(cost),
        note: format!(
            "FE {} {} ({} accuracy); library {lib_label}; worst {:.2e}; of which abs(h*(0) − h_p)/h_p mean {:.2e}, worst {:.2e} (geometry), deformation max_F abs(Δz* − Δz)/Δz(F_top) mean {:.2e}, worst {:.2e}; rel. force error at fixed h (F ≥ F_top/100): mean {:.2e}, worst {:.2e}; compared up to F_top ≥ {:.0} N; wall = solver time of the {} direct jobs ({n_ran} run now, the rest cached); library: {:.0} s for {n_jobs} jobs; nearest support ≥ {:.1}°",
            manifest.solver,
            manifest.solver_version,
            manifest.accuracy,
            worst(&gap),
            mean(&geo),
            worst(&geo),
            mean(&depth),
            worst(&depth),
            mean(&force),
            worst(&force),
            out.iter().map(|t| t.error.f_top_n).fold(f64::INFINITY, f64::min),
            2 * out.len(),
            lib.provenance.wall_time_s,
            out.iter().map(|t| t.nearest_support_rad).fold(f64::INFINITY, f64::min).to_degrees()
        ),
    };
    Ok((row, out))
}

/// The markdown table of `rows`.
pub fn markdown_table(rows: &[KnobRow]) -> String {
    let mut s = String::from(
        "| knob | setting | error vs finest | error measure | wall time / s | note |\n|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            r.knob,
            r.setting,
            r.error.map_or("n/a".into(), |e| {
                if e == 0.0 {
                    "0 (reference)".into()
                } else {
                    format!("{e:.2e}")
                }
            }),
            r.error_measure,
            r.wall_time_s.map_or("n/a".into(), |w| if w < 0.01 {
                format!("{w:.2e}")
            } else {
                format!("{w:.3}")
            }),
            r.note.replace('|', "/")
        );
    }
    s
}

/// Writes `dir/accuracy.md` (title, `preamble`, the table), `accuracy.json`
/// and `accuracy.png` (error vs wall time, log–log, one series per knob;
/// the references, with error 0, are in the table only). Returns the
/// table text.
pub fn write_accuracy(
    dir: &Path,
    rows: &[KnobRow],
    preamble: &str,
) -> Result<String, AccuracyError> {
    let io = ReportFileError::io;
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let table = markdown_table(rows);
    let png = dir.join("accuracy.png");
    draw_accuracy_png(&png, rows)?;
    let md = format!(
        "# What accuracy costs in time\n\n{preamble}\n\n{table}\n![error vs wall time](accuracy.png)\n"
    );
    let p = dir.join("accuracy.md");
    crate::util::atomic_write(&p, md.as_bytes()).map_err(io(&p))?;
    let p = dir.join("accuracy.json");
    crate::util::atomic_write_json(
        &p,
        &serde_json::json!({ "format": "tribo-accuracy/1", "rows": rows }),
    )
    .map_err(io(&p))?;
    Ok(table)
}

fn draw_accuracy_png(path: &Path, rows: &[KnobRow]) -> Result<(), AccuracyError> {
    use plotters::prelude::*;
    super::plot::init_fonts();
    let err = ReportFileError::plot(path);
    // The references (error 0) cannot sit on a log axis: they are in the
    // table only.
    let pts: Vec<(&str, f64, f64, &str)> = rows
        .iter()
        .filter_map(|r| {
            Some((
                r.knob.as_str(),
                r.wall_time_s?,
                r.error?,
                r.setting.as_str(),
            ))
        })
        .filter(|p| p.1 > 0.0 && p.2 > 0.0)
        .collect();
    let positive: Vec<f64> = pts.iter().map(|p| p.2).filter(|e| *e > 0.0).collect();
    let e_lo = positive.iter().copied().fold(f64::INFINITY, f64::min);
    let e_hi = positive.iter().copied().fold(0.0, f64::max);
    let (e_lo, e_hi) = if e_lo.is_finite() && e_hi > 0.0 {
        (e_lo / 3.0, e_hi * 3.0)
    } else {
        (1e-6, 1.0)
    };
    let t_lo = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let t_hi = pts.iter().map(|p| p.1).fold(0.0, f64::max);
    let (t_lo, t_hi) = if t_lo.is_finite() && t_hi > 0.0 {
        (t_lo / 2.0, t_hi * 2.0)
    } else {
        (1e-3, 1.0)
    };
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "error vs wall time per accuracy knob",
            ("sans-serif", 22).into_font(),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d((t_lo..t_hi).log_scale(), (e_lo..e_hi).log_scale())
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("wall time / s")
        .y_desc("relative error vs finest")
        .x_label_formatter(&|x| format!("{x:.0e}"))
        .y_label_formatter(&|y| format!("{y:.0e}"))
        .draw()
        .map_err(|e| err(e.to_string()))?;
    let mut knobs: Vec<&str> = pts.iter().map(|p| p.0).collect();
    knobs.dedup();
    for (i, knob) in knobs.iter().enumerate() {
        const COLOURS: [RGBColor; 6] = [
            RGBColor(31, 119, 180),
            RGBColor(214, 39, 40),
            RGBColor(44, 160, 44),
            RGBColor(148, 103, 189),
            RGBColor(255, 127, 14),
            RGBColor(23, 190, 207),
        ];
        let colour = COLOURS[i % COLOURS.len()].to_rgba();
        let series: Vec<(f64, f64)> = pts
            .iter()
            .filter(|p| p.0 == *knob)
            .map(|p| (p.1, if p.2 > 0.0 { p.2 } else { e_lo }))
            .collect();
        chart
            .draw_series(LineSeries::new(series.clone(), colour.stroke_width(2)))
            .map_err(|e| err(e.to_string()))?
            .label(*knob)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
        chart
            .draw_series(series.iter().map(|&p| Circle::new(p, 4, colour.filled())))
            .map_err(|e| err(e.to_string()))?;
        for p in pts.iter().filter(|p| p.0 == *knob) {
            let y = if p.2 > 0.0 { p.2 } else { e_lo };
            chart
                .draw_series(std::iter::once(Text::new(
                    p.3.to_string(),
                    (p.1, y),
                    ("sans-serif", 11).into_font(),
                )))
                .map_err(|e| err(e.to_string()))?;
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(e.to_string()))?;
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_ladder_is_stated_not_invented() {
        let dir = tempfile::tempdir().unwrap();
        let rows = fe_ladder_rows(dir.path());
        assert_eq!(rows.len(), 1);
        assert!(rows[0].error.is_none() && rows[0].wall_time_s.is_none());
        assert!(rows[0].note.contains("no FE ladder file"));
    }

    /// The rows read from one ladder file `name` holding `json`.
    fn rows_of_ladder_file(name: &str, json: &str) -> Vec<KnobRow> {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(name), json).unwrap();
        fe_ladder_rows(dir.path())
    }

    #[test]
    fn ladder_file_fields_are_read() {
        let rows = rows_of_ladder_file(
            "ladder-sphere.json",
            r#"{"levels":[{"level":"draft","wall_time_s":3.5,"rel_error_vs_fine":0.04},{"level":"fine","wall_time_s":40.0,"rel_error_vs_fine":0.0}]}"#,
        );
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].setting, "draft");
        assert_eq!(rows[0].error, Some(0.04));
        assert_eq!(rows[0].wall_time_s, Some(3.5));
    }

    #[test]
    fn ladder_runs_with_error_arrays_take_the_largest() {
        let rows = rows_of_ladder_file(
            "ladder-freefem.json",
            r#"{"backend":"freefem","runs":[{"level":"draft","material":"copper","wall_s":16.8,"err_vs_finest":[null,0.05,-0.07,0.01]}]}"#,
        );
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].setting, "draft (copper)");
        assert_eq!(rows[0].error, Some(0.07));
        assert_eq!(rows[0].wall_time_s, Some(16.8));
        assert!(rows[0].note.contains("backend: freefem"));
    }

    #[test]
    fn rtol_reference_has_zero_error() {
        let s = |m: f64| RunStats {
            fn_mean_n: m,
            fn_std_n: 10.0,
            h0_mean_m: 1e-3,
            wall_time_s: 1.0,
            steps: 1,
        };
        let rows = rtol_rows(&[(1e-3, s(310.0)), (1e-6, s(300.0))], "x");
        assert_eq!(rows[0].setting, "1e-3");
        assert!((rows[0].error.unwrap() - 10.0 / 300.0).abs() < 1e-12);
        assert_eq!(rows[1].error, Some(0.0));
    }
}
