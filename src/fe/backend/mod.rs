//! Solver backends of the FE stage (docs/model.md §1.2, §4): what differs between
//! FreeFEM and dolfinx, and nothing else.
//!
//! A backend turns one [`JobInput`] (material, block mesh spec, load
//! control, indenter height field) into files in a job folder plus the
//! external commands that solve it, and reads the solver's outputs back
//! into a [`JobOutput`]. Running the commands (in parallel, with logs and a
//! cache) is the pipeline's business (`fe::run`); [`run_job_blocking`] is a
//! minimal sequential runner for tests and examples.
//!
//! The contract every backend's outputs follow is written down in
//! `templates/README.md`: a per-step CSV `steps.csv`
//! (`step,d_mm,F_N,area_mm2,newton_its,cutbacks`, flushed after every step)
//! and a final `status.json`.

pub mod dolfinx;
pub mod freefem;

use crate::fe::job::{Control, HeightField, HullPlanes, Material, MeshSpec, StepRecord};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Name of the per-step CSV every backend's deck writes into the job folder.
pub const STEPS_FILE: &str = "steps.csv";
/// Name of the final status JSON every backend's deck writes into the job folder.
pub const STATUS_FILE: &str = "status.json";
/// Rendered block geometry file name in the job folder (both backends
/// mesh the same `templates/gmsh/block.geo`).
pub const GEO_FILE: &str = "block.geo";
/// Height field file read by every deck (mm, format in templates/README.md).
pub const HEIGHTFIELD_FILE: &str = "heightfield.txt";
/// Hull planes of the indenter (finite-strain jobs of convex particles).
pub const HULL_PLANES_FILE: &str = "hull_planes.txt";
/// Header line of [`STEPS_FILE`] (units in the column names).
pub const STEPS_HEADER: &str = "step,d_mm,F_N,area_mm2,newton_its,cutbacks";

/// Errors of a solver backend. Each names the file, program or value
/// concerned and what to do about it.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    /// The solver (or mesher) cannot be started.
    #[error("cannot run `{program}` ({source}); install it with: {install}")]
    MissingProgram {
        /// The program as invoked.
        program: String,
        /// The command that installs it (Debian).
        install: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A program ran but did not behave as expected (e.g. no version banner).
    #[error("`{program}` failed: {reason}")]
    ProgramFailed {
        /// The command line.
        program: String,
        /// What went wrong (exit status, the tail of its log).
        reason: String,
    },
    /// A job folder file could not be read or written.
    #[error("{action} {path}: {source}")]
    Io {
        /// What was attempted.
        action: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A template failed to render (a bug in the template or its context).
    #[error("template {name} failed to render: {message}")]
    Template {
        /// Template name (e.g. `freefem/indent.edp`).
        name: String,
        /// Tera's message, with its causes.
        message: String,
    },
    /// The job description cannot be solved as given.
    #[error("job {label}: invalid input: {reason}")]
    InvalidJob {
        /// The job's label.
        label: String,
        /// What is wrong and which value.
        reason: String,
    },
    /// A solver output file is missing or malformed.
    #[error("{path}: {reason}")]
    BadOutput {
        /// The output file.
        path: PathBuf,
        /// What is wrong (line number, field); a missing status file means
        /// the solver did not finish: look at its log in the job folder.
        reason: String,
    },
}

impl BackendError {
    /// Shortcut for [`BackendError::Io`].
    pub fn io(action: &'static str, path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        BackendError::Io {
            action,
            path: path.into(),
            source,
        }
    }
}

/// Everything one indentation job needs (docs/model.md §1.2). SI units throughout.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct JobInput {
    /// Constitutive law of the block.
    pub material: Material,
    /// Block geometry and mesh grading.
    pub mesh: MeshSpec,
    /// Load stepping and Newton settings.
    pub control: Control,
    /// The rigid indenter's lower surface, lowest point at x = y = 0.
    pub height_field: HeightField,
    /// The same surface as the planes of a convex hull, used by the
    /// finite-strain deck instead of the height field (absent: the height
    /// field's P1 interpolant; absent in JSON keeps older job hashes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hull_planes: Option<HullPlanes>,
    /// Free-text job label (written into the deck header and the status file).
    pub label: String,
}

