//! Designs of experiments (docs/model.md §2.5): the paper's one-factor-at-a-time
//! design repeated over seeds, and its report — per factor (n_p, v_T, F_g)
//! violin plots (kernel density) with box, mean, min and max of h0, ḣ0 and
//! F_N; per test the maximum imprint depth and the processed area with
//! Student-t confidence intervals across seeds; the invariants of every
//! run (mean F_N / F_g, momentum balance, mean ḣ0).
//!
//! This module only aggregates and draws: the runs themselves come from
//! [`crate::scene::pipeline`], driven by `tribo doe`.

use super::stats::{kde, MeanInterval, Summary};
use super::ReportFileError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Confidence level of the intervals across seeds.
pub const CONFIDENCE: f64 = 0.95;

/// Errors writing a DOE report.
#[derive(Debug, thiserror::Error)]
pub enum DoeError {
    /// Writing a file or drawing a plot failed.
    #[error(transparent)]
    File(#[from] ReportFileError),
    /// No run to report.
    #[error("the design produced no successful run; see the errors above")]
    Empty,
}

/// Tolerance of the invariant check on mean F_N / F_g (a finite run has
/// sampling noise; far outside this the run is suspect).
pub const FN_RATIO_TOL: f64 = 0.1;
/// Tolerance of the momentum balance check, relative to F_g.
pub const MOMENTUM_TOL: f64 = 1e-6;

/// Whether a run passes the invariant checks: mean F_N/F_g within
/// [`FN_RATIO_TOL`] of 1, h0 > 0 throughout, momentum error below
/// [`MOMENTUM_TOL`].
pub fn invariants_hold(r: &RunRecord) -> bool {
    (r.mean_fn_over_fg - 1.0).abs() <= FN_RATIO_TOL
        && r.h0_m.min > 0.0
        && r.momentum_relative_error <= MOMENTUM_TOL
}

/// The factors of a design point (docs/model.md §2.5): n_p, v_T, F_g. Flattened
/// into the JSON of [`RunRecord`] and [`PointSummary`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DesignFactors {
    /// n_p.
    pub n_particles: usize,
    /// v_T, m/s.
    pub v_t_m_per_s: f64,
    /// F_g, N.
    pub f_g_n: f64,
}

impl DesignFactors {
    /// Bit-exact key of the factor values (for grouping design points).
    fn key(&self) -> [u64; 3] {
        [
            self.n_particles as u64,
            self.v_t_m_per_s.to_bits(),
            self.f_g_n.to_bits(),
        ]
    }
}

/// Everything a DOE report needs from one run (one scene, one seed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Scene name (the design point / test).
    pub scene: String,
    /// Seed of this repeat.
    pub seed: u64,
    /// n_p, v_T, F_g.
    #[serde(flatten)]
    pub factors: DesignFactors,
    /// F_N over the statistics window (uniform output times), N.
    pub fn_n: Summary,
    /// h0 over the statistics window, m.
    pub h0_m: Summary,
    /// ḣ0 over the statistics window, m/s.
    pub h0dot_m_per_s: Summary,
    /// Mean F_N / F_g (invariant: ≈ 1 over a long run).
    pub mean_fn_over_fg: f64,
    /// Momentum balance: |F_g + m2·Δż2/T − mean F_N| / F_g over the
    /// statistics window (0 for the continuous model).
    pub momentum_relative_error: f64,
    /// Maximum imprint depth, m (None without the topography effect).
    pub max_depth_m: Option<f64>,
    /// Processed-area fraction A_pro/A_tot (None without topography).
    pub processed_fraction: Option<f64>,
    /// Accepted integrator steps.
    pub steps_accepted: u64,
    /// Force evaluations beyond the last library point.
    pub extrapolated_evaluations: u64,
    /// Wall time of the run (dynamics + topography), s. Written only to
    /// `timings.json`, so that the other report files are byte-identical
    /// for the same design and seeds.
    #[serde(skip)]
    pub wall_time_s: f64,
    /// Curve library used (path or "analytic: …").
    pub library: String,
    /// Interpolation over orientation (`paper` or `exact_height`; records
    /// written before the mode was recorded used `paper`).
    #[serde(default = "paper_interpolation")]
    pub interpolation: String,
    /// Folder of this run's own outputs, relative to the DOE folder.
    pub run_dir: String,
    /// The run's physical sanity flags (summary.json → `sanity`), one
    /// message each; empty when every check passed.
    #[serde(default)]
    pub sanity_flags: Vec<String>,
    /// Per particle kind, for a scene with several kinds (`[[particles]]`,
    /// docs/model.md §5.3); empty (and not written) for one kind.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub kinds: Vec<KindRecord>,
}

impl RunRecord {
    /// A record of `scene`, `factors` and `seed` with neutral numbers: F_N,
    /// h0 and ḣ0 summaries of the samples [1, 2], mean F_N/F_g = 1, no
    /// momentum error, no topography, one step, library `analytic`,
    /// interpolation `paper`, no flags, one kind. For building reports in
    /// tests and examples; set the fields a case needs with
    /// `RunRecord { max_depth_m: …, ..RunRecord::placeholder(…) }`.
    pub fn placeholder(scene: &str, factors: DesignFactors, seed: u64) -> RunRecord {
        let s = Summary::of(&[1.0, 2.0]).unwrap_or(Summary::EMPTY);
        RunRecord {
            scene: scene.into(),
            seed,
            factors,
            fn_n: s,
            h0_m: s,
            h0dot_m_per_s: s,
            mean_fn_over_fg: 1.0,
            momentum_relative_error: 0.0,
            max_depth_m: None,
            processed_fraction: None,
            steps_accepted: 1,
            extrapolated_evaluations: 0,
            wall_time_s: 0.0,
            library: "analytic".into(),
            interpolation: "paper".into(),
            run_dir: String::new(),
            sanity_flags: Vec::new(),
            kinds: Vec::new(),
        }
    }
}

/// One particle kind of a run with several kinds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KindRecord {
    /// Kind name (`[[particles]] name`).
    pub name: String,
    /// Number fraction asked for.
    pub fraction: f64,
    /// Particles of this kind.
    pub n_particles: usize,
    /// Time-mean of this kind's Σ F_k over the statistics window, N.
    pub mean_fn_n: f64,
    /// Its share of the time-mean total F_N (the shares sum to 1).
    pub fn_share: f64,
    /// Mean drawn grain size (equivalent-volume diameter), m.
    pub mean_size_m: f64,
}

impl KindRecord {
    /// The records of a run's kind summaries; empty for fewer than two kinds.
    pub fn from_summaries(kinds: Option<&[crate::dynamics::output::KindSummary]>) -> Vec<Self> {
        match kinds {
            Some(k) if k.len() > 1 => k
                .iter()
                .map(|k| KindRecord {
                    name: k.name.clone(),
                    fraction: k.fraction,
                    n_particles: k.n_particles,
                    mean_fn_n: k.mean_fn_n,
                    fn_share: k.fn_share,
                    mean_size_m: k.drawn_sizes.mean_m,
                })
                .collect(),
            _ => Vec::new(),
        }
    }
}

