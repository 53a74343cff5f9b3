//! FEniCSx dolfinx 0.5.2 backend (docs/model.md §1.2, §4): the second, independent
//! solver of the indentation problem, with the same physics, inputs and
//! outputs as the FreeFEM backend (contract: `templates/README.md`), so
//! that the pipeline treats both alike and each validates the other.
//!
//! What differs from FreeFEM is only the route to the mesh and the deck:
//! gmsh meshes the shared `templates/gmsh/block.geo` (rendered exactly as
//! the FreeFEM backend renders it), and because dolfinx 0.5.2 reads XDMF
//! and this machine has no gmsh Python module, [`Backend::write_job`] runs
//! gmsh itself and converts `block.msh` → `block.xdmf` in-process with
//! meshio through pyo3 ([`crate::fe::meshio`]). It returns one command:
//! `/usr/bin/python3 indent.py`, rendered from `templates/dolfinx/indent.py`
//! (P2 displacement, J2 radial return at quadrature points with the
//! consistent tangent, penalty contact assembled on the top facets, Newton
//! with line search, MUMPS Cholesky).
//!
//! Job folder after [`Backend::write_job`]:
//! ```text
//! block.geo        gmsh geometry (mm), as the FreeFEM backend writes it
//! block.msh        gmsh mesh (format 2.2)
//! block.xdmf/.h5   tetrahedra only, for XDMFFile.read_mesh(name="Grid")
//! heightfield.txt  indenter height field (mm), format in templates/README.md
//! indent.py        dolfinx deck (mm–N–MPa)
//! ```
//! and after the command ran: `steps.csv`, `status.json`.
//!
//! Running with MPI (`mpirun -n 2`) works (the deck is written for it and
//! gives the same numbers) but was slower on this 2-core machine, so the
//! backend runs one serial process per job; parallelism is several jobs.

pub use super::contact_square_mm;
use super::freefem::{heightfield_text_mm, FreeFem};
use super::{
    deck_context, gmsh_version_from, prepare_job_dir, read_job_output, render_template as render,
    set_solver_env, write_job_file, Backend, BackendError, JobInput, JobOutput, STATUS_FILE,
    STEPS_FILE,
};
pub use super::{GEO_FILE, HEIGHTFIELD_FILE, HULL_PLANES_FILE};
use crate::fe::job::Kinematics;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The deck template (tera), `templates/dolfinx/indent.py`.
pub const DECK_TEMPLATE: &str = include_str!("../../../templates/dolfinx/indent.py");
/// Template name of the deck (key in [`Backend::templates`]).
pub const DECK_TEMPLATE_NAME: &str = "dolfinx/indent.py";
/// Rendered deck file name in the job folder.
pub const DECK_FILE: &str = "indent.py";
/// The finite-strain deck (total Lagrangian, Fe·Fp with Hencky strain).
pub const DECK_FINITE_TEMPLATE: &str = include_str!("../../../templates/dolfinx/indent_finite.py");
/// Name of the finite-strain deck template (job hash key).
pub const DECK_FINITE_TEMPLATE_NAME: &str = "dolfinx/indent_finite.py";
/// The finite-strain deck's return map in C (not rendered: the deck
/// compiles it with cffi at start-up), `templates/dolfinx/finite_return.c`.
pub const RETURN_MAP_C: &str = include_str!("../../../templates/dolfinx/finite_return.c");
/// Name of [`RETURN_MAP_C`] (job hash key).
pub const RETURN_MAP_C_NAME: &str = "dolfinx/finite_return.c";
/// File name of [`RETURN_MAP_C`] in a finite-strain job folder.
pub const RETURN_MAP_C_FILE: &str = "finite_return.c";
/// Mesh written by gmsh.
pub const MSH_FILE: &str = "block.msh";
/// Mesh converted for dolfinx (its HDF5 companion is [`XDMF_H5_FILE`]).
pub const XDMF_FILE: &str = "block.xdmf";
/// HDF5 data of [`XDMF_FILE`].
pub const XDMF_H5_FILE: &str = "block.h5";