/// Why a job that finished stopped.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The reaction force reached `Control::force_target_n`.
    ForceTarget,
    /// The depth reached `Control::depth_max_m` before the force target.
    DepthLimit,
}

/// Final state of a job.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum JobStatus {
    /// The load stepping ended normally.
    Completed {
        /// Which stop criterion ended it.
        reason: StopReason,
    },
    /// A step could not be converged within `max_cutbacks` halvings (the
    /// steps before it are valid and kept in [`JobOutput::steps`]).
    Failed {
        /// Depth, Newton history or other cause, as the deck reported it.
        reason: String,
    },
}

/// What a finished (or failed) job produced.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct JobOutput {
    /// Converged load steps in order (SI); depth and force start above 0.
    pub steps: Vec<StepRecord>,
    /// Completed or failed.
    pub status: JobStatus,
    /// Unknowns of the discrete problem (displacement DOFs incl. constrained ones).
    pub dofs: usize,
    /// Wall time of the solver process from mesh load to status file, s.
    pub solver_wall_s: f64,
    /// CPU time of the solver process, s.
    pub solver_cpu_s: f64,
    /// Time split reported by the deck (solver-specific keys; FreeFEM:
    /// `assembly_s`, `solve_s` (factorisation + solve), `return_map_s`,
    /// `failed_steps_s`, `mesh_load_s`, `newton_its_total`, `cutbacks_total`).
    pub timings: serde_json::Value,
}

impl JobOutput {
    /// The force–depth curve of the converged steps: (depth mm, force N).
    pub fn curve_mm(&self) -> Vec<(f64, f64)> {
        self.steps
            .iter()
            .map(|s| (s.depth_m * 1e3, s.force_n))
            .collect()
    }
}

/// A solver backend (docs/model.md §4): writes a job's files and reads its results.
/// Implementations must be cheap to construct and must not run the solver
/// inside [`Backend::write_job`]; `Sync`, since `fe-prepare` writes the
/// job folders in parallel.
pub trait Backend: Sync {
    /// Short name used in folder names and manifests: `"freefem"`, `"dolfinx"`.
    fn name(&self) -> &'static str;

    /// Version string reported by the solver itself (runs it briefly). A
    /// missing solver gives [`BackendError::MissingProgram`] with the
    /// install command.
    fn version(&self) -> Result<String, BackendError>;

    /// Template name → template text of every template this backend
    /// renders (part of the job content hash: a changed deck invalidates
    /// cached results).
    fn templates(&self) -> BTreeMap<String, String>;

    /// The templates a job with `kinematics` renders (job hash input). The
    /// default is [`Backend::templates`] for every kinematics; a backend
    /// with a separate finite-strain deck adds it for finite strain only,
    /// so that small-strain job hashes do not depend on it.
    fn templates_for(&self, kinematics: crate::fe::job::Kinematics) -> BTreeMap<String, String> {
        let _ = kinematics;
        self.templates()
    }

    /// Whether this backend has the given kinematics.
    fn supports(&self, kinematics: crate::fe::job::Kinematics) -> bool {
        kinematics.is_small()
    }

    /// Writes everything the job needs into `dir` (created if missing):
    /// mesh geometry, height field file, deck. Returns the commands to run
    /// in order, each with its program, arguments, environment and working
    /// folder (`dir`) set; stdout/stderr are left to the runner.
    fn write_job(&self, job: &JobInput, dir: &Path) -> Result<Vec<Command>, BackendError>;

    /// Parses the outputs in `dir` after the commands ran. A missing status
    /// file is [`BackendError::BadOutput`] (the solver did not finish); a
    /// status `failed` is a successful read with [`JobStatus::Failed`].
    fn read_result(&self, dir: &Path) -> Result<JobOutput, BackendError>;
}

