//! FreeFEM 4.11 backend (docs/model.md §1.2, §4): gmsh meshes the block from
//! `templates/gmsh/block.geo`, FreeFEM solves the elastoplastic penalty
//! contact problem with `templates/freefem/indent.edp`. Both templates are
//! embedded with `include_str!`, so the binary works outside the repository.
//!
//! Job folder after [`Backend::write_job`]:
//! ```text
//! block.geo        gmsh geometry (mm)
//! heightfield.txt  indenter height field (mm), format in templates/README.md
//! indent.edp       FreeFEM deck (mm–N–MPa)
//! ```
//! and after the commands ran: `block.msh`, `steps.csv`, `status.json`.

use super::{
    contact_cover, contact_square_mm, deck_context, deck_num as num, gmsh_version_from,
    prepare_job_dir, read_job_output, render_template as render, set_solver_env, write_job_file,
    Backend, BackendError, JobInput, JobOutput, STATUS_FILE, STEPS_FILE,
};
pub use super::{GEO_FILE, HEIGHTFIELD_FILE};
use crate::fe::job::HeightField;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The deck template (tera), `templates/freefem/indent.edp`.
pub const DECK_TEMPLATE: &str = include_str!("../../../templates/freefem/indent.edp");
/// The block geometry template (tera), `templates/gmsh/block.geo`.
pub const GEO_TEMPLATE: &str = include_str!("../../../templates/gmsh/block.geo");
/// Template name of the deck (key in [`Backend::templates`]).
pub const DECK_TEMPLATE_NAME: &str = "freefem/indent.edp";
/// Template name of the geometry (key in [`Backend::templates`]).
pub const GEO_TEMPLATE_NAME: &str = "gmsh/block.geo";

/// Rendered deck file name in the job folder.
pub const DECK_FILE: &str = "indent.edp";
/// Mesh written by gmsh (format 2.2, read by `gmshload3`).
pub const MESH_FILE: &str = "block.msh";

/// Debian packages that provide the programs this backend runs.
pub const INSTALL_HINT: &str =
    "apt-get install -y --no-install-recommends gmsh freefem++ libfreefem++ libopenblas0-pthread";

/// The FreeFEM backend and where its programs live.
#[derive(Debug, Clone)]
pub struct FreeFem {
    /// The FreeFEM executable (`FreeFem++`; the MPI build aborts here).
    pub freefem_program: String,
    /// The gmsh executable.
    pub gmsh_program: String,
    /// `FF_LOADPATH` for the deck's `load` lines (the shipped .pref points
    /// to a missing folder).
    pub ff_loadpath: PathBuf,
    /// Folder of the OpenBLAS build put first on `LD_LIBRARY_PATH` (the
    /// reference BLAS makes MUMPS 2–5× slower); `None` leaves the default.
    pub openblas_dir: Option<PathBuf>,
}

impl Default for FreeFem {
    fn default() -> Self {
        FreeFem {
            freefem_program: "FreeFem++".into(),
            gmsh_program: "gmsh".into(),
            ff_loadpath: PathBuf::from("/usr/lib/freefem++"),
            openblas_dir: super::default_openblas_dir(),
        }
    }
}

/// The height field as the deck reads it: a line `nx ny x0 y0 dx dy` (mm)
/// followed by the `nx·ny` heights (mm), one a line, row-major with x
/// fastest. Misses ([`HeightField::MISS_M`]) become 1000 mm.
pub fn heightfield_text_mm(hf: &HeightField) -> String {
    let mut s = String::with_capacity(16 * hf.height_m.len() + 64);
    s.push_str(&format!(
        "{} {} {} {} {} {}\n",
        hf.nx,
        hf.ny,
        num(hf.x0_m * 1e3),
        num(hf.y0_m * 1e3),
        num(hf.dx_m * 1e3),
        num(hf.dy_m * 1e3)
    ));
    for &h in &hf.height_m {
        let h_mm = if h >= HeightField::MISS_M {
            1000.0
        } else {
            h * 1e3
        };
        s.push_str(&num(h_mm));
        s.push('\n');
    }
    s
}

