//! From a scene to concrete inputs: the particle and the curve library.
//!
//! Library resolution (`[curves] library`):
//! * `"analytic"`: built here from the particle (support orientations with
//!   `fe.extra_pairs`, paraboloid-fit face radii) and the scene's materials
//!   and effects ([`super::analytic`]); labelled ANALYTIC everywhere.
//! * a path: that file; its `provenance.particle_hash` must match the
//!   scene's particle (an FE library of another particle is an error).
//! * `"fe"`: the FE pipeline's library of this particle, accuracy level and
//!   backend, `results/<particle>/<level>-<backend>/library.json` under the
//!   project root, checked for the particle hash and the number of extra
//!   orientation pairs. When it is missing the error gives the exact
//!   `tribo fe-prepare … && tribo fe-run …` commands ([`FeCommands`]).
//!   For a sphere (`kind = "sphere"`) `"fe"` means ONE job pair (copper +
//!   steel) of the rigid sphere, whose curve every support direction
//!   carries ([`super::sphere_fe`]: "1 FE orientation (sphere)").
//! * absent: [`super::DEFAULT_LIBRARY`] for the example particle with the
//!   docs/model.md §1.2 materials, the full plastic model and no extra pairs (or, when
//!   that file is missing, the FE pipeline's library if it exists; if
//!   neither exists the commands that write the shipped file); otherwise
//!   `"fe"`.
//!
//! The FE pipeline computes the docs/model.md §1.2 materials only, so `"fe"` (and
//! the default) with other materials or without `plasticity`/`hardening`
//! is an error that says to use `"analytic"` or a library file.

use super::library::load_checked;
pub use super::library::{
    fe_compatible, fe_library_path, rooted, FeCommands, ResolveError, ResolvedLibrary,
};
use super::{analytic, ParticleKind, Scene, DEFAULT_LIBRARY};
use crate::particle::Particle;
use std::path::{Path, PathBuf};

/// Builds or loads the scene's particle; returns it with load warnings.
pub fn particle(scene: &Scene, root: &Path) -> Result<(Particle, Vec<String>), ResolveError> {
    let err = |reason: String| ResolveError::Particle {
        scene: scene.name.clone(),
        reason,
    };
    match scene.particle.kind {
        ParticleKind::Example => Ok((Particle::builtin_example(), Vec::new())),
        ParticleKind::Mesh => {
            let path = scene
                .particle
                .path
                .as_ref()
                .ok_or_else(|| err("kind = \"mesh\" needs path".into()))?;
            Particle::load(&rooted(root, path)).map_err(|e| err(e.to_string()))
        }
        ParticleKind::Sphere => {
            let r = scene
                .particle
                .radius_m
                .ok_or_else(|| err("kind = \"sphere\" needs radius_m".into()))?;
            let (v, t) = crate::particle::shapes::icosphere(r, 4);
            Particle::from_indexed(
                &format!("sphere-{:.0}um", r * 1e6),
                Path::new("<icosphere>"),
                v,
                t,
            )
            .map_err(|e| err(e.to_string()))
        }
    }
}

/// Whether `root` looks like a tribo project folder (it holds `results/`
/// or `solver_decks/`), where FE batches and libraries belong.
pub fn looks_like_project(root: &Path) -> bool {
    root.join("results").is_dir() || root.join("solver_decks").is_dir()
}

/// The `fe-prepare` / `fe-run` commands of a scene (mesh particles by
/// path, the example by `--builtin example`), `jobs` FE jobs at a time.
/// With `library_out` the library is written there (`fe-run --library`)
/// instead of the FE pipeline's default place.
pub fn fe_commands(
    scene: &Scene,
    particle: &Particle,
    root: &Path,
    jobs: usize,
    library_out: Option<&Path>,
) -> FeCommands {
    let mut prepare = vec!["fe-prepare".to_string()];
    match (&scene.particle.kind, &scene.particle.path) {
        (ParticleKind::Mesh, Some(p)) => prepare.push(rooted(root, p).display().to_string()),
        _ => prepare.extend(["--builtin".into(), "example".into()]),
    }
    prepare.extend([
        "--accuracy".into(),
        scene.fe.level.clone(),
        "--solver".into(),
        scene.fe.backend.name().into(),
        "--extra".into(),
        scene.fe.extra_pairs.to_string(),
        "--out".into(),
        root.display().to_string(),
    ]);
    if !scene.fe.kinematics.is_small() {
        prepare.extend(["--kinematics".into(), scene.fe.kinematics.as_str().into()]);
    }
    if let Some(p) = &scene.particle.persistence {
        prepare.extend(["--persistence".into(), p.clone()]);
    }
    if let Some(n) = scene.particle.max_pairs {
        prepare.extend(["--max-pairs".into(), n.to_string()]);
    }
    let manifest = rooted(root, Path::new("solver_decks"))
        .join(crate::fe::prepare::folder_name(&particle.name))
        .join(format!("{}-{}", scene.fe.level, scene.fe.folder_solver()))
        .join(crate::fe::manifest::MANIFEST_FILE);
    let mut run = vec![
        "fe-run".into(),
        "--manifest".into(),
        manifest.display().to_string(),
        "--jobs".into(),
        jobs.to_string(),
    ];
    if let Some(l) = library_out {
        run.extend(["--library".into(), l.display().to_string()]);
    }
    FeCommands { prepare, run }
}

