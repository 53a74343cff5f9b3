//! The job manifest written by `tribo fe-prepare` and read by `tribo fe-run`
//! (docs/model.md §1.2): every indentation job of one particle at one accuracy level
//! with one solver, its content hash, orientation, material and paths, and
//! the exact commands that run it.
//!
//! # Layout
//! ```text
//! <out>/solver_decks/<particle>/<accuracy>-<solver>/manifest.json
//! <out>/solver_decks/<particle>/<accuracy>-<solver>/<job id>/   one folder per job:
//!     job-input.json     the full JobInput (SI) every attempt is rendered from
//!     job.json           summary: id, hash, label, material, mesh, control
//!     *.geo, deck        written by the backend at prepare time (for reading)
//!     attempt/           the current fe-run attempt: deck, mesh, outputs,
//!                        run.log (stdout+stderr), run-status.json
//! <out>/results/cache/<hash>/   a finished job's result (see `run`)
//! ```
//! Paths inside the manifest are relative to the manifest's folder, so a
//! prepared tree can be moved as a whole; [`Manifest::validate`] rejects
//! absolute paths and `..` in them (the results folder may only climb to
//! the tree's root `<out>`).
//!
//! A manifest is data, not a program: the commands it lists are what the
//! backend returned at prepare time, for reading only. `fe-run` renders
//! each attempt again with the backend the manifest names (and checks its
//! version), and never runs a command taken from the manifest.
//!
//! # Content hash
//! [`job_hash`] is the SHA-256 of the canonical JSON (struct fields in
//! declaration order, maps sorted, shortest round-trip floats) of
//! everything that determines a job's result: the height field, the
//! material, the mesh spec, the load control, the backend's name and
//! version and the text of every template the backend renders. Paths,
//! labels and timestamps are left out, so the same job prepared into
//! another folder finds its cached result.

use crate::fe::error::FeError;
use crate::fe::job::{Control, HeightField, Material, MeshSpec};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Format tag of every manifest.
pub const MANIFEST_FORMAT: &str = "tribo-fe-manifest/1";

/// File name of the manifest inside its folder.
pub const MANIFEST_FILE: &str = "manifest.json";

/// Which body a job's block is made of (docs/model.md §1.2 table).
#[derive(
    Debug,
    Clone,
    Copy,
    Serialize,
    Deserialize,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum Body {
    /// Body 1, the copper disc (below the particle).
    Copper,
    /// Body 2, the 16MnCr5 specimen (above the particle).
    Steel,
}

impl Body {
    /// Both bodies, copper first.
    pub const ALL: [Body; 2] = [Body::Copper, Body::Steel];

    /// The material law of this body (docs/model.md §1.2).
    pub fn material(self) -> Material {
        match self {
            Body::Copper => Material::copper(),
            Body::Steel => Material::steel_16mncr5(),
        }
    }

    /// Its name, as in manifests and on the command line: `copper` or `steel`.
    pub fn name(self) -> &'static str {
        match self {
            Body::Copper => "copper",
            Body::Steel => "steel",
        }
    }

    /// Two-letter tag used in job ids: `cu` or `st`.
    pub fn tag(self) -> &'static str {
        match self {
            Body::Copper => "cu",
            Body::Steel => "st",
        }
    }
}

/// One external command of a job, in a form that can be stored and re-run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct JobCommand {
    /// Program name (looked up on PATH) or path.
    pub program: String,
    /// Arguments.
    pub args: Vec<String>,
    /// Environment variables set for this command (on top of the inherited
    /// environment and the runner's BLAS settings).
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    /// Working folder relative to the job folder; `None` = the job folder.
    #[serde(default)]
    pub cwd: Option<PathBuf>,
}

impl JobCommand {
    /// Captures program, arguments, environment and working folder of a
    /// [`std::process::Command`] (as the backends return them). A working
    /// folder equal to `job_dir` (or inside it) is stored relative to it.
    pub fn from_command(cmd: &std::process::Command, job_dir: &Path) -> Self {
        let env = cmd
            .get_envs()
            .filter_map(|(k, v)| {
                Some((
                    k.to_string_lossy().into_owned(),
                    v?.to_string_lossy().into_owned(),
                ))
            })
            .collect();
        let cwd = cmd.get_current_dir().map(|d| {
            d.strip_prefix(job_dir)
                .map(Path::to_path_buf)
                .unwrap_or_else(|_| d.to_path_buf())
        });
        JobCommand {
            program: cmd.get_program().to_string_lossy().into_owned(),
            args: cmd
                .get_args()
                .map(|a| a.to_string_lossy().into_owned())
                .collect(),
            env,
            cwd: cwd.filter(|c| !c.as_os_str().is_empty()),
        }
    }