/// Runs `backend`'s commands for `job` in `dir` one after another, writing
/// each command's stdout and stderr to `dir/run.log`, then reads the
/// result. A command exiting non-zero is [`BackendError::ProgramFailed`]
/// with the log's tail, unless the deck still wrote its status file (a
/// failed job is a result, not an error).
pub fn run_job_blocking(
    backend: &dyn Backend,
    job: &JobInput,
    dir: &Path,
) -> Result<JobOutput, BackendError> {
    let cmds = backend.write_job(job, dir)?;
    let log_path = dir.join("run.log");
    let mut log = String::new();
    for mut cmd in cmds {
        let line = format!("{cmd:?}");
        let out = cmd.output().map_err(|e| BackendError::MissingProgram {
            program: cmd.get_program().to_string_lossy().into_owned(),
            install: "apt-get install -y --no-install-recommends gmsh freefem++ libfreefem++"
                .into(),
            source: e,
        })?;
        log.push_str(&format!("$ {line}\n"));
        log.push_str(&String::from_utf8_lossy(&out.stdout));
        log.push_str(&String::from_utf8_lossy(&out.stderr));
        std::fs::write(&log_path, &log)
            .map_err(|e| BackendError::io("cannot write log", &log_path, e))?;
        if !out.status.success() && !dir.join(STATUS_FILE).exists() {
            let tail: String = log
                .lines()
                .rev()
                .take(15)
                .collect::<Vec<_>>()
                .into_iter()
                .rev()
                .collect::<Vec<_>>()
                .join("\n");
            return Err(BackendError::ProgramFailed {
                program: line,
                reason: format!("{} (log {}):\n{tail}", out.status, log_path.display()),
            });
        }
    }
    backend.read_result(dir)
}

/// Parses a [`STEPS_FILE`] (deck units mm, N, mm²) into SI step records.
pub fn parse_steps_csv(path: &Path) -> Result<Vec<StepRecord>, BackendError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| BackendError::io("cannot read", path, e))?;
    let bad = |reason: String| BackendError::BadOutput {
        path: path.to_owned(),
        reason,
    };
    let mut lines = text.lines();
    match lines.next() {
        Some(h) if h.trim() == STEPS_HEADER => {}
        other => {
            return Err(bad(format!(
                "header is {other:?}, expected {STEPS_HEADER:?}"
            )))
        }
    }
    let mut steps = Vec::new();
    for (i, line) in lines.enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != 6 {
            return Err(bad(format!(
                "line {}: {} fields, expected 6: {line:?}",
                i + 2,
                f.len()
            )));
        }
        let num = |k: usize| -> Result<f64, BackendError> {
            f[k].parse::<f64>()
                .map_err(|e| bad(format!("line {}: field {} {:?}: {e}", i + 2, k + 1, f[k])))
        };
        let int = |k: usize| -> Result<usize, BackendError> {
            let v = num(k)?;
            if v < 0.0 || v.fract() != 0.0 {
                return Err(bad(format!(
                    "line {}: field {} = {v} is not a count",
                    i + 2,
                    k + 1
                )));
            }
            Ok(v as usize)
        };
        steps.push(StepRecord {
            depth_m: num(1)? * 1e-3,
            force_n: num(2)?,
            area_m2: num(3)? * 1e-6,
            newton_its: int(4)?,
            cutbacks: int(5)?,
        });
    }
    Ok(steps)
}

