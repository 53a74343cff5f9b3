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
//!   SPEC materials, the full plastic model and no extra pairs (or, when
//!   that file is missing, the FE pipeline's library if it exists; if
//!   neither exists the commands that write the shipped file); otherwise
//!   `"fe"`.
//!
//! The FE pipeline computes the SPEC §1.2 materials only, so `"fe"` (and
//! the default) with other materials or without `plasticity`/`hardening`
//! is an error that says to use `"analytic"` or a library file.

use super::{analytic, Effect, MaterialsSpec, ParticleKind, Scene, DEFAULT_LIBRARY};
use crate::curves::CurveLibrary;
use crate::particle::Particle;
use std::path::{Path, PathBuf};

/// Errors resolving a scene's inputs.
#[derive(Debug, thiserror::Error)]
pub enum ResolveError {
    /// The particle could not be built or loaded.
    #[error("scene {scene}: particle: {reason}")]
    Particle {
        /// Scene name.
        scene: String,
        /// What failed.
        reason: String,
    },
    /// The library file could not be read or is invalid.
    #[error("scene {scene}: curve library: {cause}")]
    Library {
        /// Scene name.
        scene: String,
        /// The cause.
        cause: crate::curves::CurveError,
    },
    /// The library does not belong to the scene's particle or settings.
    #[error("scene {scene}: curve library {path} does not fit: {reason}")]
    Mismatch {
        /// Scene name.
        scene: String,
        /// The library file.
        path: PathBuf,
        /// What differs and what to do.
        reason: String,
    },
    /// The FE results are not computed yet.
    #[error(
        "scene {scene}: the FE curve library {library} does not exist yet. Compute it with\n    {}\n(or run `tribo run` with --run-fe, which calls these and reuses cached jobs)",
        commands.shell_line()
    )]
    FeMissing {
        /// Scene name.
        scene: String,
        /// Where the library is expected.
        library: PathBuf,
        /// The commands that produce it.
        commands: FeCommands,
    },
    /// The sphere's FE job pair could not be planned, run or post-processed.
    #[error("scene {scene}: the sphere's FE job pair: {reason}")]
    SphereFe {
        /// Scene name.
        scene: String,
        /// What failed (solver missing, job failed, …) and where to look.
        reason: String,
    },
    /// The sphere's FE job pair has no cached result yet.
    #[error(
        "scene {scene}: the sphere's FE curve (1 FE orientation: one copper and one steel job) \
         is not computed yet: job(s) {} have no result in {}. Run the scene with \
         `tribo run <scene file> --out <dir> --run-fe` (two FE jobs, cached by content)",
        jobs.join(", "),
        cache.display()
    )]
    SphereFeMissing {
        /// Scene name.
        scene: String,
        /// Ids of the jobs without a result.
        jobs: Vec<String>,
        /// The cache folder searched.
        cache: PathBuf,
    },
    /// The scene asks for something the FE pipeline cannot do.
    #[error("scene {scene}: {reason}")]
    Unsupported {
        /// Scene name.
        scene: String,
        /// What is not supported and the alternative.
        reason: String,
    },
}

/// The FE commands that produce a scene's library.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FeCommands {
    /// Arguments of `tribo fe-prepare`.
    pub prepare: Vec<String>,
    /// Arguments of `tribo fe-run`.
    pub run: Vec<String>,
}

impl FeCommands {
    /// `tribo fe-prepare … && tribo fe-run …` as one shell line.
    pub fn shell_line(&self) -> String {
        let quote = |a: &String| {
            if a.chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_./=".contains(c))
            {
                a.clone()
            } else {
                format!("'{}'", a.replace('\'', "'\\''"))
            }
        };
        format!(
            "tribo {} && tribo {}",
            self.prepare.iter().map(quote).collect::<Vec<_>>().join(" "),
            self.run.iter().map(quote).collect::<Vec<_>>().join(" ")
        )
    }
}

/// A resolved curve library and how to name it in outputs.
#[derive(Debug, Clone)]
pub struct ResolvedLibrary {
    /// The library.
    pub library: CurveLibrary,
    /// The file it came from (None for an analytic library built in memory).
    pub path: Option<PathBuf>,
    /// Label for summaries: the path, or `analytic (…)`.
    pub label: String,
    /// Whether it is an analytic (not FE) library.
    pub analytic: bool,
}

