//! A 3-D CalculiX reference for one job of the FE pipeline: the block that
//! the job's `block.geo` describes, meshed by gmsh with quadratic
//! tetrahedra (C3D10), and the job's own height field as a rigid indenter
//! (a layer of C3D6 wedges on the grid's triangles, every node driven), so
//! that a non-axisymmetric case (a vertex, an edge) can be checked against
//! code not written here, in small or finite strain (NLGEOM). The deck is
//! `templates/calculix/indent_3d.inp`; the mesh include is written here.
//! Units mm–N–MPa inside the deck.

use crate::fe::backend::dolfinx::Dolfinx;
use crate::fe::backend::JobInput;
use crate::fe::calculix::{
    ccx_command, ccx_version, depth_at_time_mm, depth_schedule, plastic_table, read_total_forces,
    run_logged, time_at_depth, CalculixError, CcxKinematics,
};
use crate::fe::job::HeightField;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

/// Template of the 3-D CalculiX deck.
pub const DECK_3D_TEMPLATE: &str = include_str!("../../templates/calculix/indent_3d.inp");
/// Name of the rendered 3-D deck.
pub const DECK_3D_FILE: &str = "indent.inp";

/// Settings of a 3-D run (the block, material and indenter come from the job).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Indent3dModel {
    /// Run label (printed in the deck).
    pub label: String,
    /// Kinematics.
    pub kinematics: CcxKinematics,
    /// Final depth, mm.
    pub depth_max_mm: f64,
    /// Penalty slope K = penalty_factor·E/h_fine (h_fine of the job's mesh).
    pub penalty_factor: f64,
    /// Cap on each depth increment relative to the depth reached (beyond 1 µm).
    pub max_increment_per_depth: f64,
    /// The indenter covers |x|, |y| ≤ this, mm (the footprint at the final
    /// depth with a margin).
    pub indenter_half_width_mm: f64,
}

impl Indent3dModel {
    /// Settings for `job` pushed to `depth_max_mm`: K = 10·E/h_fine,
    /// increments ≤ 5 % of the depth, the indenter over 1.5× the
    /// footprint's half-extent at that depth (at least 3 grid cells).
    pub fn for_job(job: &JobInput, kinematics: CcxKinematics, depth_max_mm: f64) -> Self {
        let hf = &job.height_field;
        let reach_m = crate::fe::prepare::footprint_half_extent_m(hf, depth_max_mm * 1e-3);
        Indent3dModel {
            label: format!("{} ccx-3d {kinematics:?}", job.label),
            kinematics,
            depth_max_mm,
            penalty_factor: 10.0,
            max_increment_per_depth: 0.05,
            indenter_half_width_mm: (1.5 * reach_m).max(3.0 * hf.dx_m) * 1e3,
        }
    }
}

/// Sizes of the written 3-D mesh.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Mesh3dStats {
    /// Block nodes.
    pub block_nodes: usize,
    /// C3D10 elements of the block.
    pub block_elements: usize,
    /// Block element faces in the contact surface.
    pub contact_faces: usize,
    /// C3D6 wedges of the indenter.
    pub indenter_elements: usize,
}

/// Result of one 3-D run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Ccx3dRun {
    /// The settings.
    pub model: Indent3dModel,
    /// Mesh sizes.
    pub mesh: Mesh3dStats,
    /// (depth mm, force N) at every increment.
    pub curve: Vec<(f64, f64)>,
    /// True when the final depth was reached.
    pub completed: bool,
    /// Increments ccx took (converged and cut).
    pub increments: usize,
    /// CPU seconds of gmsh and ccx.
    pub cpu_s: f64,
    /// Wall seconds of ccx.
    pub wall_s: f64,
    /// ccx version line.
    pub ccx_version: String,
}