    /// The command as one shell-like line (for logs and error messages).
    pub fn display_line(&self) -> String {
        let mut s = self.program.clone();
        for a in &self.args {
            s.push(' ');
            if a.contains(' ') {
                s.push_str(&format!("'{a}'"));
            } else {
                s.push_str(a);
            }
        }
        s
    }
}

/// A support orientation as listed in the manifest.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ManifestOrientation {
    /// Orientation vector in the body frame (unit), docs/model.md §1.1.
    pub r_body: [f64; 3],
    /// Angle α, rad.
    pub alpha: f64,
    /// Angle β, rad.
    pub beta: f64,
    /// Particle height h_p(r), m.
    pub h_p_m: f64,
    /// `max`, `min`, `saddle` or `extra`.
    pub kind: String,
    /// Index of the antipodal orientation −r in the same list.
    pub antipode: usize,
}

/// One indentation job in the manifest.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ManifestJob {
    /// Short unique id, also the job folder's name: `o07-cu`.
    pub id: String,
    /// Index into [`Manifest::orientations`]: the face pointing along −r
    /// of this orientation is pressed into the block.
    pub orientation: usize,
    /// Block material.
    pub body: Body,
    /// The material law (copy of `body.material()` at prepare time).
    pub material: Material,
    /// Content hash ([`job_hash`]), the key of the result cache.
    pub hash: String,
    /// Job folder relative to the manifest's folder.
    pub dir: PathBuf,
    /// The backend's commands at prepare time (mesh, then solve), for
    /// reading only: `fe-run` takes the commands from the backend again.
    #[serde(default)]
    pub commands: Vec<JobCommand>,
    /// Mesh of the block.
    pub mesh: MeshSpec,
    /// Load control.
    pub control: Control,
    /// Half-width of the height field, m (sized from the expected contact radius).
    pub heightfield_half_width_m: f64,
    /// Grid points per side of the height field.
    pub heightfield_n: usize,
}

/// All jobs of one particle at one accuracy level with one solver.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    /// Always [`MANIFEST_FORMAT`].
    pub format: String,
    /// Particle name (file stem or `example`).
    pub particle_name: String,
    /// SHA-256 of the particle mesh.
    pub particle_hash: String,
    /// Accuracy level name (`draft`, `standard`, `fine`).
    pub accuracy: String,
    /// Backend name (`freefem`, `dolfinx`).
    pub solver: String,
    /// Backend (solver) version string.
    pub solver_version: String,
    /// Kinematics of every job (absent = small strain).
    #[serde(default, skip_serializing_if = "crate::fe::job::Kinematics::is_small")]
    pub kinematics: crate::fe::job::Kinematics,
    /// tribo version that prepared the jobs.
    pub tribo_version: String,
    /// Number of extra orientation pairs requested (`--extra`).
    pub extra_pairs: usize,
    /// Smallest and largest particle height over the sphere, m.
    pub h_min_m: f64,
    /// Largest particle height over the sphere, m.
    pub h_max_m: f64,
    /// Morse count #max − #saddle + #min of the support set (should be 2).
    pub morse: i64,
    /// Support orientations, closed under r → −r.
    pub orientations: Vec<ManifestOrientation>,
    /// Jobs: every orientation × {copper, steel}.
    pub jobs: Vec<ManifestJob>,
    /// Results folder relative to the manifest's folder (default
    /// `../../../results`, i.e. `<out>/results`).
    pub results_dir: PathBuf,
    /// Wall time of `fe-prepare`, s.
    pub prepare_wall_time_s: f64,
    /// How the support orientations were chosen (docs/model.md §1.1): the
    /// persistence threshold and orientation budget, the critical pairs
    /// found, kept and merged, and the largest h_p error the merging costs.
    /// Absent in manifests written before it was recorded, and when the
    /// orientation set was given rather than searched. Not part of any job
    /// hash or of [`Manifest::content_hash`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub support_simplification: Option<crate::particle::support::SimplificationReport>,
}

/// Everything that determines a job's result; [`job_hash`] hashes its JSON.
#[derive(Debug, Clone, Serialize)]
pub struct JobHashInput<'a> {
    /// Indenter surface.
    pub height_field: &'a HeightField,
    /// Indenter surface as hull planes (finite-strain jobs of convex
    /// particles; left out when absent, so other hashes do not change).
    #[serde(skip_serializing_if = "no_hull_planes")]
    pub hull_planes: &'a Option<crate::fe::job::HullPlanes>,
    /// The band rule of a banded job ([`crate::fe::bands::RULE`]; left out
    /// for single-mesh jobs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub band_rule: Option<&'static str>,
    /// Block material.
    pub material: &'a Material,
    /// Block mesh.
    pub mesh: &'a MeshSpec,
    /// Load control.
    pub control: &'a Control,
    /// Backend name.
    pub backend_name: &'a str,
    /// Backend (solver) version.
    pub backend_version: &'a str,
    /// Template name → template text, of every template the backend renders.
    pub templates: &'a BTreeMap<String, String>,
}

