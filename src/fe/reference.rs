//! Small-strain reference for a rigid sphere on a block (docs/model.md §1.2): a
//! 2-D axisymmetric FreeFEM deck (`templates/reference/axisym.edp`, mesh
//! `templates/reference/axisym.geo`) with the same J2 return maps as the
//! 3-D decks, an exact sphere gap, a mesh graded self-similarly along the
//! top line the contact edge sweeps over, and a caller-owned list of depths
//! (the load-step ladder). A rigid sphere on a flat is exactly
//! axisymmetric, so this converges in minutes where the 3-D decks need
//! hours; it is the truth the 3-D accuracy levels are measured against.
//!
//! The approach of a rigid sphere is its indentation depth: Δz1 + Δz2 at a
//! force F is the depth at which the curve reaches F
//! ([`depth_at_force_mm`]).

use crate::fe::backend::{default_openblas_dir, set_solver_env};
use crate::fe::job::Material;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The axisymmetric FreeFEM deck, embedded so the binary works anywhere.
pub const AXISYM_DECK: &str = include_str!("../../templates/reference/axisym.edp");
/// The gmsh geometry of the axisymmetric block (parameters by `-setnumber`).
pub const AXISYM_GEO: &str = include_str!("../../templates/reference/axisym.geo");

/// An error of a reference run; each names the file or program concerned.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    /// A file of the run folder could not be written or read.
    #[error("{action} {path}: {source}")]
    Io {
        /// What was attempted.
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// gmsh or FreeFem++ could not be started or exited with an error.
    #[error("`{program}` failed in {dir}: {reason}; is it installed (apt-get install gmsh freefem++ libfreefem++)?")]
    Program {
        /// The program.
        program: String,
        /// The run folder.
        dir: PathBuf,
        /// Exit status or start error, with the end of its output.
        reason: String,
    },
    /// The deck's step file is malformed or reports a failed step.
    #[error("reference run in {dir}: {reason}")]
    BadOutput {
        /// The run folder.
        dir: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// An input is out of range.
    #[error("reference run: {0}")]
    BadInput(String),
}

/// Mesh of the axisymmetric block, mm: element size `hc + k·r + g·dist`
/// (dist from the top segment `0 ≤ r ≤ rc`), capped at `hmax`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AxisymMesh {
    /// Block radius, mm.
    pub radius_mm: f64,
    /// Block height, mm (base fixed).
    pub height_mm: f64,
    /// Radius of the finely meshed top segment, mm.
    pub rc_mm: f64,
    /// Element size at the axis on the top line, mm.
    pub hc_mm: f64,
    /// Growth of the size along the top line (elements per contact radius ≈ 1/k).
    pub k: f64,
    /// Growth of the size with the distance from the top segment.
    pub g: f64,
    /// Largest element size, mm.
    pub hmax_mm: f64,
}

impl AxisymMesh {
    /// Mesh level `level` of the reference ladder (0 coarsest): the sizes
    /// `hc`, `k`, `g` shrink by √2 per level from (4 µm, 0.04, 0.3), block
    /// 10 × 10 mm, fine segment to `rc_mm`.
    pub fn level(level: u32, rc_mm: f64) -> Self {
        let s = std::f64::consts::SQRT_2.powi(-(level as i32));
        AxisymMesh {
            radius_mm: 10.0,
            height_mm: 10.0,
            rc_mm,
            hc_mm: 0.004 * s,
            k: 0.04 * s,
            g: 0.3 * s,
            hmax_mm: 1.0,
        }
    }
}

/// The rigid axisymmetric indenter of a reference run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum AxisymIndenter {
    /// Sphere of radius `radius_mm`: H(r) = R − √(R² − r²).
    Sphere {
        /// Radius, mm.
        radius_mm: f64,
    },
    /// Sharp cone H(r) = slope·r, tip on the axis (half-angle atan(1/slope)).
    Cone {
        /// Rise per unit radius (dimensionless, > 0).
        slope: f64,
    },
}

/// One reference run: material, indenter, mesh and depths.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisymRun {
    /// Block material (elastic, perfectly plastic or Johnson–Cook).
    pub material: Material,
    /// The rigid indenter.
    pub indenter: AxisymIndenter,
    /// Mesh.
    pub mesh: AxisymMesh,
    /// Increasing depths, mm: one load step each (halved on failure).
    pub depths_mm: Vec<f64>,
    /// Penalty stiffness in units of E/hc.
    pub penalty_factor: f64,
    /// Relative residual tolerance of Newton.
    pub newton_rtol: f64,
}

