//! A sphere needs one FE orientation (docs/model.md §1.2–1.4).
//!
//! A rigid sphere of radius R has the same height h_p = 2R and the same
//! face (radius R) in every direction, so every support orientation has
//! the same force–gap-height curve. A scene with `[particle] kind =
//! "sphere"` and an FE library (`[curves] library = "fe"`, or no library)
//! therefore prepares ONE job pair — the sphere pressed into copper and
//! into steel ([`crate::fe::prepare::sphere_job_plan`], level and backend
//! from `[fe]`) — runs it through the normal cached runner
//! ([`crate::fe::run::run_manifest`]: a rerun finds both results in
//! `results/cache/<hash>/` and runs nothing), post-processes it with Eq. 1
//! ([`crate::fe::post`]: monotone filter, depth curves, common force grid,
//! [`crate::fe::post::gap_height_eq1`]) and builds a library in which every
//! direction of [`super::analytic::sphere_supports`] carries that one curve
//! ([`isotropic_library`]). The orientation interpolation then returns the
//! curve exactly for any r (the weights sum to 1).
//!
//! Files: the manifest `solver_decks/<sphere-…um>/<level>-<backend>/manifest.json`
//! (one orientation, its own antipode, jobs `o00-cu` and `o00-st`), the
//! cache under `results/cache/`, and the library at
//! [`super::library::fe_library_path`]. The library's description and every
//! label built from it say [`SPHERE_FE_NOTE`].
//!
//! The job pair runs only when the caller asks for FE runs (`tribo run
//! --run-fe`); otherwise missing results are a
//! [`ResolveError::SphereFeMissing`] that says so. Job folders are written
//! only when a job has to run: with both results cached nothing is written
//! but the library. The job hashes contain the solver's version, so the
//! solver must be installed to find them; without it a library file saved
//! earlier at the library path (e.g. shipped) is used as it is, with a
//! warning.

use super::library::{
    fe_compatible, fe_library_path, load_checked, rooted, ResolveError, ResolvedLibrary,
};
use super::{analytic, Scene};
use crate::curves::{CurveLibrary, OrientationCurve, Provenance, FORMAT};
use crate::fe::backend::{Backend, STEPS_FILE};
use crate::fe::levels::AccuracyLevel;
use crate::fe::manifest::{
    self, Body, JobCommand, JobHashInput, Manifest, ManifestJob, ManifestOrientation,
    MANIFEST_FORMAT,
};
use crate::fe::post::{force_grid, gap_height_eq1, DepthCurve};
use crate::fe::run::{load_cached, run_manifest, BatchOptions, CachedResult, RunnerOptions};
use crate::particle::Particle;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// What the summaries and the provenance say about a sphere's FE library.
pub const SPHERE_FE_NOTE: &str = "1 FE orientation (sphere)";

/// Log-spaced force grid points after 0 N (as `fe-run`'s default).
pub const GRID_POINTS: usize = 64;

/// The planned FE job pair of a sphere scene, before anything is written.
#[derive(Debug, Clone)]
pub struct SpherePlan {
    /// Sphere radius, m.
    pub radius_m: f64,
    /// Accuracy level of both jobs.
    pub level: AccuracyLevel,
    /// `(job id, body, plan)`: `o00-cu` (copper) and `o00-st` (steel).
    pub jobs: Vec<(String, Body, crate::fe::prepare::SphereJobPlan)>,
    /// The manifest the jobs belong to (`solver_decks/…/manifest.json`).
    pub manifest_path: PathBuf,
    /// Where the library is written.
    pub library_path: PathBuf,
    /// The results folder holding `cache/`.
    pub results_dir: PathBuf,
}

fn fail(scene: &Scene, reason: impl std::fmt::Display) -> ResolveError {
    ResolveError::SphereFe {
        scene: scene.name.clone(),
        reason: reason.to_string(),
    }
}