fn paper_interpolation() -> String {
    "paper".into()
}

/// Time samples of one run for the distribution plots (uniform output
/// times in the statistics window, thinned to at most [`MAX_SAMPLES`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunSamples {
    /// F_N, N.
    pub fn_n: Vec<f64>,
    /// h0, m.
    pub h0_m: Vec<f64>,
    /// ḣ0, m/s.
    pub h0dot_m_per_s: Vec<f64>,
}

/// Largest number of time samples kept per run for the plots.
pub const MAX_SAMPLES: usize = 4000;

impl RunSamples {
    /// Thins `x` to at most [`MAX_SAMPLES`] evenly spaced values.
    pub fn thin(x: &[f64]) -> Vec<f64> {
        if x.len() <= MAX_SAMPLES {
            return x.to_vec();
        }
        let step = x.len() as f64 / MAX_SAMPLES as f64;
        (0..MAX_SAMPLES)
            .map(|i| x[((i as f64 * step) as usize).min(x.len() - 1)])
            .collect()
    }
}

/// The three factors of the paper's design.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Factor {
    /// Number of particles n_p.
    NParticles,
    /// Disc velocity v_T.
    VT,
    /// Dead-weight load F_g.
    FG,
}

impl Factor {
    /// All three.
    pub const ALL: [Factor; 3] = [Factor::NParticles, Factor::VT, Factor::FG];

    /// Label with unit.
    pub fn label(self) -> &'static str {
        match self {
            Factor::NParticles => "n_p",
            Factor::VT => "v_T / (m/s)",
            Factor::FG => "F_g / N",
        }
    }

    /// File-name tag.
    pub fn tag(self) -> &'static str {
        match self {
            Factor::NParticles => "n_p",
            Factor::VT => "v_t",
            Factor::FG => "f_g",
        }
    }

    /// The factor's value in a run.
    pub fn value(self, r: &RunRecord) -> f64 {
        match self {
            Factor::NParticles => r.factors.n_particles as f64,
            Factor::VT => r.factors.v_t_m_per_s,
            Factor::FG => r.factors.f_g_n,
        }
    }
}

/// Key of a design point's factor values (bit-exact, for grouping).
fn point_key(r: &RunRecord) -> [u64; 3] {
    r.factors.key()
}

/// For one factor: the design points whose other two factors equal the
/// most common combination among the runs (the OFAT baseline), as
/// (factor value, scene names) sorted by value. Empty when the factor takes
/// fewer than two values there.
pub fn factor_levels(runs: &[RunRecord], f: Factor) -> Vec<(f64, Vec<String>)> {
    let others = |r: &RunRecord| -> [u64; 2] {
        let k = point_key(r);
        match f {
            Factor::NParticles => [k[1], k[2]],
            Factor::VT => [k[0], k[2]],
            Factor::FG => [k[0], k[1]],
        }
    };
    // Count distinct design points (scenes) per baseline, not runs.
    let mut per_base: BTreeMap<[u64; 2], BTreeMap<u64, Vec<String>>> = BTreeMap::new();
    for r in runs {
        let names = per_base
            .entry(others(r))
            .or_default()
            .entry(f.value(r).to_bits())
            .or_default();
        if !names.contains(&r.scene) {
            names.push(r.scene.clone());
        }
    }
    let Some((_, levels)) = per_base
        .into_iter()
        .max_by_key(|(base, lv)| (lv.len(), std::cmp::Reverse(*base)))
    else {
        return Vec::new();
    };
    if levels.len() < 2 {
        return Vec::new();
    }
    let mut out: Vec<(f64, Vec<String>)> = levels
        .into_iter()
        .map(|(bits, names)| (f64::from_bits(bits), names))
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// Per design point (scene): the cross-seed aggregates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointSummary {
    /// Scene name.
    pub scene: String,
    /// n_p, v_T, F_g.
    #[serde(flatten)]
    pub factors: DesignFactors,
    /// Number of seeds that ran.
    pub seeds: usize,
    /// Mean F_N across seeds (t-interval), N.
    pub mean_fn_n: Option<MeanInterval>,
    /// Mean h0 across seeds, m.
    pub mean_h0_m: Option<MeanInterval>,
    /// Maximum imprint depth across seeds, m.
    pub max_depth_m: Option<MeanInterval>,
    /// Processed-area fraction across seeds.
    pub processed_fraction: Option<MeanInterval>,
}

/// Aggregates the runs per scene (in order of first appearance).
pub fn point_summaries(runs: &[RunRecord]) -> Vec<PointSummary> {
    let mut order: Vec<String> = Vec::new();
    for r in runs {
        if !order.contains(&r.scene) {
            order.push(r.scene.clone());
        }
    }
    order
        .into_iter()
        .map(|name| {
            let rs: Vec<&RunRecord> = runs.iter().filter(|r| r.scene == name).collect();
            let col = |f: &dyn Fn(&RunRecord) -> Option<f64>| -> Vec<f64> {
                rs.iter().filter_map(|r| f(r)).collect()
            };
            PointSummary {
                scene: name.clone(),
                factors: rs[0].factors,
                seeds: rs.len(),
                mean_fn_n: MeanInterval::t_interval(&col(&|r| Some(r.fn_n.mean)), CONFIDENCE),
                mean_h0_m: MeanInterval::t_interval(&col(&|r| Some(r.h0_m.mean)), CONFIDENCE),
                max_depth_m: MeanInterval::t_interval(&col(&|r| r.max_depth_m), CONFIDENCE),
                processed_fraction: MeanInterval::t_interval(
                    &col(&|r| r.processed_fraction),
                    CONFIDENCE,
                ),
            }
        })
        .collect()
}

/// The three plotted quantities: (name, unit label, scale to the unit, accessor).
type Quantity = (
    &'static str,
    &'static str,
    f64,
    fn(&RunSamples) -> &Vec<f64>,
);

const QUANTITIES: [Quantity; 3] = [
    ("h0", "h0 / mm", 1e3, |s| &s.h0_m),
    ("h0dot", "dh0/dt / (mm/s)", 1e3, |s| &s.h0dot_m_per_s),
    ("F_N", "F_N / N", 1.0, |s| &s.fn_n),
];

/// What [`write_report`] wrote.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReportFiles {
    /// report.md.
    pub report_md: PathBuf,
    /// doe.json.
    pub doe_json: PathBuf,
    /// doe.csv.
    pub doe_csv: PathBuf,
    /// timings.json (the runs' wall times).
    pub timings_json: PathBuf,
    /// Every PNG.
    pub pngs: Vec<PathBuf>,
    /// The SVG beside every PNG (same drawing).
    pub svgs: Vec<PathBuf>,
}