/// Converged steps of a reference run.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AxisymCurve {
    /// (d mm, F N) per converged step.
    pub curve: Vec<(f64, f64)>,
    /// Contact area per step, mm².
    pub area_mm2: Vec<f64>,
    /// Displacement DOFs.
    pub dofs: usize,
    /// Total Newton iterations.
    pub newton_its: usize,
    /// CPU seconds of the solver process (FreeFEM's clock).
    pub cpu_s: f64,
}

/// `n` depths, mm, geometric from `d0_mm` to `d1_mm` (constant relative
/// increment, so the small-force end gets as many steps per decade as the
/// large one).
pub fn geometric_depths_mm(d0_mm: f64, d1_mm: f64, n: usize) -> Vec<f64> {
    let n = n.max(2);
    let q = (d1_mm / d0_mm).ln() / (n - 1) as f64;
    (0..n).map(|i| d0_mm * (q * i as f64).exp()).collect()
}

/// Depths, mm, from `d0_mm` to `d1_mm` with increments
/// `min(8/n · d, 2·d1/n)`: geometric (relative increment 8/n) at the
/// small-force end, equal increments 2·d1/n beyond d1/4, about 1.4·n
/// steps. The return map's load-path error is first order in the absolute
/// increment, so geometric steps alone leave the large-depth end
/// under-resolved (F at 0.2 mm on copper: −6 % with 40 geometric steps
/// from 20 nm against the extrapolated value).
pub fn graded_depths_mm(d0_mm: f64, d1_mm: f64, n: usize) -> Vec<f64> {
    let n = n.max(2) as f64;
    let (q, dmax) = (8.0 / n, 2.0 * d1_mm / n);
    let mut d = vec![d0_mm];
    let mut x = d0_mm;
    while x < d1_mm * (1.0 - 1e-12) {
        x = (x + (q * x).min(dmax)).min(d1_mm);
        d.push(x);
    }
    d
}

/// (law, σ0 or A, B, n) of the deck's `-law -sig0 -jcB -jcN` options.
fn law_args(m: &Material) -> (i32, f64, f64, f64) {
    match *m {
        Material::Elastic { .. } => (0, 1e30, 0.0, 0.4),
        Material::PerfectPlastic { sigma0_pa, .. } => (1, sigma0_pa * 1e-6, 0.0, 0.4),
        Material::JohnsonCook { a_pa, b_pa, n, .. } => (2, a_pa * 1e-6, b_pa * 1e-6, n),
    }
}