/// Debian packages that provide what this backend runs.
pub const INSTALL_HINT: &str = "apt-get install -y --no-install-recommends gmsh python3-dolfinx python3-meshio python3-h5py python3-dev libopenblas0-pthread";

/// The dolfinx backend and where its programs live.
#[derive(Debug, Clone)]
pub struct Dolfinx {
    /// The Python that has dolfinx (Debian's `/usr/bin/python3`; the pyenv
    /// Python first on PATH has no dolfinx).
    pub python_program: String,
    /// The gmsh executable.
    pub gmsh_program: String,
    /// Folder of the OpenBLAS build put first on `LD_LIBRARY_PATH` (the
    /// reference BLAS makes MUMPS 2–5× slower); `None` leaves the default.
    pub openblas_dir: Option<PathBuf>,
}

impl Default for Dolfinx {
    fn default() -> Self {
        Dolfinx {
            python_program: "/usr/bin/python3".into(),
            gmsh_program: "gmsh".into(),
            openblas_dir: super::default_openblas_dir(),
        }
    }
}

impl Dolfinx {
    /// Renders the deck of `job` (text of `indent.py`).
    pub fn render_deck(&self, job: &JobInput) -> Result<String, BackendError> {
        let ctx = deck_context(job);
        match job.control.kinematics {
            Kinematics::Small => render(DECK_TEMPLATE_NAME, DECK_TEMPLATE, &ctx),
            Kinematics::Finite => render(DECK_FINITE_TEMPLATE_NAME, DECK_FINITE_TEMPLATE, &ctx),
        }
    }

    /// Renders the block geometry of `job` exactly as the FreeFEM backend
    /// does (the same mesh for both backends).
    pub fn render_geo(&self, job: &JobInput) -> Result<String, BackendError> {
        FreeFem {
            gmsh_program: self.gmsh_program.clone(),
            ..FreeFem::default()
        }
        .render_geo(job)
    }

    fn solver_env(&self, cmd: &mut Command) {
        set_solver_env(cmd, self.openblas_dir.as_deref());
    }

    fn run_probe(&self, mut cmd: Command) -> Result<std::process::Output, BackendError> {
        let program = cmd.get_program().to_string_lossy().into_owned();
        cmd.output().map_err(|e| BackendError::MissingProgram {
            program,
            install: INSTALL_HINT.into(),
            source: e,
        })
    }

    /// Runs gmsh on `block.geo` in `dir` (a failure names the log tail).
    fn mesh_block(&self, dir: &Path) -> Result<(), BackendError> {
        let mut cmd = Command::new(&self.gmsh_program);
        cmd.args(["-3", "-format", "msh22", GEO_FILE, "-o", MSH_FILE])
            .current_dir(dir);
        let line = format!("{cmd:?}");
        let out = self.run_probe(cmd)?;
        let log = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        let log_path = dir.join("gmsh.log");
        std::fs::write(&log_path, &log)
            .map_err(|e| BackendError::io("cannot write", &log_path, e))?;
        if !out.status.success() || !dir.join(MSH_FILE).exists() {
            let tail: Vec<&str> = log.lines().rev().take(10).collect();
            let tail: Vec<&str> = tail.into_iter().rev().collect();
            return Err(BackendError::ProgramFailed {
                program: line,
                reason: format!(
                    "{} (log {}):\n{}",
                    out.status,
                    log_path.display(),
                    tail.join("\n")
                ),
            });
        }
        Ok(())
    }