/// Inputs of a job that a backend can check before writing anything:
/// positive sizes, a height field that covers the origin, sane control.
pub fn validate_job(job: &JobInput) -> Result<(), BackendError> {
    let bad = |reason: String| BackendError::InvalidJob {
        label: job.label.clone(),
        reason,
    };
    let m = &job.mesh;
    for (name, v) in [
        ("mesh.half_width_m", m.half_width_m),
        ("mesh.depth_m", m.depth_m),
        ("mesh.h_fine_m", m.h_fine_m),
        ("mesh.h_max_m", m.h_max_m),
        ("control.depth_max_m", job.control.depth_max_m),
        ("control.force_target_n", job.control.force_target_n),
        ("control.penalty_factor", job.control.penalty_factor),
        ("control.newton_rtol", job.control.newton_rtol),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(bad(format!("{name} = {v} must be positive and finite")));
        }
    }
    if !(m.grading.is_finite() && m.grading >= 0.0) {
        return Err(bad(format!("mesh.grading = {} must be ≥ 0", m.grading)));
    }
    if m.h_fine_m > m.h_max_m {
        return Err(bad(format!(
            "mesh.h_fine_m = {} exceeds mesh.h_max_m = {}",
            m.h_fine_m, m.h_max_m
        )));
    }
    if job.control.n_steps == 0 || job.control.max_newton_its == 0 {
        return Err(bad("control.n_steps and max_newton_its must be ≥ 1".into()));
    }
    let hf = &job.height_field;
    if hf.nx < 2 || hf.ny < 2 || hf.height_m.len() != hf.nx * hf.ny {
        return Err(bad(format!(
            "height field is {}×{} with {} values (needs ≥ 2×2 and nx·ny values)",
            hf.nx,
            hf.ny,
            hf.height_m.len()
        )));
    }
    if !(hf.dx_m > 0.0 && hf.dy_m > 0.0) {
        return Err(bad(format!(
            "height field spacing dx = {}, dy = {} must be positive",
            hf.dx_m, hf.dy_m
        )));
    }
    let x1 = hf.x0_m + (hf.nx - 1) as f64 * hf.dx_m;
    let y1 = hf.y0_m + (hf.ny - 1) as f64 * hf.dy_m;
    if !(hf.x0_m <= 0.0 && x1 >= 0.0 && hf.y0_m <= 0.0 && y1 >= 0.0) {
        return Err(bad(format!(
            "height field [{}, {x1}] × [{}, {y1}] m does not contain the first contact point (0, 0)",
            hf.x0_m, hf.y0_m
        )));
    }
    if let Some(v) = hf.height_m.iter().find(|v| !v.is_finite()) {
        return Err(bad(format!("height field holds a non-finite value {v}")));
    }
    if job.control.mesh_bands > 1 && job.control.kinematics.is_small() {
        return Err(bad(format!(
            "control.mesh_bands = {} needs finite strain (small-strain jobs run on one mesh)",
            job.control.mesh_bands
        )));
    }
    if let Some(hp) = &job.hull_planes {
        if job.control.kinematics.is_small() {
            return Err(bad(
                "hull planes are an input of finite-strain jobs (the small-strain decks press the height field)".into(),
            ));
        }
        if hp.planes.is_empty() || !(hp.smoothing_m.is_finite() && hp.smoothing_m > 0.0) {
            return Err(bad(format!(
                "hull planes: {} planes with smoothing {} m (needs ≥ 1 plane and a positive smoothing length)",
                hp.planes.len(),
                hp.smoothing_m
            )));
        }
        if let Some(p) = hp.planes.iter().find(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(bad(format!("hull plane {p:?} is not finite")));
        }
    }
    Ok(())
}

/// The hull planes as the finite-strain deck reads them: a line `m eps_mm`,
/// then one line `a b c_mm` per plane (H = max_i a_i·x + b_i·y + c_i, mm).
pub fn hull_planes_text_mm(hp: &HullPlanes) -> String {
    let mut s = format!("{} {}\n", hp.planes.len(), deck_num(hp.smoothing_m * 1e3));
    for [a, b, c] in &hp.planes {
        s.push_str(&format!(
            "{} {} {}\n",
            deck_num(*a),
            deck_num(*b),
            deck_num(c * 1e3)
        ));
    }
    s
}

/// The status file written by either deck (see templates/README.md).
#[derive(Debug, Deserialize)]
struct DeckStatus {
    status: String,
    reason: String,
    dofs: usize,
    wall_s: f64,
    cpu_s: f64,
    #[serde(flatten)]
    rest: BTreeMap<String, serde_json::Value>,
}

/// Reads a finished job folder `dir`: [`STATUS_FILE`] (a missing one means
/// the solver did not finish) and [`STEPS_FILE`], into a [`JobOutput`].
/// The status file's keys other than the common ones become
/// [`JobOutput::timings`]. Shared by every backend (same output contract).
pub fn read_job_output(dir: &Path) -> Result<JobOutput, BackendError> {
    let sp = dir.join(STATUS_FILE);
    let text = std::fs::read_to_string(&sp).map_err(|e| BackendError::BadOutput {
        path: sp.clone(),
        reason: format!(
            "cannot read the status file ({e}): the solver did not finish; see run.log in {}",
            dir.display()
        ),
    })?;
    let st: DeckStatus = serde_json::from_str(&text).map_err(|e| BackendError::BadOutput {
        path: sp.clone(),
        reason: format!("not a valid deck status: {e}"),
    })?;
    let status = match (st.status.as_str(), st.reason.as_str()) {
        ("completed", "force_target") => JobStatus::Completed {
            reason: StopReason::ForceTarget,
        },
        ("completed", "depth_limit") => JobStatus::Completed {
            reason: StopReason::DepthLimit,
        },
        ("failed", r) => JobStatus::Failed { reason: r.into() },
        (s, r) => {
            return Err(BackendError::BadOutput {
                path: sp,
                reason: format!("unknown status {s:?} with reason {r:?}"),
            })
        }
    };
    let steps = parse_steps_csv(&dir.join(STEPS_FILE))?;
    Ok(JobOutput {
        steps,
        status,
        dofs: st.dofs,
        solver_wall_s: st.wall_s,
        solver_cpu_s: st.cpu_s,
        timings: serde_json::Value::Object(st.rest.into_iter().collect()),
    })
}