fn io(action: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> ReferenceError {
    let path = path.to_owned();
    move |source| ReferenceError::Io {
        action,
        path,
        source,
    }
}

fn run_program(mut cmd: Command, program: &str, dir: &Path) -> Result<(), ReferenceError> {
    let out = cmd.output().map_err(|e| ReferenceError::Program {
        program: program.into(),
        dir: dir.into(),
        reason: e.to_string(),
    })?;
    if !out.status.success() {
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        let tail: String = text.lines().rev().take(6).collect::<Vec<_>>().join(" | ");
        return Err(ReferenceError::Program {
            program: program.into(),
            dir: dir.into(),
            reason: format!("{} ({tail})", out.status),
        });
    }
    Ok(())
}

/// Runs `run` in the folder `dir` (created): gmsh meshes the block, then
/// FreeFem++ (under `nice -n 5`, one BLAS thread, OpenBLAS if installed)
/// solves the depths in order. Every converged step is returned; a step
/// that fails after ten halvings is [`ReferenceError::BadOutput`].
pub fn run_axisym(run: &AxisymRun, dir: &Path) -> Result<AxisymCurve, ReferenceError> {
    let m = &run.mesh;
    if run.depths_mm.is_empty() || run.depths_mm.windows(2).any(|w| w[1] <= w[0]) {
        return Err(ReferenceError::BadInput(
            "depths must be a non-empty increasing list".into(),
        ));
    }
    // the deck's -R and -cone arguments (-cone 0: the sphere)
    let (r_arg_mm, cone_slope) = match run.indenter {
        AxisymIndenter::Sphere { radius_mm } => (radius_mm, 0.0),
        AxisymIndenter::Cone { slope } if slope > 0.0 && slope.is_finite() => (1.0, slope),
        AxisymIndenter::Cone { slope } => {
            return Err(ReferenceError::BadInput(format!(
                "cone slope {slope} must be positive and finite"
            )))
        }
    };
    if (cone_slope == 0.0 && m.rc_mm >= r_arg_mm) || m.rc_mm >= m.radius_mm {
        return Err(ReferenceError::BadInput(format!(
            "fine segment rc = {} mm must be inside the indenter ({:?}) and the block (radius {} mm)",
            m.rc_mm, run.indenter, m.radius_mm
        )));
    }
    std::fs::create_dir_all(dir).map_err(io("cannot create", dir))?;
    let geo = dir.join("axisym.geo");
    std::fs::write(&geo, AXISYM_GEO).map_err(io("cannot write", &geo))?;
    let deck = dir.join("axisym.edp");
    std::fs::write(&deck, AXISYM_DECK).map_err(io("cannot write", &deck))?;
    let depths = dir.join("depths.txt");
    let mut text = format!("{}\n", run.depths_mm.len());
    for d in &run.depths_mm {
        text.push_str(&format!("{d:.12e}\n"));
    }
    std::fs::write(&depths, text).map_err(io("cannot write", &depths))?;

    let mut g = Command::new("gmsh");
    g.current_dir(dir)
        .args(["-2", "axisym.geo", "-format", "msh22", "-o", "axisym.msh"]);
    for (name, v) in [
        ("Lr", m.radius_mm),
        ("T", m.height_mm),
        ("rc", m.rc_mm),
        ("hc", m.hc_mm),
        ("k", m.k),
        ("g", m.g),
        ("hmax", m.hmax_mm),
    ] {
        g.args(["-setnumber", name, &format!("{v:.9e}")]);
    }
    run_program(g, "gmsh", dir)?;

    let (law, sig0, jcb, jcn) = law_args(&run.material);
    let mut ff = Command::new("nice");
    ff.current_dir(dir)
        .args([
            "-n",
            "5",
            "FreeFem++",
            "-nw",
            "-v",
            "0",
            "-ns",
            "axisym.edp",
        ])
        .env("FF_LOADPATH", "/usr/lib/freefem++");
    for (name, v) in [
        ("-R", r_arg_mm),
        ("-cone", cone_slope),
        ("-E", run.material.e_pa() * 1e-6),
        ("-nu", run.material.nu()),
        ("-sig0", sig0),
        ("-jcB", jcb),
        ("-jcN", jcn),
        ("-hc", m.hc_mm),
        ("-penf", run.penalty_factor),
        ("-rtol", run.newton_rtol),
    ] {
        ff.args([name, &format!("{v:.12e}")]);
    }
    ff.args(["-law", &law.to_string()]);
    ff.args([
        "-mesh",
        "axisym.msh",
        "-depths",
        "depths.txt",
        "-out",
        "steps.csv",
    ]);
    set_solver_env(&mut ff, default_openblas_dir().as_deref());
    run_program(ff, "FreeFem++", dir)?;
    let steps = dir.join("steps.csv");
    let text = std::fs::read_to_string(&steps).map_err(io("cannot read", &steps))?;
    parse_steps(&text).map_err(|reason| ReferenceError::BadOutput {
        dir: dir.into(),
        reason,
    })
}

/// Parses the deck's step file: a `# dofs N ...` line, a header, one line
/// per step `step,d_mm,F_N,area_mm2,newton_its,cutbacks,cpu_s`, then
/// `#done` (or `#failed at d = ...`).
pub fn parse_steps(text: &str) -> Result<AxisymCurve, String> {
    let mut out = AxisymCurve {
        curve: Vec::new(),
        area_mm2: Vec::new(),
        dofs: 0,
        newton_its: 0,
        cpu_s: 0.0,
    };
    let mut done = false;
    for line in text.lines() {
        let line = line.trim();
        if let Some(rest) = line.strip_prefix("# dofs ") {
            out.dofs = rest
                .split_whitespace()
                .next()
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| format!("bad dofs line {line:?}"))?;
        } else if line == "#done" {
            done = true;
        } else if line.starts_with("#failed") {
            return Err(format!("a load step did not converge ({line})"));
        } else if line.starts_with("step") || line.is_empty() {
        } else {
            let v: Vec<f64> = line
                .split(',')
                .map(|s| s.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|e| format!("bad step line {line:?}: {e}"))?;
            if v.len() != 7 {
                return Err(format!("step line {line:?} has {} fields, not 7", v.len()));
            }
            out.curve.push((v[1], v[2]));
            out.area_mm2.push(v[3]);
            out.newton_its += v[4] as usize;
            out.cpu_s = v[6];
        }
    }
    if !done {
        return Err("the solver stopped before the last depth (no #done line)".into());
    }
    Ok(out)
}

/// F at depth `d` (same units as the curve) by linear interpolation of
/// ln F over ln d between the bracketing steps with F > 0; `None` outside
/// the curve.
pub fn force_at_depth(curve: &[(f64, f64)], d: f64) -> Option<f64> {
    let pts: Vec<(f64, f64)> = curve
        .iter()
        .copied()
        .filter(|p| p.0 > 0.0 && p.1 > 0.0)
        .collect();
    let i = pts.windows(2).position(|w| w[0].0 <= d && d <= w[1].0)?;
    let ((d0, f0), (d1, f1)) = (pts[i], pts[i + 1]);
    let t = (d / d0).ln() / (d1 / d0).ln();
    Some((f0.ln() + t * (f1 / f0).ln()).exp())
}