impl FreeFem {
    /// Renders the geometry of `job` (text of `block.geo`).
    pub fn render_geo(&self, job: &JobInput) -> Result<String, BackendError> {
        let m = &job.mesh;
        let l_mm = m.half_width_m * 1e3;
        let (c_mm, _) = contact_square_mm(job);
        let h0 = m.h_fine_m * 1e3;
        let hmax = m.h_max_m * 1e3;
        // a ramp length for grading 0 (uniform h0) that Threshold accepts
        let ramp = if m.grading > 0.0 {
            ((hmax - h0) / m.grading).max(1e-9)
        } else {
            1e9
        };
        let cover = contact_cover(job);
        let hc = cover.h_cover_m * 1e3;
        let cover_points: Vec<[String; 2]> = cover
            .points_m
            .iter()
            .map(|p| [num(p[0] * 1e3), num(p[1] * 1e3)])
            .collect();
        let ctx = serde_json::json!({
            "label": job.label,
            "half_width_mm": num(l_mm),
            "depth_mm": num(m.depth_m * 1e3),
            "contact_half_width_mm": num(c_mm),
            "split_top": c_mm < 0.98 * l_mm,
            "h_fine_mm": num(h0),
            "grading": num(m.grading),
            "h_max_mm": num(hmax),
            "ramp_mm": num(ramp),
            "cover_points": cover_points,
            "h_cover_mm": num(hc),
            "cover_ramp_mm": num(if m.grading > 0.0 {
                ((hmax - hc) / m.grading).max(1e-9)
            } else {
                1e9
            }),
        });
        render(GEO_TEMPLATE_NAME, GEO_TEMPLATE, &ctx)
    }

    /// Renders the deck of `job` (text of `indent.edp`).
    pub fn render_deck(&self, job: &JobInput) -> Result<String, BackendError> {
        render(DECK_TEMPLATE_NAME, DECK_TEMPLATE, &deck_context(job))
    }

    fn probe(&self, program: &str, args: &[&str]) -> Result<std::process::Output, BackendError> {
        let mut cmd = Command::new(program);
        cmd.args(args);
        self.solver_env(&mut cmd);
        cmd.output().map_err(|e| BackendError::MissingProgram {
            program: program.into(),
            install: INSTALL_HINT.into(),
            source: e,
        })
    }

    fn solver_env(&self, cmd: &mut Command) {
        cmd.env("FF_LOADPATH", &self.ff_loadpath);
        set_solver_env(cmd, self.openblas_dir.as_deref());
    }
}