/// Formats a number so that FreeFEM, gmsh and Python all parse it exactly
/// (shortest round-trip exponent form, e.g. `1.1e5`).
pub fn deck_num(v: f64) -> String {
    format!("{v:e}")
}

/// Deck law code and parameters (MPa): `(law, sigma0_or_A, B, n)`;
/// law 0 elastic, 1 perfectly plastic, 2 Johnson–Cook (the same codes in
/// every deck).
pub fn law_params_mpa(m: &Material) -> (u8, f64, f64, f64) {
    match *m {
        Material::Elastic { .. } => (0, 0.0, 0.0, 1.0),
        Material::PerfectPlastic { sigma0_pa, .. } => (1, sigma0_pa * 1e-6, 0.0, 1.0),
        Material::JohnsonCook { a_pa, b_pa, n, .. } => (2, a_pa * 1e-6, b_pa * 1e-6, n),
    }
}

/// Half-width C (mm) of the contact square on the top face and whether
/// the top is split (`|x|, |y| ≤ C` is block.geo's physical surface 2):
/// the square covers the height field, clipped to the block.
pub fn contact_square_mm(job: &JobInput) -> (f64, bool) {
    let hf = &job.height_field;
    let x1 = hf.x0_m + (hf.nx - 1) as f64 * hf.dx_m;
    let y1 = hf.y0_m + (hf.ny - 1) as f64 * hf.dy_m;
    let c = hf.x0_m.abs().max(x1.abs()).max(hf.y0_m.abs()).max(y1.abs());
    let c_mm = c.min(job.mesh.half_width_m) * 1e3;
    (c_mm, c_mm < 0.98 * job.mesh.half_width_m * 1e3)
}

/// The part of the top face the mesh resolves at a uniform size (block.geo,
/// docs/model.md §1.2): the rigid contact set {H ≤ d_cover} of the height
/// field at the depth d_cover = min(depth limit, 6·h_fine) that a band (or a
/// single mesh) must resolve, sampled at every second element. Without it the
/// element size grows as h_fine + g·ρ from the first contact point, so an
/// edge- or face-like contact set reaching ρ ≫ h_fine is meshed at g·ρ.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactCover {
    /// Element size over the set, m: h_fine, or larger where the set would
    /// need more than the mesh's `cover_cells` cells of h_fine.
    pub h_cover_m: f64,
    /// Sample points (x, y) of the set, m, spaced about 2·h_cover and
    /// inside the contact square, the origin left out (block.geo's first
    /// contact point); empty when no other node is in the set.
    pub points_m: Vec<[f64; 2]>,
}