/// Writes `dir/report.md`, `dir/doe.json`, `dir/doe.csv`, the PNGs and
/// `dir/timings.json` (wall times, the only file that varies between
/// identical runs).
/// `samples[i]` belongs to `runs[i]`; `failures` lists (scene, seed, error)
/// of runs that failed (reported, not hidden); `title` heads the report.
pub fn write_report(
    dir: &Path,
    title: &str,
    runs: &[RunRecord],
    samples: &[RunSamples],
    failures: &[(String, u64, String)],
) -> Result<ReportFiles, DoeError> {
    if runs.is_empty() {
        return Err(DoeError::Empty);
    }
    let io = ReportFileError::io;
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let points = point_summaries(runs);
    let mut files = ReportFiles {
        report_md: dir.join("report.md"),
        doe_json: dir.join("doe.json"),
        doe_csv: dir.join("doe.csv"),
        timings_json: dir.join("timings.json"),
        pngs: Vec::new(),
        svgs: Vec::new(),
    };

    // Per factor: distributions of h0, ḣ0, F_N per level.
    let mut factor_sections = String::new();
    for f in Factor::ALL {
        let levels = factor_levels(runs, f);
        if levels.is_empty() {
            let _ = writeln!(
                factor_sections,
                "### Factor {}\n\nNot varied in this design (fewer than two levels at a common baseline).\n",
                f.label()
            );
            continue;
        }
        let png = dir.join(format!("factor-{}.png", f.tag()));
        let mut pooled: Vec<Vec<RunSamples>> = Vec::new();
        for (_, names) in &levels {
            pooled.push(
                runs.iter()
                    .zip(samples)
                    .filter(|(r, _)| names.contains(&r.scene))
                    .map(|(_, s)| s.clone())
                    .collect(),
            );
        }
        let fig = FactorFigure {
            factor: f,
            levels: &levels,
            pooled: &pooled,
            baseline: baseline_text(runs, f, &levels),
        };
        let [png, svg] = super::plot::write_figure(&fig, &png).map_err(figure_err)?;
        files.pngs.push(png.clone());
        files.svgs.push(svg);
        let _ = writeln!(
            factor_sections,
            "### Factor {}\n\n![{}]({})\n\nPooled over every seed; violin = Gaussian kernel density \
             (Silverman bandwidth, trimmed at min/max; for F_N only the values > 0, reflected at 0), \
             orange bar at 0 = share of time with F_N = 0 (no particle loaded), box = quartiles, \
             red line = median, whiskers = 5th–95th percentiles, dot = mean. Axes end at the 0.5th/99.5th \
             percentiles of the pooled values; the maximum beyond is written above its level.\n",
            f.label(),
            f.tag(),
            png.file_name().unwrap_or_default().to_string_lossy()
        );
        let _ = writeln!(
            factor_sections,
            "| {} | scenes | runs | h0 mean / mm | h0 min | h0 max | ḣ0 mean / (mm/s) | ḣ0 min | ḣ0 max | F_N mean / N | F_N min | F_N max |\n|---|---|---|---|---|---|---|---|---|---|---|---|",
            f.label()
        );
        for ((v, names), runs_at) in levels.iter().zip(&pooled) {
            let cat = |q: fn(&RunSamples) -> &Vec<f64>| -> Vec<f64> {
                runs_at.iter().flat_map(|s| q(s).iter().copied()).collect()
            };
            let sh = Summary::of(&cat(|s| &s.h0_m));
            let sd = Summary::of(&cat(|s| &s.h0dot_m_per_s));
            let sf = Summary::of(&cat(|s| &s.fn_n));
            let three = |s: Option<Summary>, k: f64| match s {
                Some(s) => format!("{:.4} | {:.4} | {:.4}", s.mean * k, s.min * k, s.max * k),
                None => "– | – | –".into(),
            };
            let _ = writeln!(
                factor_sections,
                "| {} | {} | {} | {} | {} | {} |",
                fmt_value(*v),
                names.join(", "),
                runs_at.len(),
                three(sh, 1e3),
                three(sd, 1e3),
                three(sf, 1.0)
            );
        }
        factor_sections.push('\n');
    }

    // Per test: max depth and processed area with t-intervals.
    let has_topo = runs.iter().any(|r| r.max_depth_m.is_some());
    let mut test_section = String::new();
    if has_topo {
        let png = dir.join("topography-per-test.png");
        let fig = TopographyFigure {
            title: format!("Imprint topography per test: {title}"),
            groups: topography_groups(runs, &points),
            runs,
        };
        let [png, svg] = super::plot::write_figure(&fig, &png).map_err(figure_err)?;
        files.pngs.push(png.clone());
        files.svgs.push(svg);
        let _ = writeln!(
            test_section,
            "![topography per test]({})\n",
            png.file_name().unwrap_or_default().to_string_lossy()
        );
    }
    let _ = writeln!(
        test_section,
        "| scene | n_p | v_T / (m/s) | F_g / N | seeds | mean F_N / N (±{p}%) | mean h0 / mm (±{p}%) | max depth / µm (±{p}%) | processed area / % (±{p}%) |\n|---|---|---|---|---|---|---|---|---|",
        p = (CONFIDENCE * 100.0).round()
    );
    for p in &points {
        let ci = |m: &Option<MeanInterval>, k: f64, digits: usize| match m {
            Some(m) if m.half_width.is_finite() => {
                format!(
                    "{:.*} ± {:.*}",
                    digits,
                    m.mean * k,
                    digits,
                    m.half_width * k
                )
            }
            Some(m) => format!("{:.*} (1 seed)", digits, m.mean * k),
            None => "–".into(),
        };
        let _ = writeln!(
            test_section,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            p.scene,
            p.factors.n_particles,
            fmt_value(p.factors.v_t_m_per_s),
            fmt_value(p.factors.f_g_n),
            p.seeds,
            ci(&p.mean_fn_n, 1.0, 2),
            ci(&p.mean_h0_m, 1e3, 4),
            ci(&p.max_depth_m, 1e6, 2),
            ci(&p.processed_fraction, 100.0, 3),
        );
    }

    // Invariants per run.
    let mut inv = String::from(
        "| scene | seed | mean F_N / F_g | momentum error / F_g | mean ḣ0 / (µm/s) | steps | extrapolated evals | check |\n|---|---|---|---|---|---|---|---|\n",
    );
    let suspects: Vec<&RunRecord> = runs.iter().filter(|r| !invariants_hold(r)).collect();
    for r in runs {
        let _ = writeln!(
            inv,
            "| {} | {} | {:.4} | {:.2e} | {:.3} | {} | {} | {} |",
            r.scene,
            r.seed,
            r.mean_fn_over_fg,
            r.momentum_relative_error,
            r.h0dot_m_per_s.mean * 1e6,
            r.steps_accepted,
            r.extrapolated_evaluations,
            if invariants_hold(r) {
                "ok"
            } else {
                "**SUSPECT**"
            }
        );
    }

    let libraries: Vec<&str> = {
        let mut l: Vec<&str> = runs.iter().map(|r| r.library.as_str()).collect();
        l.sort();
        l.dedup();
        l
    };
    let interpolations: Vec<&str> = {
        let mut l: Vec<&str> = runs.iter().map(|r| r.interpolation.as_str()).collect();
        l.sort();
        l.dedup();
        l
    };
    let mut md = String::new();
    let _ = writeln!(md, "# {title}\n");
    let _ = writeln!(
        md,
        "{} runs ({} design points × seeds); curve libraries: {}; interpolation over orientation: {}.\n\nAll statistics use the uniformly spaced output times after the settling travel. Intervals across seeds are two-sided Student-t intervals of the mean at {:.0} %. Every number is in `doe.json` and `doe.csv`.\n",
        runs.len(),
        points.len(),
        libraries.join("; "),
        interpolations.join(", "),
        CONFIDENCE * 100.0
    );
    if !suspects.is_empty() {
        let _ = writeln!(
            md,
            "## Runs that violate the invariants\n\nmean F_N/F_g outside [{:.2}, {:.2}], a gap h0 ≤ 0, or a momentum error above {:.0e}; they are included in every statistic below — check them:\n",
            1.0 - FN_RATIO_TOL,
            1.0 + FN_RATIO_TOL,
            MOMENTUM_TOL
        );
        for r in &suspects {
            let _ = writeln!(
                md,
                "- {} seed {}: mean F_N/F_g = {:.4}, h0 min = {:.4} mm, momentum error {:.2e} (outputs in `{}`)",
                r.scene,
                r.seed,
                r.mean_fn_over_fg,
                r.h0_m.min * 1e3,
                r.momentum_relative_error,
                r.run_dir
            );
        }
        md.push('\n');
    }
    let flagged: Vec<&RunRecord> = runs.iter().filter(|r| !r.sanity_flags.is_empty()).collect();
    if !flagged.is_empty() {
        let _ = writeln!(
            md,
            "## Runs with sanity flags\n\nThe physical sanity checks of docs/model.md §2.4 (each run's `summary.json` → `sanity`); they are included in every statistic below:\n"
        );
        for r in &flagged {
            for m in &r.sanity_flags {
                let _ = writeln!(
                    md,
                    "- {} seed {}: {m} (outputs in `{}`)",
                    r.scene, r.seed, r.run_dir
                );
            }
        }
        md.push('\n');
    }
    if !failures.is_empty() {
        let _ = writeln!(md, "## Failed runs\n");
        for (s, seed, e) in failures {
            let _ = writeln!(md, "- {s}, seed {seed}: {e}");
        }
        md.push('\n');
    }
    let _ = writeln!(md, "## Per factor\n\n{factor_sections}");
    let _ = writeln!(md, "## Per test\n\n{test_section}");
    let _ = writeln!(
        md,
        "## Invariants of each run\n\nOver a long run mean F_N/F_g → 1 and mean ḣ0 → 0; the momentum balance F_g + m2·Δż2/T = mean F_N holds exactly for the continuous model, so its error measures the integration.\n\n{inv}"
    );
    if runs.iter().any(|r| !r.kinds.is_empty()) {
        let _ = writeln!(
            md,
            "\n## Per particle kind\n\nEach kind's particles, mean drawn size and time-mean share of F_N (docs/model.md §5.3; the kinds' forces sum to F_N).\n\n\
             | scene | seed | kind | fraction | particles | mean size / µm | mean F_N / N | share of F_N / % |\n|---|---|---|---|---|---|---|---|"
        );
        for r in runs {
            for k in &r.kinds {
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {} | {} | {:.2} | {:.4} | {:.3} |",
                    r.scene,
                    r.seed,
                    k.name,
                    fmt_value(k.fraction),
                    k.n_particles,
                    k.mean_size_m * 1e6,
                    k.mean_fn_n,
                    k.fn_share * 100.0
                );
            }
        }
    }
    crate::util::atomic_write(&files.report_md, md.as_bytes()).map_err(io(&files.report_md))?;

    let json = serde_json::json!({
        "format": "tribo-doe/1",
        "title": title,
        "confidence": CONFIDENCE,
        "runs": runs,
        "invariants_hold": runs.iter().map(invariants_hold).collect::<Vec<_>>(),
        "points": points,
        "failures": failures.iter().map(|(s, seed, e)| serde_json::json!({"scene": s, "seed": seed, "error": e})).collect::<Vec<_>>(),
    });
    crate::util::atomic_write_json(&files.doe_json, &json).map_err(io(&files.doe_json))?;
    crate::util::atomic_write(&files.doe_csv, runs_csv(runs).as_bytes())
        .map_err(io(&files.doe_csv))?;
    let timings = serde_json::json!({
        "format": "tribo-timings/1",
        "runs": runs.iter().map(|r| serde_json::json!({
            "scene": r.scene, "seed": r.seed, "wall_time_s": r.wall_time_s,
        })).collect::<Vec<_>>(),
    });
    crate::util::atomic_write_json(&files.timings_json, &timings)
        .map_err(io(&files.timings_json))?;
    Ok(files)
}