/// What a scene's `[curves] library` resolves to, before loading.
#[derive(Debug, Clone, PartialEq)]
pub enum LibraryChoice {
    /// Build the analytic library.
    Analytic,
    /// Load this file (given by the scene or the shipped default).
    File(PathBuf),
    /// The FE pipeline's library at this path; when it is missing, the
    /// commands write it to the second path if given (the shipped default).
    Fe(PathBuf, Option<PathBuf>),
    /// A sphere's FE library: one job pair, written to this path
    /// ([`super::sphere_fe`]).
    SphereFe(PathBuf),
}

/// Decides where the library comes from (module docs); `root` is the
/// project root (relative paths in the scene are relative to it).
pub fn library_choice(
    scene: &Scene,
    particle: &Particle,
    root: &Path,
) -> Result<LibraryChoice, ResolveError> {
    let fe_path = || {
        fe_library_path(
            root,
            &particle.name,
            &scene.fe.level,
            &scene.fe.folder_solver(),
        )
    };
    let need_fe_compatible = |what: &str| -> Result<(), ResolveError> {
        if fe_compatible(scene) {
            Ok(())
        } else {
            Err(ResolveError::Unsupported {
                scene: scene.name.clone(),
                reason: format!(
                    "{what} holds FE curves of the docs/model.md §1.2 materials with plasticity and \
                     hardening, but the scene changes the materials or switches off \
                     plasticity/hardening; use [curves] library = \"analytic\" or a library \
                     file computed for these materials"
                ),
            })
        }
    };
    match scene.curves.library.as_deref() {
        Some("analytic") => Ok(LibraryChoice::Analytic),
        Some("fe") => {
            need_fe_compatible("the FE pipeline")?;
            if scene.particle.kind == ParticleKind::Sphere {
                return Ok(LibraryChoice::SphereFe(fe_path()));
            }
            Ok(LibraryChoice::Fe(fe_path(), None))
        }
        Some(path) => Ok(LibraryChoice::File(rooted(root, Path::new(path)))),
        None => {
            if scene.particle.kind == ParticleKind::Example && scene.fe.extra_pairs == 0 {
                need_fe_compatible(DEFAULT_LIBRARY)?;
                let shipped = rooted(root, Path::new(DEFAULT_LIBRARY));
                let fe = fe_path();
                if shipped.exists() || !fe.exists() {
                    if shipped.exists() {
                        Ok(LibraryChoice::File(shipped))
                    } else {
                        Ok(LibraryChoice::Fe(shipped.clone(), Some(shipped)))
                    }
                } else {
                    Ok(LibraryChoice::Fe(fe, None))
                }
            } else if scene.particle.kind == ParticleKind::Sphere {
                need_fe_compatible("the sphere's FE job pair")?;
                Ok(LibraryChoice::SphereFe(fe_path()))
            } else {
                need_fe_compatible("the FE pipeline")?;
                Ok(LibraryChoice::Fe(fe_path(), None))
            }
        }
    }
}

/// Loads or builds the scene's library. `fe_jobs` is used only in the
/// commands of a [`ResolveError::FeMissing`]. A sphere's FE library is
/// built from its cached job pair and never runs a solver here
/// ([`super::sphere_fe::library`] does with `run_jobs`).
pub fn library(
    scene: &Scene,
    particle: &Particle,
    root: &Path,
    fe_jobs: usize,
) -> Result<ResolvedLibrary, ResolveError> {
    match library_choice(scene, particle, root)? {
        LibraryChoice::SphereFe(_) => super::sphere_fe::library(scene, particle, root, None),
        LibraryChoice::Analytic => analytic_library(scene, particle),
        LibraryChoice::File(path) => load_checked(scene, particle, &path, false),
        LibraryChoice::Fe(path, out) => {
            if !path.exists() && !looks_like_project(root) {
                return Err(ResolveError::NotAProject {
                    scene: scene.name.clone(),
                    root: root.to_path_buf(),
                    library: path,
                });
            }
            if !path.exists() {
                return Err(ResolveError::FeMissing {
                    scene: scene.name.clone(),
                    library: path,
                    commands: fe_commands(scene, particle, root, fe_jobs, out.as_deref()),
                });
            }
            load_checked(scene, particle, &path, true)
        }
    }
}

/// The analytic library of the scene (module docs).
pub fn analytic_library(
    scene: &Scene,
    particle: &Particle,
) -> Result<ResolvedLibrary, ResolveError> {
    let (disc, spec) = analytic::analytic_materials(&scene.materials, &scene.effects);
    let grid = crate::curves::analytic::default_force_grid_n();
    let (supports, shape) = match scene.particle.kind {
        ParticleKind::Sphere => {
            let r = scene.particle.radius_m.unwrap_or_default();
            (
                analytic::sphere_supports(r),
                format!("rigid sphere, radius {r:e} m"),
            )
        }
        _ => {
            let o = analytic::support_orientation_list_with(
                particle,
                scene.fe.extra_pairs,
                &scene.particle.support_options(),
            );
            (
                analytic::mesh_supports(&particle.vertices_body_m, &o),
                format!(
                    "particle {} ({} support orientations, face radii from paraboloid fits)",
                    particle.name,
                    o.len()
                ),
            )
        }
    };
    let library = analytic::library(&supports, &disc, &spec, &grid, &shape, &particle.hash)
        .map_err(|cause| ResolveError::Library {
            scene: scene.name.clone(),
            cause,
        })?;
    Ok(ResolvedLibrary {
        label: format!("analytic (NOT FE): {shape}"),
        library,
        path: None,
        analytic: true,
    })
}