/// Plans the sphere's FE job pair (no solver, no files): one copper and
/// one steel job of the rigid sphere of the scene's radius at the scene's
/// `[fe] level`, force target [`crate::fe::prepare::FORCE_TARGET_N`].
pub fn plan(scene: &Scene, particle: &Particle, root: &Path) -> Result<SpherePlan, ResolveError> {
    let radius_m = scene
        .particle
        .radius_m
        .ok_or_else(|| fail(scene, "kind = \"sphere\" needs radius_m"))?;
    let level: AccuracyLevel = scene.fe.level.parse().map_err(|e| fail(scene, e))?;
    let kinematics = scene.fe.kinematics;
    if !kinematics.is_small() && scene.fe.backend != crate::scene::FeBackend::Dolfinx {
        return Err(fail(
            scene,
            format!(
                "[fe] kinematics = \"{}\" needs backend = \"dolfinx\" (the {} deck is small strain only)",
                kinematics.as_str(),
                scene.fe.backend.name()
            ),
        ));
    }
    let folder_solver = scene.fe.folder_solver();
    let backend = folder_solver.as_str();
    let jobs = Body::ALL
        .into_iter()
        .map(|body| {
            let id = format!("o00-{}", body.tag());
            let label = format!(
                "{} {id} rigid sphere R = {:.4} mm, {} ({SPHERE_FE_NOTE}), {level}",
                particle.name,
                radius_m * 1e3,
                match body {
                    Body::Copper => "copper",
                    Body::Steel => "steel",
                }
            );
            let label = if kinematics.is_small() {
                label
            } else {
                format!("{label} finite-strain")
            };
            let mut p = crate::fe::prepare::sphere_job_plan(
                radius_m,
                body.material(),
                level,
                crate::fe::prepare::FORCE_TARGET_N,
                &label,
            );
            p.input.control.kinematics = kinematics;
            (id, body, p)
        })
        .collect();
    Ok(SpherePlan {
        radius_m,
        level,
        jobs,
        manifest_path: crate::fe::prepare::manifest_path(root, &particle.name, level, backend),
        library_path: fe_library_path(root, &particle.name, &scene.fe.level, backend),
        results_dir: rooted(root, Path::new("results")),
    })
}

/// The manifest of `plan` (one orientation +z that is its own antipode,
/// two jobs) for `backend` with `solver_version`; with `write` the job
/// folders are written by the backend, otherwise the commands are left
/// empty (enough to compute the hashes and look up the cache).
fn manifest_of(
    plan: &SpherePlan,
    particle: &Particle,
    backend: &dyn Backend,
    solver_version: &str,
    write: bool,
) -> Result<Manifest, String> {
    let base = Manifest::base_dir(&plan.manifest_path);
    let mut jobs = Vec::with_capacity(plan.jobs.len());
    for (id, body, p) in &plan.jobs {
        let input = &p.input;
        let templates = backend.templates_for(input.control.kinematics);
        let hash = manifest::job_hash(&JobHashInput::new(
            input,
            backend.name(),
            solver_version,
            &templates,
        ));
        let dir = base.join(id);
        let commands = if write {
            for f in [crate::fe::run::LOG_FILE, crate::fe::run::RUN_STATUS_FILE] {
                let _ = std::fs::remove_file(dir.join(f));
            }
            let cmds = backend.write_job(input, &dir).map_err(|e| e.to_string())?;
            crate::fe::run::write_job_input(&dir, input).map_err(|e| e.to_string())?;
            cmds.iter()
                .map(|c| JobCommand::from_command(c, &dir))
                .collect()
        } else {
            Vec::new()
        };
        jobs.push(ManifestJob {
            id: id.clone(),
            orientation: 0,
            body: *body,
            material: input.material,
            hash,
            dir: PathBuf::from(id),
            commands,
            mesh: input.mesh,
            control: input.control,
            heightfield_half_width_m: p.heightfield_half_width_m,
            heightfield_n: p.heightfield_n,
        });
    }
    let h_p_m = 2.0 * plan.radius_m;
    Ok(Manifest {
        format: MANIFEST_FORMAT.into(),
        particle_name: particle.name.clone(),
        particle_hash: particle.hash.clone(),
        accuracy: plan.level.name().into(),
        solver: backend.name().into(),
        solver_version: solver_version.into(),
        kinematics: plan
            .jobs
            .first()
            .map(|j| j.2.input.control.kinematics)
            .unwrap_or_default(),
        tribo_version: env!("CARGO_PKG_VERSION").into(),
        extra_pairs: 0,
        h_min_m: h_p_m,
        h_max_m: h_p_m,
        // h_p is constant on the sphere: no critical points to count; the
        // sphere's Euler characteristic is recorded.
        morse: 2,
        orientations: vec![ManifestOrientation {
            r_body: [0.0, 0.0, 1.0],
            alpha: 0.0,
            beta: 0.0,
            h_p_m,
            kind: "sphere".into(),
            antipode: 0,
        }],
        jobs,
        results_dir: PathBuf::from("../../../results"),
        prepare_wall_time_s: 0.0,
        support_simplification: None,
    })
}