impl<'a> JobHashInput<'a> {
    /// The hash input of the job `input` run by the backend `backend_name`
    /// at `backend_version` with its `templates`.
    pub fn new(
        input: &'a crate::fe::backend::JobInput,
        backend_name: &'a str,
        backend_version: &'a str,
        templates: &'a BTreeMap<String, String>,
    ) -> Self {
        JobHashInput {
            height_field: &input.height_field,
            hull_planes: &input.hull_planes,
            band_rule: (input.control.mesh_bands > 1).then_some(crate::fe::bands::RULE),
            material: &input.material,
            mesh: &input.mesh,
            control: &input.control,
            backend_name,
            backend_version,
            templates,
        }
    }
}

fn no_hull_planes(p: &&Option<crate::fe::job::HullPlanes>) -> bool {
    p.is_none()
}

/// SHA-256 (hex) of the canonical JSON of `input` (see the module docs).
pub fn job_hash(input: &JobHashInput<'_>) -> String {
    let json = serde_json::to_vec(input).expect("job hash input is always serialisable");
    crate::util::sha256_hex(&json)
}

impl Manifest {
    /// SHA-256 over the particle hash, accuracy, solver, extra pairs, the
    /// antipode pairing and the sorted (id, orientation, body, job hash)
    /// list: identifies the set of results a library is built from. No
    /// floats enter it, so it survives a JSON round trip unchanged.
    pub fn content_hash(&self) -> String {
        let mut jobs: Vec<(&str, usize, Body, &str)> = self
            .jobs
            .iter()
            .map(|j| (j.id.as_str(), j.orientation, j.body, j.hash.as_str()))
            .collect();
        jobs.sort_by(|a, b| a.0.cmp(b.0));
        let antipodes: Vec<usize> = self.orientations.iter().map(|o| o.antipode).collect();
        let key = serde_json::json!({
            "particle_hash": self.particle_hash,
            "accuracy": self.accuracy,
            "solver": self.solver,
            "solver_version": self.solver_version,
            "extra_pairs": self.extra_pairs,
            "antipodes": antipodes,
            "jobs": jobs,
        });
        crate::util::sha256_hex(key.to_string().as_bytes())
    }

    /// Reads a manifest and checks its invariants.
    pub fn load(path: &Path) -> Result<Self, FeError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| FeError::io("cannot read manifest", path, e))?;
        let m: Manifest = serde_json::from_str(&text).map_err(|source| FeError::Json {
            path: path.to_owned(),
            what: "job manifest (tribo-fe-manifest/1)",
            source,
        })?;
        m.validate(path)?;
        Ok(m)
    }

    /// Writes the manifest atomically.
    pub fn save(&self, path: &Path) -> Result<(), FeError> {
        crate::util::atomic_write_json(path, self)
            .map_err(|e| FeError::io("cannot write manifest", path, e))
    }

    /// Checks format tag, unique ids and hashes, orientation indices and
    /// antipodes; `path` names the manifest in errors.
    pub fn validate(&self, path: &Path) -> Result<(), FeError> {
        let bad = |reason: String| FeError::BadManifest {
            path: path.to_owned(),
            reason,
        };
        if self.format != MANIFEST_FORMAT {
            return Err(bad(format!(
                "format is {:?}, expected {MANIFEST_FORMAT:?}",
                self.format
            )));
        }
        let n = self.orientations.len();
        for (i, o) in self.orientations.iter().enumerate() {
            if o.antipode >= n || self.orientations[o.antipode].antipode != i {
                return Err(bad(format!(
                    "orientation {i}: antipode index {} is not a mutual pair",
                    o.antipode
                )));
            }
        }
        let mut ids = std::collections::BTreeSet::new();
        for j in &self.jobs {
            if !ids.insert(j.id.as_str()) {
                return Err(bad(format!("job id {} appears twice", j.id)));
            }
            if j.orientation >= n {
                return Err(bad(format!(
                    "job {}: orientation index {} out of range (0..{n})",
                    j.id, j.orientation
                )));
            }
            check_relative(&j.dir, 0).map_err(|e| bad(format!("job {}: dir {e}", j.id)))?;
        }
        check_relative(&self.results_dir, 3).map_err(|e| bad(format!("results_dir {e}")))?;
        Ok(())
    }

    /// Folder holding the manifest file at `manifest_path`.
    pub fn base_dir(manifest_path: &Path) -> PathBuf {
        match manifest_path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        }
    }

    /// The job with this orientation index and body, if prepared.
    pub fn job(&self, orientation: usize, body: Body) -> Option<&ManifestJob> {
        self.jobs
            .iter()
            .find(|j| j.orientation == orientation && j.body == body)
    }
}