/// One CSV row per run, every number of [`RunRecord`] (SI units in the
/// column names).
pub fn runs_csv(runs: &[RunRecord]) -> String {
    let mut s = String::from(
        "scene,seed,n_particles,v_t_m_per_s,f_g_n,\
         fn_mean_n,fn_std_n,fn_min_n,fn_q1_n,fn_median_n,fn_q3_n,fn_max_n,\
         h0_mean_m,h0_std_m,h0_min_m,h0_max_m,\
         h0dot_mean_m_per_s,h0dot_std_m_per_s,h0dot_min_m_per_s,h0dot_max_m_per_s,\
         mean_fn_over_fg,momentum_relative_error,max_depth_m,processed_fraction,\
         steps_accepted,extrapolated_evaluations,library,interpolation,run_dir",
    );
    // Per-kind columns (scenes with several kinds only): the union of the
    // kind names in order of first appearance.
    let mut kind_names: Vec<&str> = Vec::new();
    for k in runs.iter().flat_map(|r| &r.kinds) {
        if !kind_names.contains(&k.name.as_str()) {
            kind_names.push(&k.name);
        }
    }
    for k in &kind_names {
        let _ = write!(s, ",n_{k},mean_size_{k}_m,fn_{k}_mean_n,fn_{k}_share");
    }
    s.push('\n');
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:e}"));
    for r in runs {
        let _ = write!(
            s,
            "{},{},{},{},{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{},{},{},{},\"{}\",{},{}",
            r.scene,
            r.seed,
            r.factors.n_particles,
            r.factors.v_t_m_per_s,
            r.factors.f_g_n,
            r.fn_n.mean,
            r.fn_n.std,
            r.fn_n.min,
            r.fn_n.q1,
            r.fn_n.median,
            r.fn_n.q3,
            r.fn_n.max,
            r.h0_m.mean,
            r.h0_m.std,
            r.h0_m.min,
            r.h0_m.max,
            r.h0dot_m_per_s.mean,
            r.h0dot_m_per_s.std,
            r.h0dot_m_per_s.min,
            r.h0dot_m_per_s.max,
            r.mean_fn_over_fg,
            r.momentum_relative_error,
            opt(r.max_depth_m),
            opt(r.processed_fraction),
            r.steps_accepted,
            r.extrapolated_evaluations,
            r.library.replace('"', "'"),
            r.interpolation,
            r.run_dir
        );
        for name in &kind_names {
            match r.kinds.iter().find(|k| k.name == *name) {
                Some(k) => {
                    let _ = write!(
                        s,
                        ",{},{:e},{:e},{:e}",
                        k.n_particles, k.mean_size_m, k.mean_fn_n, k.fn_share
                    );
                }
                None => s.push_str(",,,,"),
            }
        }
        s.push('\n');
    }
    s
}