/// The one orientation's curve of a sphere of radius `radius_m` from its
/// copper and steel results (Eq. 1 on the common force grid, as
/// [`crate::fe::post::build_library`] does for a particle): returns the
/// force grid, N, and the curve (r = +z, h_p = 2R).
pub fn sphere_curve_eq1(
    radius_m: f64,
    copper: &CachedResult,
    steel: &CachedResult,
    n_log: usize,
) -> Result<(Vec<f64>, OrientationCurve), String> {
    let curve = |r: &CachedResult| {
        DepthCurve::from_steps(&r.steps).ok_or_else(|| {
            format!(
                "job {}: none of its {} steps has positive force and depth",
                r.job_id,
                r.steps.len()
            )
        })
    };
    let (cu, st) = (curve(copper)?, curve(steel)?);
    // Common grid top: nothing is extrapolated.
    let f_top = cu.max_force_n().min(st.max_force_n());
    let f_lo = cu.first_force_n().min(st.first_force_n()).max(f_top * 1e-4);
    let grid = force_grid(f_lo, f_top, n_log);
    let h_p_m = 2.0 * radius_m;
    let dz1_m: Vec<f64> = grid.iter().map(|&f| cu.depth_at(f).0).collect();
    let dz2_m: Vec<f64> = grid.iter().map(|&f| st.depth_at(f).0).collect();
    let h_m = dz1_m
        .iter()
        .zip(&dz2_m)
        .map(|(&d1, &d2)| gap_height_eq1(h_p_m, d1, d2))
        .collect();
    Ok((
        grid,
        OrientationCurve {
            r_body: [0.0, 0.0, 1.0],
            kind: "sphere".into(),
            h_p_m,
            dz1_m,
            dz2_m,
            h_m,
        },
    ))
}

/// The library of an isotropic particle: every direction of
/// [`analytic::sphere_supports`]`(radius_m)` carries `curve` (its r_body
/// and kind replaced), on `force_grid_n`, with `provenance`. Validated.
pub fn isotropic_library(
    radius_m: f64,
    force_grid_n: &[f64],
    curve: &OrientationCurve,
    provenance: Provenance,
) -> Result<CurveLibrary, crate::curves::CurveError> {
    let orientations = analytic::sphere_supports(radius_m)
        .into_iter()
        .map(|s| OrientationCurve {
            r_body: [s.r_body.x, s.r_body.y, s.r_body.z],
            kind: s.kind,
            ..curve.clone()
        })
        .collect();
    let lib = CurveLibrary {
        format: FORMAT.into(),
        provenance,
        force_grid_n: force_grid_n.to_vec(),
        orientations,
    };
    lib.validate("isotropic sphere library")?;
    Ok(lib)
}