/// Builds or loads the scene's particle; returns it with load warnings.
pub fn particle(scene: &Scene) -> Result<(Particle, Vec<String>), ResolveError> {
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
            Particle::load(path).map_err(|e| err(e.to_string()))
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

/// `p` under `root` (`p` itself for root `.`, for readable messages;
/// absolute paths unchanged).
pub fn rooted(root: &Path, p: &Path) -> PathBuf {
    if root == Path::new(".") || p.is_absolute() {
        p.to_owned()
    } else {
        root.join(p)
    }
}

/// Where the FE pipeline writes the library of `particle_name` at `level`
/// with `backend` under the project root `root`.
pub fn fe_library_path(root: &Path, particle_name: &str, level: &str, backend: &str) -> PathBuf {
    rooted(root, Path::new("results"))
        .join(crate::fe::prepare::folder_name(particle_name))
        .join(format!("{level}-{backend}"))
        .join("library.json")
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
        (ParticleKind::Mesh, Some(p)) => prepare.push(p.display().to_string()),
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
    let manifest = rooted(root, Path::new("solver_decks"))
        .join(crate::fe::prepare::folder_name(&particle.name))
        .join(format!("{}-{}", scene.fe.level, scene.fe.backend.name()))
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

/// Whether the scene asks for the SPEC §1.2 materials with the full
/// plastic model (what the FE pipeline and the shipped library compute).
pub fn fe_compatible(scene: &Scene) -> bool {
    scene.materials == MaterialsSpec::default()
        && scene.effects.contains(Effect::Plasticity)
        && scene.effects.contains(Effect::Hardening)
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
            scene.fe.backend.name(),
        )
    };
    let need_fe_compatible = |what: &str| -> Result<(), ResolveError> {
        if fe_compatible(scene) {
            Ok(())
        } else {
            Err(ResolveError::Unsupported {
                scene: scene.name.clone(),
                reason: format!(
                    "{what} holds FE curves of the SPEC §1.2 materials with plasticity and \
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

/// Loads the library file `path` and checks that it belongs to the scene's
/// particle (and, with `check_extra`, its number of extra orientations).
pub(super) fn load_checked(
    scene: &Scene,
    particle: &Particle,
    path: &Path,
    check_extra: bool,
) -> Result<ResolvedLibrary, ResolveError> {
    let library = CurveLibrary::load(path).map_err(|cause| ResolveError::Library {
        scene: scene.name.clone(),
        cause,
    })?;
    let mismatch = |reason: String| ResolveError::Mismatch {
        scene: scene.name.clone(),
        path: path.to_owned(),
        reason,
    };
    if library.provenance.particle_hash != particle.hash {
        return Err(mismatch(format!(
            "it was computed for particle hash {}…, the scene's particle {} has hash {}…; \
             compute a library for this particle (`tribo fe-prepare` + `tribo fe-run`) or \
             use library = \"analytic\"",
            short(&library.provenance.particle_hash),
            particle.name,
            short(&particle.hash)
        )));
    }
    if check_extra {
        let n_extra = library
            .orientations
            .iter()
            .filter(|o| o.kind == "extra")
            .count();
        if n_extra != 2 * scene.fe.extra_pairs {
            return Err(mismatch(format!(
                "it has {n_extra} extra orientations, the scene asks for fe.extra_pairs = {} \
                 ({} orientations); rerun fe-prepare with --extra {} and fe-run",
                scene.fe.extra_pairs,
                2 * scene.fe.extra_pairs,
                scene.fe.extra_pairs
            )));
        }
    }
    let analytic = library.provenance.source == "analytic";
    let label = if analytic {
        format!("analytic (NOT FE): {}", path.display())
    } else {
        format!(
            "{} ({} {}, {})",
            path.display(),
            library.provenance.solver,
            library.provenance.accuracy,
            library.provenance.source
        )
    };
    Ok(ResolvedLibrary {
        library,
        path: Some(path.to_owned()),
        label,
        analytic,
    })
}

fn short(h: &str) -> &str {
    &h[..h.len().min(12)]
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
            let o = analytic::support_orientation_list(particle, scene.fe.extra_pairs);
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