use super::plot::fmt_value;

/// A figure error as the report's file error.
fn figure_err(e: super::plot::FigureError) -> DoeError {
    DoeError::File(match e {
        super::plot::FigureError::Io { path, source } => ReportFileError::Io { path, source },
        super::plot::FigureError::Draw { path, reason } => ReportFileError::Plot { path, reason },
    })
}

/// The values of the two factors held fixed while `f` varies, e.g.
/// "v_T = 0.12 m/s, F_g = 300 N", from the first run at the first level.
fn baseline_text(runs: &[RunRecord], f: Factor, levels: &[(f64, Vec<String>)]) -> String {
    let Some(r) = levels
        .first()
        .and_then(|(_, names)| runs.iter().find(|r| names.contains(&r.scene)))
    else {
        return String::new();
    };
    let d = r.factors;
    let parts = [
        (Factor::NParticles, format!("n_p = {}", d.n_particles)),
        (
            Factor::VT,
            format!("v_T = {} m/s", fmt_value(d.v_t_m_per_s)),
        ),
        (Factor::FG, format!("F_g = {} N", fmt_value(d.f_g_n))),
    ];
    parts
        .into_iter()
        .filter(|(g, _)| *g != f)
        .map(|(_, t)| t)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Lower and upper axis percentiles of the distribution plots (the
/// maximum beyond the upper one is written on the figure).
pub const AXIS_PERCENTILES: (f64, f64) = (0.5, 99.5);

/// Violins of h0, ḣ0 and F_N over the levels of one factor, pooled over
/// seeds. F_N is non-negative with a point mass at 0 (loss of contact): its
/// violin is the reflected KDE of the values > 0 and the mass at 0 is a bar
/// with its percentage.
struct FactorFigure<'a> {
    factor: Factor,
    levels: &'a [(f64, Vec<String>)],
    pooled: &'a [Vec<RunSamples>],
    baseline: String,
}

/// Amber of the F_N = 0 bar.
const ZERO_COLOUR: plotters::style::RGBColor = plotters::style::RGBColor(230, 120, 0);
/// Fill of the violins.
const VIOLIN_COLOUR: plotters::style::RGBColor = plotters::style::RGBColor(70, 110, 200);

impl super::plot::Figure for FactorFigure<'_> {
    fn size_px(&self) -> (u32, u32) {
        (1800, 860)
    }

    fn draw<DB: plotters::prelude::DrawingBackend>(
        &self,
        root: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), String> {
        use super::plot::{fmt_tick, msg, AXIS_PX, CAPTION_PX, NOTE_PX, TICK_PX, TITLE_PX};
        use plotters::prelude::*;
        let f = self.factor;
        let tests: Vec<String> = self
            .levels
            .iter()
            .map(|(_, names)| {
                names
                    .iter()
                    .map(|n| short_name(n))
                    .collect::<Vec<_>>()
                    .join("+")
            })
            .collect();
        let n_runs: usize = self.pooled.iter().map(|p| p.len()).sum();
        let title = format!(
            "Distributions over {}  ({}; {} runs pooled over seeds)",
            f.label(),
            self.baseline,
            n_runs
        );
        let body = root.titled(&title, ("sans-serif", TITLE_PX)).map_err(msg)?;
        let (plots, legend) = body.split_vertically(860 - 60 - 130);
        let panels = plots.split_evenly((1, 3));
        let x_desc = format!("{}   (tests {})", f.label(), tests.join(", "));
        for (panel, (qname, qlabel, k, q)) in panels.iter().zip(QUANTITIES) {
            let nonneg = qname == "F_N";
            let data: Vec<Vec<f64>> = self
                .pooled
                .iter()
                .map(|runs| {
                    runs.iter()
                        .flat_map(|s| q(s).iter().map(|v| v * k))
                        .filter(|v| v.is_finite())
                        .collect()
                })
                .collect();
            let mut all: Vec<f64> = data.iter().flatten().copied().collect();
            all.sort_by(f64::total_cmp);
            let (mut lo, mut hi) = (
                super::stats::quantile_sorted(&all, AXIS_PERCENTILES.0 / 100.0),
                super::stats::quantile_sorted(&all, AXIS_PERCENTILES.1 / 100.0),
            );
            if nonneg {
                lo = 0.0;
            }
            if !(lo.is_finite() && hi.is_finite()) {
                (lo, hi) = (0.0, 1.0);
            }
            if hi <= lo {
                hi = lo + lo.abs().max(1.0) * 0.1;
            }
            let span = hi - lo;
            // Room below 0 for the F_N = 0 bar (or below lo for the min
            // notes) and on top for the max notes.
            let (y0, y1) = if nonneg {
                (-0.08 * span, hi + 0.1 * span)
            } else {
                (lo - 0.1 * span, hi + 0.1 * span)
            };
            let n = self.levels.len();
            let names: Vec<String> = self.levels.iter().map(|(v, _)| fmt_value(*v)).collect();
            let mut chart = ChartBuilder::on(panel)
                .caption(
                    qlabel.split(" / ").next().unwrap_or(qname),
                    ("sans-serif", CAPTION_PX),
                )
                .margin(14)
                .x_label_area_size(75)
                .y_label_area_size(105)
                .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), y0..y1)
                .map_err(msg)?;
            chart
                .configure_mesh()
                .x_desc(x_desc.as_str())
                .y_desc(qlabel)
                .label_style(("sans-serif", TICK_PX))
                .axis_desc_style(("sans-serif", AXIS_PX))
                .x_labels(n)
                .x_label_formatter(&|x| {
                    let i = x.round();
                    if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < names.len() {
                        names[i as usize].clone()
                    } else {
                        String::new()
                    }
                })
                .light_line_style(TRANSPARENT)
                .bold_line_style(BLACK.mix(0.12))
                .y_label_formatter(&|v| {
                    if (nonneg && *v < 0.0) || *v < lo - 0.02 * span || *v > hi + 0.02 * span {
                        String::new()
                    } else {
                        fmt_tick(*v)
                    }
                })
                .disable_x_mesh()
                .draw()
                .map_err(msg)?;
            for (i, d) in data.iter().enumerate() {
                let Some(s) = Summary::of(d) else { continue };
                let x = i as f64;
                let mut sorted = d.clone();
                sorted.sort_by(f64::total_cmp);
                let p5 = super::stats::quantile_sorted(&sorted, 0.05);
                let p95 = super::stats::quantile_sorted(&sorted, 0.95);
                // The violin: KDE trimmed at the data range and the axis.
                let (pts, dens, zero_fraction) = if nonneg {
                    match super::stats::density_with_zero_atom(d, 200) {
                        Some(z) => (z.x, z.density, z.zero_fraction),
                        None => (Vec::new(), Vec::new(), 0.0),
                    }
                } else {
                    let (p, dd) = kde(d, 200);
                    (p, dd, 0.0)
                };
                let pos_min = if nonneg {
                    d.iter()
                        .copied()
                        .filter(|v| *v > 0.0)
                        .fold(f64::INFINITY, f64::min)
                } else {
                    s.min
                };
                let kept: Vec<(f64, f64)> = pts
                    .iter()
                    .zip(&dens)
                    .filter(|(y, _)| **y >= pos_min.min(s.max).max(lo) && **y <= s.max.min(hi))
                    .map(|(y, p)| (*y, *p))
                    .collect();
                let dmax = kept.iter().map(|p| p.1).fold(0.0, f64::max);
                if dmax > 0.0 && kept.len() > 1 {
                    let w = 0.42 / dmax;
                    let mut poly: Vec<(f64, f64)> =
                        kept.iter().map(|(y, p)| (x - p * w, *y)).collect();
                    poly.extend(kept.iter().rev().map(|(y, p)| (x + p * w, *y)));
                    chart
                        .draw_series(std::iter::once(Polygon::new(poly, VIOLIN_COLOUR.mix(0.3))))
                        .map_err(msg)?;
                }
                if nonneg && zero_fraction > 0.0 {
                    let hw = 0.45 * zero_fraction.sqrt();
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(x - hw, -0.055 * span), (x + hw, -0.01 * span)],
                            ZERO_COLOUR.filled(),
                        )))
                        .map_err(msg)?;
                    chart
                        .draw_series(std::iter::once(Text::new(
                            format!("{:.0} %", zero_fraction * 100.0),
                            (x + hw + 0.03, -0.012 * span),
                            ("sans-serif", NOTE_PX - 2).into_font().color(&ZERO_COLOUR),
                        )))
                        .map_err(msg)?;
                }
                let clamp = |v: f64| v.clamp(lo.min(0.0).max(y0), hi);
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x - 0.08, clamp(s.q1)), (x + 0.08, clamp(s.q3))],
                        BLACK.stroke_width(2),
                    )))
                    .map_err(msg)?;
                chart
                    .draw_series([
                        PathElement::new(
                            vec![(x, clamp(p5)), (x, clamp(s.q1))],
                            BLACK.stroke_width(2),
                        ),
                        PathElement::new(
                            vec![(x, clamp(s.q3)), (x, clamp(p95))],
                            BLACK.stroke_width(2),
                        ),
                        PathElement::new(
                            vec![(x - 0.05, clamp(p5)), (x + 0.05, clamp(p5))],
                            BLACK.stroke_width(2),
                        ),
                        PathElement::new(
                            vec![(x - 0.05, clamp(p95)), (x + 0.05, clamp(p95))],
                            BLACK.stroke_width(2),
                        ),
                        PathElement::new(
                            vec![(x - 0.08, clamp(s.median)), (x + 0.08, clamp(s.median))],
                            RED.stroke_width(3),
                        ),
                    ])
                    .map_err(msg)?;
                chart
                    .draw_series(std::iter::once(Circle::new(
                        (x, clamp(s.mean)),
                        6,
                        BLACK.filled(),
                    )))
                    .map_err(msg)?;
                let note = ("sans-serif", NOTE_PX - 3).into_font().color(&BLACK);
                if s.max > hi {
                    chart
                        .draw_series(std::iter::once(Text::new(
                            format!("max {}", fmt_tick(sig3(s.max))),
                            (x - 0.4, hi + 0.085 * span),
                            note.clone(),
                        )))
                        .map_err(msg)?;
                }
                if !nonneg && s.min < lo {
                    chart
                        .draw_series(std::iter::once(Text::new(
                            format!("min {}", fmt_tick(sig3(s.min))),
                            (x - 0.4, lo - 0.035 * span),
                            note,
                        )))
                        .map_err(msg)?;
                }
            }
        }
        // Legend strip.
        let font = ("sans-serif", NOTE_PX).into_font().color(&BLACK);
        let (lx, ly) = (60i32, 30i32);
        let mut x = lx;
        let items: [(&str, u8); 6] = [
            ("density (Gaussian KDE; F_N: values > 0, reflected at 0)", 0),
            ("box: quartiles", 1),
            ("median", 2),
            ("mean", 3),
            ("whiskers: 5th–95th percentile", 4),
            ("share of time with F_N = 0 (no particle loaded)", 5),
        ];
        for (i, (text, kind)) in items.iter().enumerate() {
            if i == 3 {
                x = lx;
            }
            let y = if i < 3 { ly } else { ly + 40 };
            match kind {
                0 => legend.draw(&Rectangle::new(
                    [(x, y - 10), (x + 34, y + 10)],
                    VIOLIN_COLOUR.mix(0.3).filled(),
                )),
                1 => legend.draw(&Rectangle::new(
                    [(x + 8, y - 12), (x + 26, y + 12)],
                    BLACK.stroke_width(2),
                )),
                2 => legend.draw(&PathElement::new(
                    vec![(x, y), (x + 34, y)],
                    RED.stroke_width(3),
                )),
                3 => legend.draw(&Circle::new((x + 17, y), 6, BLACK.filled())),
                4 => legend.draw(&PathElement::new(
                    vec![(x + 17, y - 12), (x + 17, y + 12)],
                    BLACK.stroke_width(2),
                )),
                _ => legend.draw(&Rectangle::new(
                    [(x, y - 6), (x + 34, y + 6)],
                    ZERO_COLOUR.filled(),
                )),
            }
            .map_err(msg)?;
            legend
                .draw(&Text::new(text.to_string(), (x + 44, y - 11), font.clone()))
                .map_err(msg)?;
            let (tw, _) = legend.estimate_text_size(text, &font).map_err(msg)?;
            x += 44 + tw as i32 + 50;
        }
        legend
            .draw(&Text::new(
                format!(
                    "Axes (and violins) end at the {}th / {}th percentile of the pooled values; \"max\" / \"min\" give the extreme values beyond.",
                    fmt_value(AXIS_PERCENTILES.0),
                    fmt_value(AXIS_PERCENTILES.1)
                ),
                (lx, ly + 75),
                font.clone(),
            ))
            .map_err(msg)?;
        Ok(())
    }
}