/// The sphere scene's FE library (module docs). `run_jobs`: run missing
/// jobs this many at a time; `None`: missing results are
/// [`ResolveError::SphereFeMissing`].
pub fn library(
    scene: &Scene,
    particle: &Particle,
    root: &Path,
    run_jobs: Option<usize>,
) -> Result<ResolvedLibrary, ResolveError> {
    if !fe_compatible(scene) {
        return Err(ResolveError::Unsupported {
            scene: scene.name.clone(),
            reason: "the sphere's FE job pair uses the docs/model.md §1.2 materials with plasticity and \
                     hardening, but the scene changes the materials or switches off \
                     plasticity/hardening; use [curves] library = \"analytic\""
                .into(),
        });
    }
    let plan = plan(scene, particle, root)?;
    let backend =
        crate::fe::run::backend_by_name(scene.fe.backend.name()).map_err(|e| fail(scene, e))?;
    let version = match backend.version() {
        Ok(v) => v,
        // No solver here, but the library was built before (e.g. shipped):
        // use it as saved; its jobs cannot be checked against this solver.
        Err(e) if plan.library_path.exists() => {
            eprintln!(
                "warning: scene {}: {e}; using the saved sphere library {} as is",
                scene.name,
                plan.library_path.display()
            );
            let mut lib = load_checked(scene, particle, &plan.library_path, false)?;
            lib.label = sphere_label(&plan.library_path, &lib.library);
            return Ok(lib);
        }
        Err(e) => return Err(fail(scene, e)),
    };
    let mut manifest = manifest_of(&plan, particle, backend.as_ref(), &version, false)
        .map_err(|e| fail(scene, e))?;
    let missing: Vec<&ManifestJob> = manifest
        .jobs
        .iter()
        .filter(|j| load_cached(&plan.results_dir, &j.hash).is_none())
        .collect();
    if !missing.is_empty() {
        let Some(parallel) = run_jobs else {
            return Err(ResolveError::SphereFeMissing {
                scene: scene.name.clone(),
                jobs: missing.iter().map(|j| j.id.clone()).collect(),
                cache: plan.results_dir.join("cache"),
            });
        };
        manifest = manifest_of(&plan, particle, backend.as_ref(), &version, true)
            .map_err(|e| fail(scene, e))?;
        manifest
            .validate(&plan.manifest_path)
            .map_err(|e| fail(scene, e))?;
        manifest
            .save(&plan.manifest_path)
            .map_err(|e| fail(scene, e))?;
        eprintln!(
            "scene {}: running the sphere's FE job pair ({SPHERE_FE_NOTE}) of {}",
            scene.name,
            plan.manifest_path.display()
        );
        let opts = BatchOptions {
            runner: RunnerOptions {
                parallel: parallel.max(1),
                time_limit: None,
                progress_file: STEPS_FILE.into(),
                show_progress: true,
                poll: Duration::from_millis(500),
            },
            force: false,
            results_dir: plan.results_dir.clone(),
        };
        let b = backend.as_ref();
        let m = &manifest;
        let source = crate::fe::run::BackendSource {
            backend: b,
            manifest: m,
        };
        let summary =
            run_manifest(m, &plan.manifest_path, &opts, &source).map_err(|e| fail(scene, e))?;
        let failed = summary.failed();
        if !failed.is_empty() {
            return Err(fail(
                scene,
                format!(
                    "job(s) {} failed; logs: <job dir>/attempt/run.log under {}",
                    failed.join(", "),
                    Manifest::base_dir(&plan.manifest_path).display()
                ),
            ));
        }
    }
    let result = |body: Body| -> Result<CachedResult, ResolveError> {
        let j = manifest
            .job(0, body)
            .ok_or_else(|| fail(scene, "the plan lacks a job"))?;
        load_cached(&plan.results_dir, &j.hash).ok_or_else(|| {
            fail(
                scene,
                format!("job {} has no cached result after its run", j.id),
            )
        })
    };
    let (cu, st) = (result(Body::Copper)?, result(Body::Steel)?);
    let (grid, curve) =
        sphere_curve_eq1(plan.radius_m, &cu, &st, GRID_POINTS).map_err(|e| fail(scene, e))?;
    let provenance = sphere_provenance(&plan, &manifest, &cu, &st, &grid);
    let lib = isotropic_library(plan.radius_m, &grid, &curve, provenance).map_err(|cause| {
        ResolveError::Library {
            scene: scene.name.clone(),
            cause,
        }
    })?;
    // The same cached jobs give the same library: a saved (e.g. shipped)
    // file with the same text is left untouched.
    crate::util::atomic_write_json_if_changed(&plan.library_path, &lib).map_err(|e| {
        fail(
            scene,
            format!("cannot write {}: {e}", plan.library_path.display()),
        )
    })?;
    Ok(ResolvedLibrary {
        label: sphere_label(&plan.library_path, &lib),
        library: lib,
        path: Some(plan.library_path),
        analytic: false,
    })
}

