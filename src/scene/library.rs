//! What the library resolvers share: the resolution error, the resolved
//! library, FE library paths and the checked loading of a library file.
//! Below both [`super::resolve`] and [`super::sphere_fe`].

use super::{Effect, MaterialsSpec, Scene};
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
    /// The library is missing and the project root holds no FE results at
    /// all: most likely the command runs outside the project.
    #[error(
        "scene {scene}: no curve library at {library}, and the project root {} holds neither \
         results/ nor solver_decks/; run from the tribo project folder or pass --root \
         PROJECT_DIR (to compute the FE library in {} instead, create a results/ folder there \
         first)",
        root.display(),
        root.display()
    )]
    NotAProject {
        /// Scene name.
        scene: String,
        /// The project root used.
        root: PathBuf,
        /// Where the library was looked for.
        library: PathBuf,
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

/// Whether the scene asks for the docs/model.md §1.2 materials with the full
/// plastic model (what the FE pipeline and the shipped library compute).
pub fn fe_compatible(scene: &Scene) -> bool {
    scene.materials == MaterialsSpec::default()
        && scene.effects.contains(Effect::Plasticity)
        && scene.effects.contains(Effect::Hardening)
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
    if scene.particle.sets_simplification() && library.provenance.source != "analytic" {
        let opts = scene.particle.support_options();
        let set = crate::particle::support::support_orientations_with(particle, 0, &opts).0;
        let want = set.orientations.len() - set.n_extra;
        let have = library
            .orientations
            .iter()
            .filter(|o| o.kind != "extra")
            .count();
        if want != have {
            return Err(mismatch(format!(
                "it has {have} critical support orientations, the scene's simplification \
                 (particle.persistence = {:?}, particle.max_pairs = {}) gives {want}; rerun \
                 fe-prepare with --persistence {} --max-pairs {} and fe-run, or remove the keys",
                opts.persistence.to_string(),
                opts.max_pairs,
                opts.persistence,
                opts.max_pairs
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