/// "paper-test-07" → "7"; other names unchanged.
fn short_name(s: &str) -> String {
    match s.strip_prefix("paper-test-") {
        Some(k) => k.trim_start_matches('0').to_owned(),
        None => s.to_owned(),
    }
}

/// `v` rounded to three significant digits.
fn sig3(v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let e = 10f64.powi(v.abs().log10().floor() as i32 - 2);
    (v / e).round() * e
}

/// The paper's Table 3 processed-area values known to tribo: (test number,
/// A_pro/A_tot in %). Other tests' values are not available.
pub const PAPER_TABLE3_PROCESSED_PERCENT: [(usize, f64); 3] = [(1, 15.3), (2, 19.8), (6, 20.1)];

/// The Table 3 value for a design point, if it is a paper test with the
/// paper's factors and a known value.
fn table3_percent(p: &PointSummary) -> Option<f64> {
    PAPER_TABLE3_PROCESSED_PERCENT
        .iter()
        .find(|(k, _)| {
            let (n, v, f) = crate::scene::PAPER_TESTS[*k - 1];
            p.scene == format!("paper-test-{k:02}")
                && p.factors.n_particles == n
                && p.factors.v_t_m_per_s == v
                && p.factors.f_g_n == f
        })
        .map(|(_, pct)| *pct)
}