/// The label of a sphere's FE library in summaries: path, solver, level
/// and [`SPHERE_FE_NOTE`].
fn sphere_label(path: &Path, lib: &CurveLibrary) -> String {
    format!(
        "{} ({}, {}, {}; {SPHERE_FE_NOTE})",
        path.display(),
        lib.provenance.solver,
        lib.provenance.accuracy,
        lib.provenance.source
    )
}

fn sphere_provenance(
    plan: &SpherePlan,
    manifest: &Manifest,
    cu: &CachedResult,
    st: &CachedResult,
    grid: &[f64],
) -> Provenance {
    let job = |r: &CachedResult, body: Body| {
        let kept = crate::fe::post::monotone_filter(&r.steps);
        serde_json::json!({
            "id": r.job_id,
            "hash": r.hash,
            "body": body,
            "dofs": r.dofs,
            "solver_wall_s": r.solver_wall_s,
            "solver_cpu_s": r.solver_cpu_s,
            "runner_wall_s": r.runner_wall_s,
            "stop_reason": r.stop_reason,
            "steps_raw": r.steps.len(),
            "steps_kept": kept.len(),
            "max_force_n": kept.last().map(|s| s.force_n),
            "max_depth_m": kept.last().map(|s| s.depth_m),
        })
    };
    let n_dirs = analytic::sphere_supports(plan.radius_m).len();
    Provenance {
        source: "fe".into(),
        description: format!(
            "FE indentation curves of a rigid sphere, R = {:e} m: {SPHERE_FE_NOTE} — one \
             copper and one steel job, {} accuracy, {} {}; a sphere is isotropic, so all {n_dirs} \
             support directions carry the same curve (Eq. 1: h = 2R - dz1 - dz2)",
            plan.radius_m, manifest.accuracy, manifest.solver, manifest.solver_version
        ),
        particle_hash: manifest.particle_hash.clone(),
        solver: format!("{} {}", manifest.solver, manifest.solver_version),
        accuracy: manifest.accuracy.clone(),
        tribo_version: env!("CARGO_PKG_VERSION").into(),
        wall_time_s: cu.solver_wall_s.max(cu.runner_wall_s)
            + st.solver_wall_s.max(st.runner_wall_s),
        details: serde_json::json!({
            "fe_orientations": 1,
            "note": SPHERE_FE_NOTE,
            "radius_m": plan.radius_m,
            "manifest": plan
                .results_dir
                .parent()
                .and_then(|root| plan.manifest_path.strip_prefix(root).ok())
                .unwrap_or(&plan.manifest_path)
                .display()
                .to_string(),
            "manifest_hash": manifest.content_hash(),
            "grid": {
                "policy": "common",
                "f_lo_n": grid.get(1),
                "f_top_n": grid.last(),
                "n_log": grid.len() - 1,
                "spacing": "0 N, then log-spaced from f_lo to f_top",
            },
            "pairing": "dz1 from the copper job, dz2 from the steel job of the same sphere; h = 2R - dz1 - dz2 (Eq. 1)",
            "extrapolated": [],
            "jobs": [job(cu, Body::Copper), job(st, Body::Steel)],
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isotropic_library_has_one_curve_in_every_support_direction() {
        let grid = vec![0.0, 10.0, 100.0];
        let c = OrientationCurve {
            r_body: [0.0, 0.0, 1.0],
            kind: "sphere".into(),
            h_p_m: 2e-3,
            dz1_m: vec![0.0, 1e-6, 1e-5],
            dz2_m: vec![0.0, 5e-7, 4e-6],
            h_m: vec![2e-3, 2e-3 - 1.5e-6, 2e-3 - 1.4e-5],
        };
        let prov = Provenance {
            source: "fe".into(),
            description: SPHERE_FE_NOTE.into(),
            particle_hash: "h".into(),
            solver: "test".into(),
            accuracy: "draft".into(),
            tribo_version: "test".into(),
            wall_time_s: 0.0,
            details: serde_json::Value::Null,
        };
        let lib = isotropic_library(1e-3, &grid, &c, prov).unwrap();
        assert_eq!(lib.orientations.len(), 14);
        for o in &lib.orientations {
            assert_eq!((&o.h_m, &o.dz2_m, o.h_p_m), (&c.h_m, &c.dz2_m, c.h_p_m));
        }
    }
}