/// Nodes (id → x, y, z) and C3D10 elements (id, 10 node ids) of a gmsh
/// `.inp` file (other element types are skipped).
fn read_gmsh_inp(path: &Path) -> Result<(BTreeMap<usize, [f64; 3]>, Vec<[usize; 11]>), CalculixError> {
    let text = std::fs::read_to_string(path).map_err(|source| CalculixError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |msg: String| CalculixError::Parse {
        path: path.to_path_buf(),
        msg,
    };
    let (mut nodes, mut tets) = (BTreeMap::new(), Vec::new());
    #[derive(PartialEq)]
    enum Block {
        Node,
        Tet,
        Other,
    }
    let mut block = Block::Other;
    for l in text.lines() {
        let t = l.trim();
        if t.starts_with('*') {
            let u = t.to_ascii_uppercase();
            block = if u.starts_with("*NODE") {
                Block::Node
            } else if u.starts_with("*ELEMENT") && u.contains("C3D10") {
                Block::Tet
            } else {
                Block::Other
            };
            continue;
        }
        if t.is_empty() || block == Block::Other {
            continue;
        }
        let v: Vec<&str> = t.split(',').map(str::trim).filter(|x| !x.is_empty()).collect();
        match block {
            Block::Node if v.len() >= 4 => {
                let id = v[0].parse().map_err(|_| bad(format!("bad node line `{t}`")))?;
                let mut x = [0.0; 3];
                for k in 0..3 {
                    x[k] = v[k + 1]
                        .parse()
                        .map_err(|_| bad(format!("bad node line `{t}`")))?;
                }
                nodes.insert(id, x);
            }
            Block::Tet if v.len() == 11 => {
                let mut e = [0usize; 11];
                for k in 0..11 {
                    e[k] = v[k]
                        .parse()
                        .map_err(|_| bad(format!("bad element line `{t}`")))?;
                }
                tets.push(e);
            }
            _ => return Err(bad(format!("unexpected line `{t}`"))),
        }
    }
    if tets.is_empty() {
        return Err(bad("no C3D10 elements (was gmsh run with -order 2?)".into()));
    }
    Ok((nodes, tets))
}

/// The C3D10 face (ccx S1…S4) made of the three corners other than corner
/// `missing` (0-based): S1 = 1-2-3, S2 = 1-4-2, S3 = 2-4-3, S4 = 3-4-1.
fn tet_face_without(missing: usize) -> u8 {
    match missing {
        3 => 1,
        2 => 2,
        0 => 3,
        _ => 4,
    }
}

/// Writes `mesh.inp`: the block (nodes, C3D10 `EBLOCK`, `NBASE`, the top
/// faces within the indenter's square as `SBLOCKTOP`) and the indenter
/// (wedges `EINDENTER` on the height grid, `NINDENTER`, lower faces
/// `SINDENTER`).
fn mesh_3d_text(
    nodes: &BTreeMap<usize, [f64; 3]>,
    tets: &[[usize; 11]],
    hf: &HeightField,
    half_mm: f64,
) -> Result<(String, Mesh3dStats), CalculixError> {
    let (z_lo, z_hi) = nodes.values().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
        (a.0.min(p[2]), a.1.max(p[2]))
    });
    let tol = 1e-9 * (z_hi - z_lo).max(1.0);
    let mut s = String::new();
    let _ = writeln!(s, "*NODE, NSET=NBLOCK");
    for (id, p) in nodes {
        let _ = writeln!(s, "{id}, {:.12e}, {:.12e}, {:.12e}", p[0], p[1], p[2]);
    }
    // indenter nodes: grid points inside the square, bottom (the surface) and top
    let mm = 1e3;
    let ix_of = |x_mm: f64| ((x_mm / mm - hf.x0_m) / hf.dx_m).round() as i64;
    let iy_of = |y_mm: f64| ((y_mm / mm - hf.y0_m) / hf.dy_m).round() as i64;
    let (i0, i1) = (ix_of(-half_mm).max(0), ix_of(half_mm).min(hf.nx as i64 - 1));
    let (j0, j1) = (iy_of(-half_mm).max(0), iy_of(half_mm).min(hf.ny as i64 - 1));
    if i1 - i0 < 2 || j1 - j0 < 2 {
        return Err(CalculixError::Invalid(format!(
            "indenter half-width {half_mm} mm covers fewer than 2 grid cells"
        )));
    }
    let base = nodes.keys().max().copied().unwrap_or(0);
    let (ni, nj) = ((i1 - i0 + 1) as usize, (j1 - j0 + 1) as usize);
    let thickness_mm = 10.0 * hf.dx_m * mm;
    let node_id = |i: usize, j: usize, top: bool| base + 1 + (j * ni + i) * 2 + usize::from(top);
    let _ = writeln!(s, "*NODE, NSET=NINDENTER");
    for j in 0..nj {
        for i in 0..ni {
            let (gx, gy) = (i0 as usize + i, j0 as usize + j);
            let h = hf.height_m[gy * hf.nx + gx];
            if h >= HeightField::MISS_M {
                return Err(CalculixError::Invalid(format!(
                    "the indenter square (half-width {half_mm} mm) reaches where the height field misses the particle"
                )));
            }
            let x = (hf.x0_m + gx as f64 * hf.dx_m) * mm;
            let y = (hf.y0_m + gy as f64 * hf.dy_m) * mm;
            let z = h * mm;
            let _ = writeln!(s, "{}, {x:.12e}, {y:.12e}, {z:.12e}", node_id(i, j, false));
            let _ = writeln!(
                s,
                "{}, {x:.12e}, {y:.12e}, {:.12e}",
                node_id(i, j, true),
                z + thickness_mm
            );
        }
    }
    let _ = writeln!(s, "*ELEMENT, TYPE=C3D10, ELSET=EBLOCK");
    let mut top_faces = Vec::new();
    let mut base_nodes = Vec::new();
    for e in tets {
        let _ = writeln!(
            s,
            "{}",
            e.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(", ")
        );
        let corners = [e[1], e[2], e[3], e[4]];
        let on_top: Vec<bool> = corners
            .iter()
            .map(|n| {
                let p = nodes[n];
                (p[2] - z_hi).abs() < tol && p[0].abs() <= half_mm && p[1].abs() <= half_mm
            })
            .collect();
        if on_top.iter().filter(|&&t| t).count() == 3 {
            let missing = on_top.iter().position(|&t| !t).unwrap_or(3);
            top_faces.push((e[0], tet_face_without(missing)));
        }
    }
    for (id, p) in nodes {
        if (p[2] - z_lo).abs() < tol {
            base_nodes.push(*id);
        }
    }
    let mut wedge = tets.iter().map(|e| e[0]).max().unwrap_or(0) + 1;
    let first_wedge = wedge;
    let _ = writeln!(s, "*ELEMENT, TYPE=C3D6, ELSET=EINDENTER");
    for j in 0..nj - 1 {
        for i in 0..ni - 1 {
            // the cell's two triangles, counter-clockwise from above:
            // (0,0),(1,0),(1,1) and (0,0),(1,1),(0,1)
            for tri in [[(0, 0), (1, 0), (1, 1)], [(0, 0), (1, 1), (0, 1)]] {
                let b: Vec<usize> = tri.iter().map(|&(a, c)| node_id(i + a, j + c, false)).collect();
                let t: Vec<usize> = tri.iter().map(|&(a, c)| node_id(i + a, j + c, true)).collect();
                let _ = writeln!(s, "{wedge}, {}, {}, {}, {}, {}, {}", b[0], b[1], b[2], t[0], t[1], t[2]);
                wedge += 1;
            }
        }
    }
    let _ = writeln!(s, "*NSET, NSET=NBASE");
    for chunk in base_nodes.chunks(12) {
        let _ = writeln!(
            s,
            "{}",
            chunk.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(", ")
        );
    }
    let _ = writeln!(s, "*SURFACE, NAME=SBLOCKTOP, TYPE=ELEMENT");
    for (e, f) in &top_faces {
        let _ = writeln!(s, "{e}, S{f}");
    }
    let _ = writeln!(s, "*SURFACE, NAME=SINDENTER, TYPE=ELEMENT");
    for w in first_wedge..wedge {
        let _ = writeln!(s, "{w}, S1");
    }
    if top_faces.is_empty() {
        return Err(CalculixError::Invalid(
            "no block face lies under the indenter square".into(),
        ));
    }
    Ok((
        s,
        Mesh3dStats {
            block_nodes: nodes.len(),
            block_elements: tets.len(),
            contact_faces: top_faces.len(),
            indenter_elements: wedge - first_wedge,
        },
    ))
}