/// Depth (same units as the curve) at which the curve reaches force `f`,
/// by linear interpolation of ln d over ln F; `None` outside the curve.
/// For a rigid sphere this is the approach Δz1 + Δz2 at `f`.
pub fn depth_at_force_mm(curve: &[(f64, f64)], f: f64) -> Option<f64> {
    let pts: Vec<(f64, f64)> = curve
        .iter()
        .copied()
        .filter(|p| p.0 > 0.0 && p.1 > 0.0)
        .collect();
    let i = pts.windows(2).position(|w| w[0].1 <= f && f <= w[1].1)?;
    let ((d0, f0), (d1, f1)) = (pts[i], pts[i + 1]);
    let t = (f / f0).ln() / (f1 / f0).ln();
    Some((d0.ln() + t * (d1 / d0).ln()).exp())
}

/// F at depth `d` from a curve whose raw values jump when a ring of nodes
/// enters contact (the 3-D decks): least-squares quadratic of ln F over
/// ln d through the points with F > 0 and d within a factor 2 of `d`
/// (linear with two points); `None` with fewer than two such points or
/// outside the curve.
pub fn local_fit_force_at_depth(curve: &[(f64, f64)], d: f64) -> Option<f64> {
    let inside = curve.iter().any(|p| p.0 <= d) && curve.iter().any(|p| p.0 >= d);
    let pts: Vec<(f64, f64)> = curve
        .iter()
        .copied()
        .filter(|p| p.0 > 0.0 && p.1 > 0.0 && p.0 >= 0.5 * d && p.0 <= 2.0 * d)
        .collect();
    if !inside || pts.len() < 2 {
        return None;
    }
    let n = 3.min(pts.len());
    let mut a = nalgebra::DMatrix::<f64>::zeros(pts.len(), n);
    for (i, p) in pts.iter().enumerate() {
        let t = (p.0 / d).ln();
        for j in 0..n {
            a[(i, j)] = t.powi(j as i32);
        }
    }
    let b = nalgebra::DVector::from_iterator(pts.len(), pts.iter().map(|p| p.1.ln()));
    let c = a.svd(true, true).solve(&b, 1e-14).ok()?;
    Some(c[0].exp())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_is_exact_for_power_laws_both_ways() {
        let c: Vec<(f64, f64)> = geometric_depths_mm(1e-3, 0.2, 12)
            .into_iter()
            .map(|d| (d, 3.0 * d.powf(1.5)))
            .collect();
        let f = force_at_depth(&c, 0.05).unwrap();
        assert!((f / (3.0 * 0.05f64.powf(1.5)) - 1.0).abs() < 1e-12);
        let d = depth_at_force_mm(&c, f).unwrap();
        assert!((d / 0.05 - 1.0).abs() < 1e-12);
        assert!(force_at_depth(&c, 0.3).is_none());
        assert!(depth_at_force_mm(&c, 1e-9).is_none());
        let g = local_fit_force_at_depth(&c, 0.05).unwrap();
        assert!((g / (3.0 * 0.05f64.powf(1.5)) - 1.0).abs() < 1e-9, "{g}");
        assert!(local_fit_force_at_depth(&c, 0.3).is_none());
    }

    #[test]
    fn step_file_parses_and_rejects_failures() {
        let ok = "# dofs 10 vertices 3 triangles 1\nstep,d_mm,F_N,area_mm2,newton_its,cutbacks,cpu_s\n1,0.1,2,0.3,4,0,1.5\n#done\n";
        let c = parse_steps(ok).unwrap();
        assert_eq!(c.dofs, 10);
        assert_eq!(c.curve, vec![(0.1, 2.0)]);
        assert_eq!(c.newton_its, 4);
        assert!(parse_steps(&ok.replace("#done", "#failed at d = 0.2 mm")).is_err());
        assert!(parse_steps(&ok.replace("#done\n", "")).is_err());
    }

    #[test]
    fn graded_depths_end_at_the_limit_with_bounded_increments() {
        let d = graded_depths_mm(2e-5, 0.2, 40);
        assert_eq!(*d.last().unwrap(), 0.2);
        assert!(d
            .windows(2)
            .all(|w| w[1] > w[0] && w[1] - w[0] <= 0.01 + 1e-15));
        assert!(d.windows(2).all(|w| w[1] / w[0] <= 1.2 + 1e-12));
        assert!((40..80).contains(&d.len()), "{}", d.len());
    }

    #[test]
    fn geometric_depths_have_constant_ratio() {
        let d = geometric_depths_mm(1e-4, 0.1, 4);
        assert_eq!(d.len(), 4);
        assert!((d[3] - 0.1).abs() < 1e-15 && (d[1] / d[0] - 10.0).abs() < 1e-9);
    }
}