    /// Converts `block.msh` → `block.xdmf` and checks the mesh against the
    /// block the job asked for (bounding box and volume in mm).
    #[cfg(feature = "meshio")]
    fn convert_mesh(&self, job: &JobInput, dir: &Path) -> Result<(), BackendError> {
        let msh = dir.join(MSH_FILE);
        let info = crate::fe::meshio::msh_to_xdmf(&msh, &dir.join(XDMF_FILE)).map_err(|e| {
            BackendError::ProgramFailed {
                program: format!("meshio (pyo3) {} -> {XDMF_FILE}", msh.display()),
                reason: e.to_string(),
            }
        })?;
        let l = job.mesh.half_width_m * 1e3;
        let t = job.mesh.depth_m * 1e3;
        let want_min = [-l, -l, -t];
        let want_max = [l, l, 0.0];
        let tol = 1e-6 * l.max(t);
        let box_ok = (0..3).all(|k| {
            (info.bbox_min[k] - want_min[k]).abs() <= tol
                && (info.bbox_max[k] - want_max[k]).abs() <= tol
        });
        let vol = 4.0 * l * l * t;
        if !box_ok || (info.volume - vol).abs() > 1e-6 * vol || info.min_tet_volume <= 0.0 {
            return Err(BackendError::ProgramFailed {
                program: format!("gmsh {GEO_FILE}"),
                reason: format!(
                    "{} is not the block [-{l}, {l}]² × [-{t}, 0] mm: bbox {:?}–{:?}, volume {} mm³ (want {vol}), smallest tet {} mm³",
                    msh.display(),
                    info.bbox_min,
                    info.bbox_max,
                    info.volume,
                    info.min_tet_volume
                ),
            });
        }
        Ok(())
    }

    #[cfg(not(feature = "meshio"))]
    fn convert_mesh(&self, _job: &JobInput, dir: &Path) -> Result<(), BackendError> {
        Err(BackendError::ProgramFailed {
            program: format!("meshio {}", dir.join(MSH_FILE).display()),
            reason: "tribo was built without the `meshio` cargo feature, which the dolfinx backend needs; rebuild with default features".into(),
        })
    }
}

impl Backend for Dolfinx {
    fn name(&self) -> &'static str {
        "dolfinx"
    }

    fn version(&self) -> Result<String, BackendError> {
        let mut py = Command::new(&self.python_program);
        py.args([
            "-c",
            "import dolfinx, meshio; print(dolfinx.__version__, meshio.__version__)",
        ]);
        self.solver_env(&mut py);
        let line = format!("{py:?}");
        let out = self.run_probe(py)?;
        let text = String::from_utf8_lossy(&out.stdout);
        let mut it = text.split_whitespace();
        let (dv, mv) = match (out.status.success(), it.next(), it.next()) {
            (true, Some(d), Some(m)) => (d.to_owned(), m.to_owned()),
            _ => {
                return Err(BackendError::ProgramFailed {
                    program: line,
                    reason: format!(
                        "{}: {}; install with: {INSTALL_HINT}",
                        out.status,
                        String::from_utf8_lossy(&out.stderr).trim()
                    ),
                })
            }
        };
        let mut g = Command::new(&self.gmsh_program);
        g.arg("--version");
        let gout = self.run_probe(g)?;
        let gv = gmsh_version_from(&self.gmsh_program, &gout)?;
        Ok(format!("dolfinx {dv}, meshio {mv}, gmsh {gv}"))
    }

    fn templates(&self) -> BTreeMap<String, String> {
        let mut t = FreeFem::default().templates();
        t.retain(|k, _| k.starts_with("gmsh/"));
        t.insert(DECK_TEMPLATE_NAME.to_string(), DECK_TEMPLATE.to_string());
        t
    }

    fn templates_for(&self, kinematics: Kinematics) -> BTreeMap<String, String> {
        let mut t = self.templates();
        if kinematics == Kinematics::Finite {
            t.insert(
                DECK_FINITE_TEMPLATE_NAME.to_string(),
                DECK_FINITE_TEMPLATE.to_string(),
            );
            t.insert(RETURN_MAP_C_NAME.to_string(), RETURN_MAP_C.to_string());
        }
        t
    }

    fn supports(&self, _kinematics: Kinematics) -> bool {
        true
    }

    /// Writes the geometry, height field and deck, then meshes the block
    /// with gmsh and converts the mesh with meshio (both here, in this
    /// order: the conversion needs the mesh). Returns the solver command.
    fn write_job(&self, job: &JobInput, dir: &Path) -> Result<Vec<Command>, BackendError> {
        if job.control.mesh_bands <= 1 {
            return self.write_single_job(job, dir);
        }
        super::validate_job(job)?;
        let mut commands = Vec::new();
        let mut h_fine_m = Vec::new();
        for k in 0..crate::fe::bands::MAX_BANDS.max(job.control.mesh_bands) {
            let sub = band_dir(dir, k);
            if k >= job.control.mesh_bands {
                if k > 0 && sub.exists() {
                    std::fs::remove_dir_all(&sub)
                        .map_err(|e| BackendError::io("cannot remove", &sub, e))?;
                }
                continue;
            }
            let band = crate::fe::bands::band_input(job, k);
            h_fine_m.push(band.mesh.h_fine_m);
            commands.extend(self.write_single_job(&band, &sub)?);
        }
        let list = serde_json::to_string_pretty(&h_fine_m).expect("floats serialise");
        write_job_file(dir, BANDS_FILE, &list)?;
        Ok(commands)
    }

    fn read_result(&self, dir: &Path) -> Result<JobOutput, BackendError> {
        let bands = dir.join(BANDS_FILE);
        if !bands.exists() {
            return read_job_output(dir);
        }
        let text = std::fs::read_to_string(&bands)
            .map_err(|e| BackendError::io("cannot read", &bands, e))?;
        let h_fine_m: Vec<f64> =
            serde_json::from_str(&text).map_err(|e| BackendError::BadOutput {
                path: bands.clone(),
                reason: format!("not a list of band element sizes: {e}"),
            })?;
        let mut outputs = Vec::with_capacity(h_fine_m.len());
        for k in 0..h_fine_m.len() {
            outputs.push(read_job_output(&band_dir(dir, k))?);
        }
        Ok(crate::fe::bands::join_bands(&h_fine_m, outputs))
    }
}