/// One group of bars on the topography figure: a factor's OFAT levels, or
/// every design point when no factor has two levels.
struct TopoGroup {
    /// Axis title.
    label: String,
    /// (tick label, design point).
    bars: Vec<(String, PointSummary)>,
}

/// Groups the design points by factor (each factor's levels at its common
/// baseline); a design without such structure is one group of all points.
fn topography_groups(runs: &[RunRecord], points: &[PointSummary]) -> Vec<TopoGroup> {
    let mut groups = Vec::new();
    for f in Factor::ALL {
        let levels = factor_levels(runs, f);
        if levels.is_empty() {
            continue;
        }
        let mut bars = Vec::new();
        for (v, names) in &levels {
            for name in names {
                if let Some(p) = points.iter().find(|p| &p.scene == name) {
                    bars.push((fmt_value(*v), p.clone()));
                }
            }
        }
        groups.push(TopoGroup {
            label: f.label().to_owned(),
            bars,
        });
    }
    if groups.is_empty() {
        groups.push(TopoGroup {
            label: "design point (scene)".into(),
            bars: points
                .iter()
                .map(|p| (short_name(&p.scene), p.clone()))
                .collect(),
        });
    }
    groups
}

/// Maximum imprint depth and processed area per test, grouped by factor:
/// bars = mean over seeds, error bars = Student-t confidence interval of
/// the mean, dots = single seeds, diamonds = the paper's Table 3 values
/// where known.
struct TopographyFigure<'a> {
    title: String,
    groups: Vec<TopoGroup>,
    runs: &'a [RunRecord],
}