impl Backend for FreeFem {
    fn name(&self) -> &'static str {
        "freefem"
    }

    fn version(&self) -> Result<String, BackendError> {
        let dir = tempfile::tempdir()
            .map_err(|e| BackendError::io("cannot create a temp folder", "/tmp", e))?;
        let script = dir.path().join("version.edp");
        std::fs::write(&script, "cout << \"FFVERSION=\" << version << endl;\n")
            .map_err(|e| BackendError::io("cannot write", &script, e))?;
        let script_s = script.to_string_lossy().into_owned();
        let out = self.probe(&self.freefem_program, &["-nw", "-v", "0", "-ns", &script_s])?;
        let text = String::from_utf8_lossy(&out.stdout);
        let ff = text
            .lines()
            .find_map(|l| l.trim().strip_prefix("FFVERSION="))
            .map(str::to_owned)
            .ok_or_else(|| BackendError::ProgramFailed {
                program: format!("{} -nw -v 0 -ns {script_s}", self.freefem_program),
                reason: format!(
                    "no version line in its output ({}): {}",
                    out.status,
                    String::from_utf8_lossy(&out.stderr)
                ),
            })?;
        let g = self.probe(&self.gmsh_program, &["--version"])?;
        let gv = gmsh_version_from(&self.gmsh_program, &g)?;
        Ok(format!("FreeFem++ {ff} (banner), gmsh {gv}"))
    }

    fn templates(&self) -> BTreeMap<String, String> {
        BTreeMap::from([
            (DECK_TEMPLATE_NAME.to_string(), DECK_TEMPLATE.to_string()),
            (GEO_TEMPLATE_NAME.to_string(), GEO_TEMPLATE.to_string()),
        ])
    }

    fn write_job(&self, job: &JobInput, dir: &Path) -> Result<Vec<Command>, BackendError> {
        if !job.control.kinematics.is_small() {
            return Err(BackendError::InvalidJob {
                label: job.label.clone(),
                reason: "the FreeFEM deck is small strain only: use `--solver dolfinx` for \
                         `--kinematics finite` (or `kinematics = \"small\"`)"
                    .into(),
            });
        }
        prepare_job_dir(job, dir, &[STATUS_FILE, STEPS_FILE, MESH_FILE])?;
        write_job_file(dir, GEO_FILE, &self.render_geo(job)?)?;
        write_job_file(
            dir,
            HEIGHTFIELD_FILE,
            &heightfield_text_mm(&job.height_field),
        )?;
        write_job_file(dir, DECK_FILE, &self.render_deck(job)?)?;

        let mut mesh = Command::new(&self.gmsh_program);
        mesh.args(["-3", "-format", "msh22", GEO_FILE, "-o", MESH_FILE])
            .current_dir(dir);
        let mut solve = Command::new(&self.freefem_program);
        solve
            .args(["-nw", "-v", "0", "-ns", DECK_FILE])
            .current_dir(dir);
        self.solver_env(&mut solve);
        Ok(vec![mesh, solve])
    }

    fn read_result(&self, dir: &Path) -> Result<JobOutput, BackendError> {
        read_job_output(dir)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fe::job::Material;

    fn job() -> JobInput {
        super::super::unit_test_job(Material::steel_16mncr5(), 3e-3, "unit")
    }

    #[test]
    fn finite_strain_is_refused_with_a_clear_error_and_nothing_written() {
        let mut j = job();
        j.control.kinematics = crate::fe::job::Kinematics::Finite;
        let dir = tempfile::tempdir().unwrap();
        let sub = dir.path().join("job");
        let e = FreeFem::default()
            .write_job(&j, &sub)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("small strain only") && e.contains("dolfinx"),
            "{e}"
        );
        assert!(!sub.exists());
        assert!(!FreeFem::default().supports(crate::fe::job::Kinematics::Finite));
    }

    #[test]
    fn deck_and_geometry_carry_the_job_values_in_mm_and_mpa() {
        let ff = FreeFem::default();
        let deck = ff.render_deck(&job()).unwrap();
        assert!(deck.contains("real Emod = 2.1e5;"), "E in MPa");
        assert!(deck.contains("int law = 2;"));
        assert!(deck.contains("real sig0 = 5.88e2;"));
        assert!(deck.contains("real jcB = 6.8e2;"));
        assert!(deck.contains("real dmax = 1e-1;"));
        assert!(!deck.contains("{{"), "unrendered placeholder");
        let geo = ff.render_geo(&job()).unwrap();
        assert!(geo.contains("L = 3e0;"));
        assert!(geo.contains("C = 1e0;"), "contact square covers the field");
        assert!(geo.contains("Plane Surface(7)"), "top is split");
    }

    #[test]
    fn heightfield_file_is_in_mm_with_misses_far_away() {
        let t = heightfield_text_mm(&job().height_field);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines[0], "3 2 -1e0 -1e0 1e0 2e0");
        assert_eq!(lines.len(), 1 + 6);
        assert_eq!(lines[1], "1e-1");
        assert_eq!(lines[5], "1e3");
    }

    #[test]
    fn invalid_jobs_are_refused_before_writing() {
        let dir = tempfile::tempdir().unwrap();
        let mut j = job();
        j.height_field.x0_m = 1e-4; // origin outside the field
        let e = FreeFem::default().write_job(&j, dir.path()).unwrap_err();
        assert!(matches!(e, BackendError::InvalidJob { .. }), "{e}");
        assert!(!dir.path().join(DECK_FILE).exists());
    }

    #[test]
    fn missing_status_file_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let e = FreeFem::default().read_result(dir.path()).unwrap_err();
        assert!(e.to_string().contains("did not finish"), "{e}");
    }

    #[test]
    fn missing_solver_names_the_install_command() {
        let ff = FreeFem {
            freefem_program: "/nonexistent/FreeFem++".into(),
            ..FreeFem::default()
        };
        let e = ff.version().unwrap_err();
        assert!(e.to_string().contains("apt-get install"), "{e}");
    }
}