/// The folder of band `k` of a banded job in `dir`: band 0 in `dir` itself
/// (so that its progress shows), band k in `dir/band<k>`.
fn band_dir(dir: &Path, k: usize) -> std::path::PathBuf {
    if k == 0 {
        dir.to_path_buf()
    } else {
        dir.join(format!("band{k}"))
    }
}

/// The element sizes of a banded job's bands (JSON list, m), finest first.
pub const BANDS_FILE: &str = "bands.json";

impl Dolfinx {
    /// [`Backend::write_job`] of a single-mesh job.
    fn write_single_job(&self, job: &JobInput, dir: &Path) -> Result<Vec<Command>, BackendError> {
        prepare_job_dir(
            job,
            dir,
            &[STATUS_FILE, STEPS_FILE, MSH_FILE, XDMF_FILE, XDMF_H5_FILE],
        )?;
        write_job_file(dir, GEO_FILE, &self.render_geo(job)?)?;
        write_job_file(
            dir,
            HEIGHTFIELD_FILE,
            &heightfield_text_mm(&job.height_field),
        )?;
        write_job_file(dir, DECK_FILE, &self.render_deck(job)?)?;
        if job.control.kinematics == Kinematics::Finite {
            write_job_file(dir, RETURN_MAP_C_FILE, RETURN_MAP_C)?;
        }
        if let Some(hp) = &job.hull_planes {
            write_job_file(dir, HULL_PLANES_FILE, &super::hull_planes_text_mm(hp))?;
        }
        self.mesh_block(dir)?;
        self.convert_mesh(job, dir)?;

        let mut solve = Command::new(&self.python_program);
        solve.arg(DECK_FILE).current_dir(dir);
        self.solver_env(&mut solve);
        Ok(vec![solve])
    }
}

#[cfg(test)]
mod tests {
    use super::super::JobStatus;
    use super::*;
    use crate::fe::job::Material;

    fn job() -> JobInput {
        super::super::unit_test_job(Material::copper(), 2e-3, "unit \"quoted\"")
    }