impl super::plot::Figure for TopographyFigure<'_> {
    fn size_px(&self) -> (u32, u32) {
        (600 * self.groups.len().max(2) as u32, 1150)
    }

    fn draw<DB: plotters::prelude::DrawingBackend>(
        &self,
        root: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), String> {
        use super::plot::{fmt_tick, msg, AXIS_PX, CAPTION_PX, NOTE_PX, TICK_PX, TITLE_PX};
        use plotters::prelude::*;
        let body = root
            .titled(&self.title, ("sans-serif", TITLE_PX - 4))
            .map_err(msg)?;
        let (plots, legend) = body.split_vertically(1150 - 55 - 120);
        let rows = plots.split_evenly((2, self.groups.len()));
        type Pick = fn(&PointSummary) -> &Option<MeanInterval>;
        type RunPick = fn(&RunRecord) -> Option<f64>;
        let specs: [(&str, &str, f64, Pick, RunPick); 2] = [
            (
                "maximum imprint depth",
                "max depth / µm",
                1e6,
                |p| &p.max_depth_m,
                |r| r.max_depth_m,
            ),
            (
                "processed area",
                "A_pro / A_tot / %",
                100.0,
                |p| &p.processed_fraction,
                |r| r.processed_fraction,
            ),
        ];
        let ref_colour = RGBColor(200, 0, 0);
        let mut seeds_seen = std::collections::BTreeSet::new();
        let mut any_ref = false;
        for (si, (title, ylabel, k, pick, run_pick)) in specs.into_iter().enumerate() {
            // One y range per row so groups compare directly.
            let mut hi = 0.0f64;
            for g in &self.groups {
                for (_, p) in &g.bars {
                    if let Some(m) = pick(p) {
                        let hw = if m.half_width.is_finite() {
                            m.half_width
                        } else {
                            0.0
                        };
                        hi = hi.max((m.mean + hw) * k);
                    }
                    for r in self.runs.iter().filter(|r| r.scene == p.scene) {
                        if let Some(v) = run_pick(r) {
                            hi = hi.max(v * k);
                        }
                    }
                    if si == 1 {
                        if let Some(t) = table3_percent(p) {
                            hi = hi.max(t);
                        }
                    }
                }
            }
            let hi = hi.max(1e-9) * 1.15;
            for (gi, g) in self.groups.iter().enumerate() {
                let area = &rows[si * self.groups.len() + gi];
                let n = g.bars.len();
                let names: Vec<String> = g.bars.iter().map(|(l, _)| l.clone()).collect();
                let tests: Vec<String> = g.bars.iter().map(|(_, p)| short_name(&p.scene)).collect();
                let mut chart = ChartBuilder::on(area)
                    .caption(
                        format!("{title} over {}", g.label.split(" / ").next().unwrap_or("")),
                        ("sans-serif", CAPTION_PX - 4),
                    )
                    .margin(12)
                    .x_label_area_size(75)
                    .y_label_area_size(95)
                    .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), 0.0..hi)
                    .map_err(msg)?;
                chart
                    .configure_mesh()
                    .x_desc(format!("{}   (tests {})", g.label, tests.join(", ")))
                    .y_desc(ylabel)
                    .label_style(("sans-serif", TICK_PX))
                    .axis_desc_style(("sans-serif", AXIS_PX - 4))
                    .x_labels(n.min(40))
                    .x_label_formatter(&|x| {
                        let i = x.round();
                        if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < names.len() {
                            names[i as usize].clone()
                        } else {
                            String::new()
                        }
                    })
                    .y_label_formatter(&|v| fmt_tick(*v))
                    .light_line_style(TRANSPARENT)
                    .bold_line_style(BLACK.mix(0.12))
                    .disable_x_mesh()
                    .draw()
                    .map_err(msg)?;
                for (i, (_, p)) in g.bars.iter().enumerate() {
                    let x = i as f64;
                    if let Some(m) = pick(p) {
                        let (mean, hw) = (m.mean * k, m.half_width * k);
                        // Both quantities are ≥ 0: the interval is cut at 0.
                        let lo_ci = (mean - hw).max(0.0);
                        chart
                            .draw_series(std::iter::once(Rectangle::new(
                                [(x - 0.3, 0.0), (x + 0.3, mean)],
                                VIOLIN_COLOUR.mix(0.45).filled(),
                            )))
                            .map_err(msg)?;
                        if hw.is_finite() {
                            chart
                                .draw_series([
                                    PathElement::new(
                                        vec![(x, lo_ci), (x, mean + hw)],
                                        BLACK.stroke_width(2),
                                    ),
                                    PathElement::new(
                                        vec![(x - 0.1, lo_ci), (x + 0.1, lo_ci)],
                                        BLACK.stroke_width(2),
                                    ),
                                    PathElement::new(
                                        vec![(x - 0.1, mean + hw), (x + 0.1, mean + hw)],
                                        BLACK.stroke_width(2),
                                    ),
                                ])
                                .map_err(msg)?;
                        }
                    }
                    let vals: Vec<f64> = self
                        .runs
                        .iter()
                        .filter(|r| r.scene == p.scene)
                        .filter_map(|r| {
                            seeds_seen.insert(r.seed);
                            run_pick(r)
                        })
                        .collect();
                    let nv = vals.len().max(1) as f64;
                    chart
                        .draw_series(vals.iter().enumerate().map(|(j, v)| {
                            let dx = 0.16 * ((j as f64 + 0.5) / nv - 0.5);
                            Circle::new((x + dx, v * k), 4, BLACK.mix(0.6).filled())
                        }))
                        .map_err(msg)?;
                    if si == 1 {
                        if let Some(t) = table3_percent(p) {
                            any_ref = true;
                            chart
                                .draw_series(std::iter::once(Polygon::new(
                                    vec![
                                        (x - 0.14, t),
                                        (x, t + 0.035 * hi),
                                        (x + 0.14, t),
                                        (x, t - 0.035 * hi),
                                    ],
                                    ref_colour.filled(),
                                )))
                                .map_err(msg)?;
                        }
                    }
                }
            }
        }
        // Legend and what the bars mean.
        let font = ("sans-serif", NOTE_PX).into_font().color(&BLACK);
        let (lx, ly) = (60i32, 28i32);
        let mut x = lx;
        let n_seeds_note = {
            let per: Vec<usize> = self
                .groups
                .iter()
                .flat_map(|g| g.bars.iter().map(|(_, p)| p.seeds))
                .collect();
            let lo = per.iter().copied().min().unwrap_or(0);
            let hi = per.iter().copied().max().unwrap_or(0);
            if lo == hi {
                format!("{lo}")
            } else {
                format!("{lo}–{hi}")
            }
        };
        let items: Vec<(String, u8)> = vec![
            (format!("bar: mean over {n_seeds_note} seeds"), 0),
            (
                format!(
                    "error bar: {:.0} % Student-t confidence interval of that mean",
                    CONFIDENCE * 100.0
                ),
                1,
            ),
            ("dot: one seed".into(), 2),
        ];
        for (text, kind) in &items {
            match kind {
                0 => legend.draw(&Rectangle::new(
                    [(x, ly - 10), (x + 30, ly + 10)],
                    VIOLIN_COLOUR.mix(0.45).filled(),
                )),
                1 => legend.draw(&PathElement::new(
                    vec![(x + 15, ly - 12), (x + 15, ly + 12)],
                    BLACK.stroke_width(2),
                )),
                _ => legend.draw(&Circle::new((x + 15, ly), 4, BLACK.mix(0.6).filled())),
            }
            .map_err(msg)?;
            legend
                .draw(&Text::new(text.clone(), (x + 40, ly - 11), font.clone()))
                .map_err(msg)?;
            let (tw, _) = legend.estimate_text_size(text, &font).map_err(msg)?;
            x += 40 + tw as i32 + 50;
        }
        let y2 = ly + 42;
        legend
            .draw(&Polygon::new(
                vec![
                    (lx, y2),
                    (lx + 15, y2 - 12),
                    (lx + 30, y2),
                    (lx + 15, y2 + 12),
                ],
                ref_colour.filled(),
            ))
            .map_err(msg)?;
        let ref_text = if any_ref {
            "paper, Table 3 (s = 0.5 m): processed area of tests 1, 2 and 6 = 15.3, 19.8, 20.1 %; the other tests' values are not available to tribo"
        } else {
            "paper, Table 3: known for tests 1, 2 and 6 only (15.3, 19.8, 20.1 %), none of which is in this design with the paper's factors"
        };
        legend
            .draw(&Text::new(ref_text, (lx + 40, y2 - 11), font.clone()))
            .map_err(msg)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(scene: &str, n: usize, v: f64, f: f64, seed: u64) -> RunRecord {
        let factors = DesignFactors {
            n_particles: n,
            v_t_m_per_s: v,
            f_g_n: f,
        };
        RunRecord {
            max_depth_m: Some(seed as f64),
            library: "x".into(),
            ..RunRecord::placeholder(scene, factors, seed)
        }
    }

    #[test]
    fn ofat_levels_of_the_paper_design() {
        let runs: Vec<RunRecord> = crate::scene::PAPER_TESTS
            .iter()
            .enumerate()
            .map(|(i, &(n, v, f))| rec(&format!("t{}", i + 1), n, v, f, 1))
            .collect();
        let n = factor_levels(&runs, Factor::NParticles);
        assert_eq!(
            n.iter().map(|l| l.0).collect::<Vec<_>>(),
            [10.0, 20.0, 30.0, 40.0, 50.0]
        );
        let v = factor_levels(&runs, Factor::VT);
        assert_eq!(
            v.iter().map(|l| l.0).collect::<Vec<_>>(),
            [0.04, 0.08, 0.12, 0.16, 0.20]
        );
        assert_eq!(v[2].1, ["t2"]);
        let f = factor_levels(&runs, Factor::FG);
        assert_eq!(
            f.iter().map(|l| l.0).collect::<Vec<_>>(),
            [100.0, 200.0, 300.0, 400.0, 500.0]
        );
    }

    #[test]
    fn invariant_check_flags_a_falling_specimen() {
        let mut r = rec("a", 10, 0.1, 100.0, 1);
        assert!(invariants_hold(&r));
        r.mean_fn_over_fg = 0.35;
        assert!(!invariants_hold(&r));
        let mut r = rec("a", 10, 0.1, 100.0, 1);
        r.h0_m.min = -17.0;
        assert!(!invariants_hold(&r));
        let dir = tempfile::tempdir().unwrap();
        write_report(dir.path(), "t", &[r], &[RunSamples::default()], &[]).unwrap();
        let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
        assert!(md.contains("violate the invariants") && md.contains("**SUSPECT**"));
    }

    #[test]
    fn point_summary_interval_across_seeds() {
        let runs = vec![rec("a", 10, 0.1, 100.0, 1), rec("a", 10, 0.1, 100.0, 3)];
        let p = point_summaries(&runs);
        assert_eq!(p.len(), 1);
        let m = p[0].max_depth_m.unwrap();
        assert_eq!(m.mean, 2.0);
        // s = √2, t(0.975, 1) = 12.706: half width = 12.706·√2/√2.
        assert!((m.half_width - 12.7062).abs() < 1e-3);
        assert!(p[0].processed_fraction.is_none());
    }
}