/// The [`ContactCover`] of `job`: the height-field nodes with H ≤ d_cover,
/// their area A, h_cover = max(h_fine, (A / cover_cells)^½), and every
/// node on a sub-grid of spacing ≈ 2·h_cover that lies in the set. No
/// points when the mesh has `cover_cells` = 0.
pub fn contact_cover(job: &JobInput) -> ContactCover {
    let hf = &job.height_field;
    let h0 = job.mesh.h_fine_m;
    if job.mesh.cover_cells == 0 {
        return ContactCover {
            h_cover_m: h0,
            points_m: Vec::new(),
        };
    }
    let d_cover = job
        .control
        .depth_max_m
        .min(crate::fe::bands::BAND_DEPTH_PER_H_FINE * h0);
    let inside = |i: usize, j: usize| hf.height_m[j * hf.nx + i] <= d_cover;
    let n_in = (0..hf.ny)
        .flat_map(|j| (0..hf.nx).map(move |i| (i, j)))
        .filter(|&(i, j)| inside(i, j))
        .count();
    let area_m2 = n_in as f64 * hf.dx_m * hf.dy_m;
    let h_cover_m = h0.max((area_m2 / job.mesh.cover_cells as f64).sqrt());
    let (c_mm, _) = contact_square_mm(job);
    let limit_m = 0.98 * c_mm * 1e-3;
    let (si, sj) = (
        ((2.0 * h_cover_m / hf.dx_m).round() as usize).max(1),
        ((2.0 * h_cover_m / hf.dy_m).round() as usize).max(1),
    );
    // The sub-grid runs through the grid node at the origin, the first
    // contact point: block.geo's point 9 samples it (not repeated here).
    let origin = (
        (-hf.x0_m / hf.dx_m).round() as usize,
        (-hf.y0_m / hf.dy_m).round() as usize,
    );
    let (i0, j0) = (origin.0 % si, origin.1 % sj);
    let mut points_m = Vec::new();
    for j in (j0..hf.ny).step_by(sj) {
        for i in (i0..hf.nx).step_by(si) {
            let (x, y) = (hf.x0_m + i as f64 * hf.dx_m, hf.y0_m + j as f64 * hf.dy_m);
            if inside(i, j) && (i, j) != origin && x.abs() <= limit_m && y.abs() <= limit_m {
                points_m.push([x, y]);
            }
        }
    }
    ContactCover {
        h_cover_m,
        points_m,
    }
}

/// The tera context shared by every deck template (FreeFEM and both
/// dolfinx decks): the job's label (printable and quote-free, because the
/// decks quote it), material, mesh grading, contact face and control, with
/// lengths in mm and stresses in MPa.
pub fn deck_context(job: &JobInput) -> serde_json::Value {
    let (law, s0, b, n) = law_params_mpa(&job.material);
    let (c_mm, split_top) = contact_square_mm(job);
    let c = &job.control;
    let label: String = job
        .label
        .chars()
        .map(|ch| {
            if ch == '"' || ch == '\\' || ch.is_control() {
                '_'
            } else {
                ch
            }
        })
        .collect();
    serde_json::json!({
        "label": label,
        "e_mpa": deck_num(job.material.e_pa() * 1e-6),
        "nu": deck_num(job.material.nu()),
        "law": law,
        "sigma0_mpa": deck_num(s0),
        "jc_b_mpa": deck_num(b),
        "jc_n": deck_num(n),
        "h_fine_mm": deck_num(job.mesh.h_fine_m * 1e3),
        "grading": deck_num(job.mesh.grading),
        "h_max_mm": deck_num(job.mesh.h_max_m * 1e3),
        "penalty_factor": deck_num(c.penalty_factor),
        "force_target_n": deck_num(c.force_target_n),
        "depth_max_mm": deck_num(c.depth_max_m * 1e3),
        "n_steps": c.n_steps,
        "newton_rtol": deck_num(c.newton_rtol),
        "max_newton_its": c.max_newton_its,
        "max_cutbacks": c.max_cutbacks,
        "first_step_mm": deck_num(c.first_step_m * 1e3),
        "max_step_per_depth": deck_num(c.max_step_per_depth),
        "split_top": split_top,
        "contact_half_width_mm": deck_num(c_mm),
        "hull_planes": job.hull_planes.is_some(),
    })
}

/// Renders the tera template `template` (named `name` in errors) from
/// `ctx`, with tera's chain of causes in the message.
pub fn render_template(
    name: &str,
    template: &str,
    ctx: &serde_json::Value,
) -> Result<String, BackendError> {
    let context = tera::Context::from_serialize(ctx).map_err(|e| BackendError::Template {
        name: name.into(),
        message: e.to_string(),
    })?;
    tera::Tera::one_off(template, &context, false).map_err(|e| {
        let mut message = e.to_string();
        let mut src = std::error::Error::source(&e);
        while let Some(s) = src {
            message.push_str(&format!(": {s}"));
            src = s.source();
        }
        BackendError::Template {
            name: name.into(),
            message,
        }
    })
}