    #[test]
    fn deck_carries_the_job_values_in_mm_and_mpa() {
        let deck = Dolfinx::default().render_deck(&job()).unwrap();
        assert!(deck.contains("E = 1.1e5 "), "E in MPa");
        assert!(deck.contains("LAW = 1 "));
        assert!(deck.contains("SIGMA0 = 3.14e2 "));
        assert!(deck.contains("DEPTH_MAX = 1e-1 "));
        assert!(deck.contains(&format!("H_FINE = {:e} ", 3e-5 * 1e3)));
        assert!(deck.contains("SPLIT_TOP = True "));
        assert!(deck.contains("CONTACT_HALF_WIDTH = 1e0 "));
        assert!(deck.contains("LABEL = \"unit _quoted_\""));
        assert!(
            !deck.contains("{{") && !deck.contains("{%"),
            "unrendered tag"
        );
    }

    #[test]
    fn contact_square_matches_the_rendered_geometry() {
        for half_width_m in [3e-3, 1.01e-3, 0.5e-3] {
            let mut j = job();
            j.mesh.half_width_m = half_width_m;
            let (c, split) = contact_square_mm(&j);
            let geo = Dolfinx::default().render_geo(&j).unwrap();
            let line = geo
                .lines()
                .find(|l| l.trim_start().starts_with("C = "))
                .expect("C line");
            let v: f64 = line
                .trim()
                .trim_start_matches("C = ")
                .trim_end_matches(';')
                .parse()
                .unwrap();
            assert!((v - c).abs() <= 1e-12 * c, "{line} vs {c}");
            assert_eq!(geo.contains("Plane Surface(7)"), split, "split top");
        }
    }