/// Checks that `p` is relative, with only plain components after at most
/// `max_up` leading `..` (the manifest sits three folders below `<out>`),
/// and at least one plain component: a path that stays inside the tree.
pub fn check_relative(p: &Path, max_up: usize) -> Result<(), String> {
    use std::path::Component;
    let mut up = 0;
    let mut plain = 0;
    for c in p.components() {
        match c {
            Component::ParentDir if plain == 0 && up < max_up => up += 1,
            Component::Normal(_) => plain += 1,
            Component::CurDir => {}
            _ => {
                return Err(format!(
                    "{:?} leaves the prepared tree (absolute paths and `..` are not allowed{})",
                    p.display().to_string(),
                    if max_up > 0 {
                        format!(" beyond {max_up} leading `..`")
                    } else {
                        String::new()
                    }
                ))
            }
        }
    }
    if plain == 0 {
        return Err(format!("{:?} names no folder", p.display().to_string()));
    }
    Ok(())
}

/// A folder name made of the particle name: ASCII letters, digits, `.`,
/// `_` and `-` kept, anything else `_`.
pub fn folder_name(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() {
        "particle".into()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs() -> (
        HeightField,
        Material,
        MeshSpec,
        Control,
        BTreeMap<String, String>,
    ) {
        let hf = HeightField {
            nx: 2,
            ny: 2,
            x0_m: -1e-4,
            y0_m: -1e-4,
            dx_m: 2e-4,
            dy_m: 2e-4,
            height_m: vec![1e-5, 2e-5, 3e-5, 0.0],
        };
        let mesh = MeshSpec {
            half_width_m: 1e-3,
            depth_m: 1e-3,
            h_fine_m: 2e-5,
            grading: 0.3,
            h_max_m: 2e-4,
            cover_cells: 0,
        };
        let control = Control {
            force_target_n: 5000.0,
            depth_max_m: 3e-4,
            n_steps: 20,
            penalty_factor: 10.0,
            newton_rtol: 1e-8,
            max_newton_its: 30,
            max_cutbacks: 5,
            kinematics: Default::default(),
            first_step_m: 0.0,
            max_step_per_depth: 0.0,
            mesh_bands: 0,
        };
        let mut t = BTreeMap::new();
        t.insert("deck.edp".to_string(), "// deck".to_string());
        (hf, Material::copper(), mesh, control, t)
    }

    fn h(
        hf: &HeightField,
        m: &Material,
        me: &MeshSpec,
        c: &Control,
        t: &BTreeMap<String, String>,
        v: &str,
    ) -> String {
        job_hash(&JobHashInput {
            height_field: hf,
            hull_planes: &None,
            band_rule: None,
            material: m,
            mesh: me,
            control: c,
            backend_name: "freefem",
            backend_version: v,
            templates: t,
        })
    }

    #[test]
    fn paths_that_leave_the_tree_are_rejected() {
        assert!(check_relative(Path::new("o00-cu"), 0).is_ok());
        assert!(check_relative(Path::new("./o00-cu"), 0).is_ok());
        assert!(check_relative(Path::new("../../../results"), 3).is_ok());
        for bad in ["../o00-cu", "/tmp/x", "a/../../b", ".", ""] {
            assert!(check_relative(Path::new(bad), 0).is_err(), "{bad}");
        }
        assert!(check_relative(Path::new("../../../../etc"), 3).is_err());
        assert!(check_relative(Path::new("../../.."), 3).is_err());
        assert!(check_relative(Path::new("/abs/results"), 3).is_err());
    }

    #[test]
    fn job_hash_is_stable_and_sensitive_to_every_input() {
        let (hf, m, me, c, t) = inputs();
        let base = h(&hf, &m, &me, &c, &t, "4.11");
        assert_eq!(base, h(&hf.clone(), &m, &me, &c, &t.clone(), "4.11"));
        let mut hf2 = hf.clone();
        hf2.height_m[1] += 1e-12;
        assert_ne!(base, h(&hf2, &m, &me, &c, &t, "4.11"));
        assert_ne!(
            base,
            h(&hf, &Material::steel_16mncr5(), &me, &c, &t, "4.11")
        );
        let mut me2 = me;
        me2.h_fine_m *= 0.5;
        assert_ne!(base, h(&hf, &m, &me2, &c, &t, "4.11"));
        let mut c2 = c;
        c2.n_steps += 1;
        assert_ne!(base, h(&hf, &m, &me, &c2, &t, "4.11"));
        assert_ne!(base, h(&hf, &m, &me, &c, &t, "4.12"));
        let mut t2 = t.clone();
        t2.insert("deck.edp".into(), "// deck changed".into());
        assert_ne!(base, h(&hf, &m, &me, &c, &t2, "4.11"));
    }
}