/// Meshes the block of `job` (gmsh, second order), writes the mesh and the
/// deck into `dir` and returns the ccx command, the mesh sizes and gmsh's
/// CPU seconds.
pub fn write_job_3d(
    job: &JobInput,
    m: &Indent3dModel,
    dir: &Path,
) -> Result<(Command, Mesh3dStats, f64), CalculixError> {
    let io = |path: &Path| {
        let p = path.to_path_buf();
        move |source| CalculixError::Io { path: p, source }
    };
    if !(m.penalty_factor > 0.0 && m.depth_max_mm > 0.0 && m.indenter_half_width_mm > 0.0) {
        return Err(CalculixError::Invalid(format!(
            "penalty_factor, depth_max_mm and indenter_half_width_mm must be positive (got {}, {}, {})",
            m.penalty_factor, m.depth_max_mm, m.indenter_half_width_mm
        )));
    }
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let geo = Dolfinx::default()
        .render_geo(job)
        .map_err(|e| CalculixError::Template(e.to_string()))?;
    let gp = dir.join("block.geo");
    crate::util::atomic_write(&gp, geo.as_bytes()).map_err(io(&gp))?;
    let mut gmsh = Command::new("gmsh");
    gmsh.args(["-3", "-order", "2", "-format", "inp", "block.geo", "-o", "block.inp"])
        .current_dir(dir);
    let g = run_logged(gmsh, dir)?;
    let _ = std::fs::rename(dir.join("ccx.log"), dir.join("gmsh.log"));
    if !g.success {
        return Err(CalculixError::Invalid(format!(
            "gmsh failed on {} (see {})",
            gp.display(),
            dir.join("gmsh.log").display()
        )));
    }
    let (nodes, tets) = read_gmsh_inp(&dir.join("block.inp"))?;
    let (mesh, stats) = mesh_3d_text(&nodes, &tets, &job.height_field, m.indenter_half_width_mm)?;
    let mp = dir.join("mesh.inp");
    crate::util::atomic_write(&mp, mesh.as_bytes()).map_err(io(&mp))?;
    let material = &job.material;
    let e_mpa = material.e_pa() * 1e-6;
    let h_fine_mm = job.mesh.h_fine_m * 1e3;
    let (amplitude, dt_max) = depth_schedule(m.depth_max_mm, Some(m.max_increment_per_depth));
    let mut ctx = tera::Context::new();
    ctx.insert("label", &m.label);
    ctx.insert("kinematics", &format!("{:?}", m.kinematics).to_lowercase());
    ctx.insert("nlgeom", &(m.kinematics == CcxKinematics::Finite));
    ctx.insert("indenter_half_width_mm", &m.indenter_half_width_mm);
    ctx.insert("penalty_factor", &m.penalty_factor);
    ctx.insert("depth_max_mm", &m.depth_max_mm);
    ctx.insert("e_mpa", &e_mpa);
    ctx.insert("nu", &material.nu());
    let table = plastic_table(material);
    ctx.insert("plastic", &!table.is_empty());
    let rows: Vec<(String, String)> = table
        .iter()
        .map(|(s, e)| (format!("{s:.8e}"), format!("{e:.8e}")))
        .collect();
    ctx.insert("plastic_table", &rows);
    ctx.insert(
        "penalty_mpa_per_mm",
        &format!("{:.6e}", m.penalty_factor * e_mpa / h_fine_mm),
    );
    ctx.insert("c0_mm", &format!("{:.6e}", 0.1 * h_fine_mm));
    let amp: Vec<(String, String)> = amplitude
        .iter()
        .map(|(t, a)| (format!("{t:.10e}"), format!("{a:.10e}")))
        .collect();
    ctx.insert("amplitude", &amp);
    ctx.insert("max_increments", &5000);
    ctx.insert("dt_min", &"1e-7");
    ctx.insert("dt_max", &format!("{dt_max:.6e}"));
    let dt0 = time_at_depth(&amplitude, m.depth_max_mm, 0.2 * super::calculix::RAMP_START_MM)
        .min(dt_max);
    ctx.insert("dt0", &format!("{dt0:.6e}"));
    let deck = tera::Tera::one_off(DECK_3D_TEMPLATE, &ctx, false)
        .map_err(|e| CalculixError::Template(format!("{e:?}")))?;
    let dp = dir.join(DECK_3D_FILE);
    crate::util::atomic_write(&dp, deck.as_bytes()).map_err(io(&dp))?;
    let _ = std::fs::remove_file(dir.join("indent.dat"));
    Ok((ccx_command(dir, DECK_3D_FILE), stats, g.cpu_s))
}

/// Writes, runs (blocking) and reads one 3-D model of `job`.
pub fn run_3d_blocking(
    job: &JobInput,
    m: &Indent3dModel,
    dir: &Path,
) -> Result<Ccx3dRun, CalculixError> {
    let version = ccx_version()?;
    let (cmd, mesh, gmsh_cpu_s) = write_job_3d(job, m, dir)?;
    let done = run_logged(cmd, dir)?;
    let (pts, _) = depth_schedule(m.depth_max_mm, Some(m.max_increment_per_depth));
    let curve: Vec<(f64, f64)> = read_total_forces(&dir.join("indent.dat"), "NINDENTER")?
        .into_iter()
        .map(|(t, f)| (depth_at_time_mm(&pts, m.depth_max_mm, t), -f[2]))
        .collect();
    let completed = done.success
        && curve
            .last()
            .is_some_and(|p| p.0 >= m.depth_max_mm * (1.0 - 1e-6));
    Ok(Ccx3dRun {
        model: m.clone(),
        mesh,
        curve,
        completed,
        increments: done.increments,
        cpu_s: done.cpu_s + gmsh_cpu_s,
        wall_s: done.wall_s,
        ccx_version: version,
    })
}