    #[test]
    fn missing_status_file_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let e = Dolfinx::default().read_result(dir.path()).unwrap_err();
        assert!(e.to_string().contains("did not finish"), "{e}");
    }

    #[test]
    fn missing_python_names_the_install_command() {
        let b = Dolfinx {
            python_program: "/nonexistent/python3".into(),
            ..Dolfinx::default()
        };
        let e = b.version().unwrap_err();
        assert!(e.to_string().contains("python3-dolfinx"), "{e}");
    }

    #[test]
    fn finite_kinematics_renders_the_finite_deck_and_hashes_it_small_does_not() {
        let mut j = job();
        let small = Dolfinx::default().render_deck(&j).unwrap();
        assert!(!small.contains("FINITE STRAIN"));
        j.control.kinematics = Kinematics::Finite;
        let fin = Dolfinx::default().render_deck(&j).unwrap();
        assert!(fin.contains("FINITE STRAIN") && fin.contains("\"kinematics\": \"finite\""));
        assert!(fin.contains("LAW = 1 ") && fin.contains("DEPTH_MAX = 1e-1 "));
        assert!(!fin.contains("{{") && !fin.contains("{%"), "unrendered tag");
        let d = Dolfinx::default();
        assert_eq!(d.templates_for(Kinematics::Small), d.templates());
        let tf = d.templates_for(Kinematics::Finite);
        assert!(tf.contains_key(DECK_FINITE_TEMPLATE_NAME) && tf.contains_key(RETURN_MAP_C_NAME));
        // small-strain controls serialise without the key: their job hashes are unchanged
        let c = serde_json::to_value(job().control).unwrap();
        assert!(c.get("kinematics").is_none());
        let cf = serde_json::to_value(j.control).unwrap();
        assert_eq!(cf["kinematics"], "finite");
    }

    /// Writes a band's status.json and steps.csv (d in mm, F in N).
    fn fake_band(dir: &Path, status: &str, reason: &str, rows: &[(f64, f64)]) {
        std::fs::create_dir_all(dir).unwrap();
        let st = serde_json::json!({"status": status, "reason": reason, "dofs": 100,
            "wall_s": 2.0, "cpu_s": 1.5});
        std::fs::write(dir.join(STATUS_FILE), st.to_string()).unwrap();
        let mut csv = String::from("step,d_mm,F_N,area_mm2,newton_its,cutbacks\n");
        for (i, (d, f)) in rows.iter().enumerate() {
            csv.push_str(&format!("{},{d},{f},0.01,2,0\n", i + 1));
        }
        std::fs::write(dir.join(STEPS_FILE), csv).unwrap();
    }

    #[test]
    fn a_banded_job_reads_as_its_joined_bands_and_a_failed_band_names_itself() {
        let dir = tempfile::tempdir().unwrap();
        let h = [1e-5, 3e-5];
        std::fs::write(
            dir.path().join(BANDS_FILE),
            serde_json::to_string(&h).unwrap(),
        )
        .unwrap();
        let fine: Vec<(f64, f64)> = (1..=60).map(|i| (i as f64 * 1e-3, i as f64)).collect();
        fake_band(dir.path(), "completed", "depth_limit", &fine);
        let coarse: Vec<(f64, f64)> = (1..=10)
            .map(|i| (i as f64 * 0.03, i as f64 * 30.0))
            .collect();
        fake_band(
            &dir.path().join("band1"),
            "completed",
            "force_target",
            &coarse,
        );
        let out = Dolfinx::default().read_result(dir.path()).unwrap();
        assert_eq!(
            out.status,
            JobStatus::Completed {
                reason: super::super::StopReason::ForceTarget
            }
        );
        assert!((out.solver_cpu_s - 3.0).abs() < 1e-12);
        let last = out.steps.last().unwrap();
        assert!((last.depth_m - 3e-4).abs() < 1e-15 && (last.force_n - 300.0).abs() < 1e-9);
        // band 0 alone below 1.5·h1 = 45 µm: its own steps
        let below = out.steps.iter().filter(|s| s.depth_m < 4.45e-5);
        assert!(below
            .enumerate()
            .all(|(i, s)| (s.force_n - (i + 1) as f64).abs() < 1e-9));
        fake_band(
            &dir.path().join("band1"),
            "failed",
            "stalled at d = 0.2 mm",
            &coarse[..3],
        );
        let out = Dolfinx::default().read_result(dir.path()).unwrap();
        match out.status {
            JobStatus::Failed { reason } => {
                assert!(
                    reason.contains("band 1 of 2") && reason.contains("stalled"),
                    "{reason}"
                )
            }
            s => panic!("{s:?}"),
        }
    }

    #[test]
    fn hull_planes_and_bands_are_finite_strain_inputs_and_refused_otherwise() {
        let dir = tempfile::tempdir().unwrap();
        let mut j = job();
        j.hull_planes = Some(crate::fe::job::HullPlanes {
            planes: vec![[0.5, -0.25, 0.0], [-0.5, 0.0, 1e-6]],
            smoothing_m: 1e-7,
        });
        let e = Dolfinx::default().write_job(&j, dir.path()).unwrap_err();
        assert!(e.to_string().contains("finite-strain"), "{e}");
        j.control.kinematics = Kinematics::Finite;
        let deck = Dolfinx::default().render_deck(&j).unwrap();
        assert!(deck.contains("HULL_PLANES = True "));
        let text = super::super::hull_planes_text_mm(j.hull_planes.as_ref().unwrap());
        assert_eq!(
            text,
            "2 9.999999999999999e-5\n5e-1 -2.5e-1 0e0\n-5e-1 0e0 1e-3\n"
        );
        j.hull_planes.as_mut().unwrap().smoothing_m = 0.0;
        let e = Dolfinx::default().write_job(&j, dir.path()).unwrap_err();
        assert!(e.to_string().contains("smoothing"), "{e}");
        let mut k = job();
        k.control.mesh_bands = 3;
        let e = Dolfinx::default().write_job(&k, dir.path()).unwrap_err();
        assert!(e.to_string().contains("control.mesh_bands = 3"), "{e}");
        assert!(!dir.path().join(DECK_FILE).exists() && !dir.path().join(BANDS_FILE).exists());
        let plain = Dolfinx::default().render_deck(&job()).unwrap();
        assert!(
            !plain.contains("HULL_PLANES"),
            "the small-strain deck has no hull planes"
        );
    }

    #[test]
    fn templates_hold_the_deck_and_the_shared_geometry() {
        let t = Dolfinx::default().templates();
        assert!(t.contains_key(DECK_TEMPLATE_NAME));
        assert!(t.contains_key("gmsh/block.geo"));
        assert_eq!(t.len(), 2);
    }
}