/// Validates `job`, creates the job folder `dir` if missing and removes
/// the `stale` outputs of an earlier run in it (so they cannot be taken
/// for new ones). The first step of every backend's `write_job`.
pub fn prepare_job_dir(job: &JobInput, dir: &Path, stale: &[&str]) -> Result<(), BackendError> {
    validate_job(job)?;
    std::fs::create_dir_all(dir).map_err(|e| BackendError::io("cannot create", dir, e))?;
    for f in stale {
        let p = dir.join(f);
        if p.exists() {
            std::fs::remove_file(&p).map_err(|e| BackendError::io("cannot remove", &p, e))?;
        }
    }
    Ok(())
}

/// Writes `text` atomically to `dir/name` (a job folder file).
pub fn write_job_file(dir: &Path, name: &str, text: &str) -> Result<(), BackendError> {
    let p = dir.join(name);
    crate::util::atomic_write(&p, text.as_bytes())
        .map_err(|e| BackendError::io("cannot write", &p, e))
}

/// The OpenBLAS build put first on `LD_LIBRARY_PATH` by default
/// (Debian's pthread build), if it is installed.
pub fn default_openblas_dir() -> Option<PathBuf> {
    let ob = PathBuf::from("/usr/lib/x86_64-linux-gnu/openblas-pthread");
    ob.is_dir().then_some(ob)
}

/// Sets the environment every solver process runs with: one BLAS/OpenMP
/// thread (parallelism is several jobs) and, if given, the OpenBLAS folder
/// `openblas_dir` first on `LD_LIBRARY_PATH` (the reference BLAS makes
/// MUMPS 2–5× slower).
pub fn set_solver_env(cmd: &mut Command, openblas_dir: Option<&Path>) {
    cmd.env("OPENBLAS_NUM_THREADS", "1");
    cmd.env("OMP_NUM_THREADS", "1");
    if let Some(dir) = openblas_dir {
        let mut lp = dir.as_os_str().to_owned();
        if let Some(old) = std::env::var_os("LD_LIBRARY_PATH") {
            if !old.is_empty() {
                lp.push(":");
                lp.push(old);
            }
        }
        cmd.env("LD_LIBRARY_PATH", lp);
    }
}

/// The gmsh version from the output `out` of `gmsh_program --version`
/// (first line of stdout + stderr); an unsuccessful run or an empty banner
/// is [`BackendError::ProgramFailed`].
pub fn gmsh_version_from(
    gmsh_program: &str,
    out: &std::process::Output,
) -> Result<String, BackendError> {
    let gtext = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let gv = gtext.lines().next().unwrap_or("").trim().to_owned();
    if !out.status.success() || gv.is_empty() {
        return Err(BackendError::ProgramFailed {
            program: format!("{gmsh_program} --version"),
            reason: format!("{}: {gtext}", out.status),
        });
    }
    Ok(gv)
}

/// The small job of the backends' unit tests: `material` on a block 3 mm
/// half wide and `block_depth_m` deep, a 3×2 height field around the
/// origin with one miss, 10 steps to 0.1 mm.
#[cfg(test)]
pub(crate) fn unit_test_job(material: Material, block_depth_m: f64, label: &str) -> JobInput {
    JobInput {
        material,
        mesh: MeshSpec {
            half_width_m: 3e-3,
            depth_m: block_depth_m,
            h_fine_m: 3e-5,
            grading: 0.3,
            h_max_m: 6e-4,
            cover_cells: 0,
        },
        control: Control {
            force_target_n: 5000.0,
            depth_max_m: 1e-4,
            n_steps: 10,
            penalty_factor: 10.0,
            newton_rtol: 1e-6,
            max_newton_its: 25,
            max_cutbacks: 5,
            first_step_m: 0.0,
            max_step_per_depth: 0.0,
            mesh_bands: 0,
            kinematics: Default::default(),
        },
        height_field: HeightField {
            nx: 3,
            ny: 2,
            x0_m: -1e-3,
            y0_m: -1e-3,
            dx_m: 1e-3,
            dy_m: 2e-3,
            height_m: vec![1e-4, 0.0, 2e-4, 3e-4, HeightField::MISS_M, 5e-4],
        },
        hull_planes: None,
        label: label.into(),
    }
}
