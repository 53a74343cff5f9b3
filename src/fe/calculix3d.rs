//! A 3-D CalculiX reference for one job of the FE pipeline: the block that
//! the job's `block.geo` describes, meshed by gmsh with quadratic
//! tetrahedra (C3D10), pressed by the particle's exact lower surface in
//! the job's frame (its down-facing hull triangles as a rigid layer of C3D6
//! wedges, every node driven; the decks see the P1 interpolant of the
//! sampled height field instead), so that a non-axisymmetric case (a
//! vertex, an edge) can be checked against code not written here, in small
//! or finite strain (NLGEOM). The deck is `templates/calculix/indent_3d.inp`;
//! the mesh include is written here. Units mm–N–MPa inside the deck.

use crate::fe::backend::dolfinx::Dolfinx;
use crate::fe::backend::JobInput;
use crate::fe::calculix::{
    ccx_command, ccx_version, deck_context, depth_at_time_mm, depth_schedule, read_total_forces,
    run_logged, CalculixError, CcxKinematics, CcxRun, DeckCommon, RAMP_START_MM,
};
use crate::fe::job::HeightField;
use crate::particle::posed_frame;
use crate::particle::Particle;
use nalgebra::Vector3;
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
    /// The contact surface of the block is its top within |x|, |y| ≤ this,
    /// mm (the footprint at the final depth with a margin).
    pub indenter_half_width_mm: f64,
}

impl Indent3dModel {
    /// Settings for `job` pushed to `depth_max_mm`: K = 10·E/h_fine,
    /// increments ≤ 5 % of the depth, the contact surface over 1.5× the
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

/// Result of one 3-D run (`cpu_s` includes gmsh's meshing).
pub type Ccx3dRun = CcxRun<Indent3dModel, Mesh3dStats>;

/// The rigid indenter of a 3-D run: the particle's lower surface in the
/// job's frame (lowest point at the origin, z the height above it), mm.
#[derive(Debug, Clone)]
pub struct RigidIndenter {
    /// Vertices, mm.
    pub vertices_mm: Vec<[f64; 3]>,
    /// Triangles, counter-clockwise seen from above.
    pub triangles: Vec<[usize; 3]>,
}

/// The down-facing triangles of `p` pressed along −`r_body`, in the frame
/// of the job's height field ([`posed_frame`]).
pub fn posed_lower_surface(p: &Particle, r_body: &Vector3<f64>) -> RigidIndenter {
    let f = posed_frame(p, r_body);
    let pos: Vec<[f64; 3]> = f
        .rotated
        .iter()
        .map(|v| {
            let q = v.coords - f.shift;
            [q.x * 1e3, q.y * 1e3, q.z * 1e3]
        })
        .collect();
    let mut index = vec![usize::MAX; pos.len()];
    let mut out = RigidIndenter {
        vertices_mm: Vec::new(),
        triangles: Vec::new(),
    };
    for t in &p.triangles {
        let [a, b, c] = t.map(|i| i as usize);
        let (pa, pb, pc) = (pos[a], pos[b], pos[c]);
        let nz = (pb[0] - pa[0]) * (pc[1] - pa[1]) - (pb[1] - pa[1]) * (pc[0] - pa[0]);
        if nz >= 0.0 {
            continue; // the outward normal does not point down
        }
        // reversed: counter-clockwise from above
        let tri = [a, c, b].map(|i| {
            if index[i] == usize::MAX {
                index[i] = out.vertices_mm.len();
                out.vertices_mm.push(pos[i]);
            }
            index[i]
        });
        out.triangles.push(tri);
    }
    out
}

/// The indenter the decks see: the P1 interpolant of the job's height
/// field (cells split along the (0,0)–(1,1) diagonal) over |x|, |y| ≤
/// `half_mm`, as triangles. An error when that square reaches where the
/// field misses the particle.
pub fn height_field_surface(
    hf: &HeightField,
    half_mm: f64,
) -> Result<RigidIndenter, CalculixError> {
    let i_of = |v_mm: f64, x0: f64, d: f64| ((v_mm * 1e-3 - x0) / d).round() as i64;
    let (i0, i1) = (
        i_of(-half_mm, hf.x0_m, hf.dx_m).max(0) as usize,
        i_of(half_mm, hf.x0_m, hf.dx_m).min(hf.nx as i64 - 1) as usize,
    );
    let (j0, j1) = (
        i_of(-half_mm, hf.y0_m, hf.dy_m).max(0) as usize,
        i_of(half_mm, hf.y0_m, hf.dy_m).min(hf.ny as i64 - 1) as usize,
    );
    if i1 < i0 + 2 || j1 < j0 + 2 {
        return Err(CalculixError::Invalid(format!(
            "the indenter square of half-width {half_mm} mm covers fewer than 2 grid cells"
        )));
    }
    let ni = i1 - i0 + 1;
    let mut out = RigidIndenter {
        vertices_mm: Vec::with_capacity(ni * (j1 - j0 + 1)),
        triangles: Vec::new(),
    };
    for j in j0..=j1 {
        for i in i0..=i1 {
            let h = hf.height_m[j * hf.nx + i];
            if h >= HeightField::MISS_M {
                return Err(CalculixError::Invalid(format!(
                    "the indenter square of half-width {half_mm} mm reaches where the height field misses the particle"
                )));
            }
            out.vertices_mm.push([
                (hf.x0_m + i as f64 * hf.dx_m) * 1e3,
                (hf.y0_m + j as f64 * hf.dy_m) * 1e3,
                h * 1e3,
            ]);
        }
    }
    let id = |i: usize, j: usize| (j - j0) * ni + (i - i0);
    for j in j0..j1 {
        for i in i0..i1 {
            out.triangles
                .push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            out.triangles
                .push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    Ok(out)
}

/// Nodes (id → x, y, z) of a mesh.
type NodeMap = BTreeMap<usize, [f64; 3]>;

/// Nodes (id → x, y, z) and C3D10 elements (id, 10 node ids) of a gmsh
/// `.inp` file (other element types are skipped).
fn read_gmsh_inp(path: &Path) -> Result<(NodeMap, Vec<[usize; 11]>), CalculixError> {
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
        let v: Vec<&str> = t
            .split(',')
            .map(str::trim)
            .filter(|x| !x.is_empty())
            .collect();
        match block {
            Block::Node if v.len() >= 4 => {
                let id = v[0]
                    .parse()
                    .map_err(|_| bad(format!("bad node line `{t}`")))?;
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
/// faces within |x|, |y| ≤ `half_mm` as `SBLOCKTOP`) and the indenter
/// (a wedge `EINDENTER` on every triangle, extruded upwards, `NINDENTER`,
/// lower faces `SINDENTER`).
fn mesh_3d_text(
    nodes: &NodeMap,
    tets: &[[usize; 11]],
    indenter: &RigidIndenter,
    half_mm: f64,
) -> Result<(String, Mesh3dStats), CalculixError> {
    let (z_lo, z_hi) = nodes
        .values()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
            (a.0.min(p[2]), a.1.max(p[2]))
        });
    let tol = 1e-9 * (z_hi - z_lo).max(1.0);
    let join = |v: &[usize]| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut s = String::new();
    let _ = writeln!(s, "*NODE, NSET=NBLOCK");
    for (id, p) in nodes {
        let _ = writeln!(s, "{id}, {:.12e}, {:.12e}, {:.12e}", p[0], p[1], p[2]);
    }
    // indenter nodes: every vertex (the surface) and a copy above it
    let base = nodes.keys().max().copied().unwrap_or(0);
    let node_id = |v: usize, top: bool| base + 1 + 2 * v + usize::from(top);
    let thickness_mm = 0.1 * (z_hi - z_lo);
    let _ = writeln!(s, "*NODE, NSET=NINDENTER");
    for (v, p) in indenter.vertices_mm.iter().enumerate() {
        for top in [false, true] {
            let z = p[2] + if top { thickness_mm } else { 0.0 };
            let _ = writeln!(
                s,
                "{}, {:.12e}, {:.12e}, {z:.12e}",
                node_id(v, top),
                p[0],
                p[1]
            );
        }
    }
    let _ = writeln!(s, "*ELEMENT, TYPE=C3D10, ELSET=EBLOCK");
    let mut top_faces = Vec::new();
    for e in tets {
        let _ = writeln!(s, "{}", join(e));
        let on_top: Vec<bool> = e[1..5]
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
    if top_faces.is_empty() {
        return Err(CalculixError::Invalid(format!(
            "no block face lies within |x|, |y| <= {half_mm} mm of the first contact point"
        )));
    }
    let first_wedge = tets.iter().map(|e| e[0]).max().unwrap_or(0) + 1;
    let _ = writeln!(s, "*ELEMENT, TYPE=C3D6, ELSET=EINDENTER");
    for (w, t) in indenter.triangles.iter().enumerate() {
        let b = t.map(|v| node_id(v, false));
        let u = t.map(|v| node_id(v, true));
        let _ = writeln!(
            s,
            "{}, {}",
            first_wedge + w,
            join(&[b[0], b[1], b[2], u[0], u[1], u[2]])
        );
    }
    let base_nodes: Vec<usize> = nodes
        .iter()
        .filter(|(_, p)| (p[2] - z_lo).abs() < tol)
        .map(|(id, _)| *id)
        .collect();
    let _ = writeln!(s, "*NSET, NSET=NBASE");
    for chunk in base_nodes.chunks(12) {
        let _ = writeln!(s, "{}", join(chunk));
    }
    let _ = writeln!(s, "*SURFACE, NAME=SBLOCKTOP, TYPE=ELEMENT");
    for (e, f) in &top_faces {
        let _ = writeln!(s, "{e}, S{f}");
    }
    let _ = writeln!(s, "*SURFACE, NAME=SINDENTER, TYPE=ELEMENT");
    for w in 0..indenter.triangles.len() {
        let _ = writeln!(s, "{}, S1", first_wedge + w);
    }
    Ok((
        s,
        Mesh3dStats {
            block_nodes: nodes.len(),
            block_elements: tets.len(),
            contact_faces: top_faces.len(),
            indenter_elements: indenter.triangles.len(),
        },
    ))
}

/// Meshes the block of `job` (gmsh, second order), writes the mesh and the
/// deck into `dir` and returns the ccx command, the mesh sizes and gmsh's
/// CPU seconds.
pub fn write_job_3d(
    job: &JobInput,
    indenter: &RigidIndenter,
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
    gmsh.args([
        "-3",
        "-order",
        "2",
        "-format",
        "inp",
        "block.geo",
        "-o",
        "block.inp",
    ])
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
    let (mesh, stats) = mesh_3d_text(&nodes, &tets, indenter, m.indenter_half_width_mm)?;
    let mp = dir.join("mesh.inp");
    crate::util::atomic_write(&mp, mesh.as_bytes()).map_err(io(&mp))?;
    let mut ctx = deck_context(&DeckCommon {
        label: &m.label,
        kinematics: m.kinematics,
        material: &job.material,
        penalty_factor: m.penalty_factor,
        contact_h_mm: job.mesh.h_fine_m * 1e3,
        depth_max_mm: m.depth_max_mm,
        max_increment_per_depth: Some(m.max_increment_per_depth),
        first_increment_mm: 0.2 * RAMP_START_MM,
    });
    ctx.insert("indenter_half_width_mm", &m.indenter_half_width_mm);
    let deck = tera::Tera::one_off(DECK_3D_TEMPLATE, &ctx, false)
        .map_err(|e| CalculixError::Template(format!("{e:?}")))?;
    let dp = dir.join(DECK_3D_FILE);
    crate::util::atomic_write(&dp, deck.as_bytes()).map_err(io(&dp))?;
    let _ = std::fs::remove_file(dir.join("indent.dat"));
    Ok((ccx_command(dir, DECK_3D_FILE), stats, g.cpu_s))
}

/// Writes, runs (blocking) and reads one 3-D model of `job` pressed by
/// `indenter` ([`posed_lower_surface`] of the job's particle and orientation).
pub fn run_3d_blocking(
    job: &JobInput,
    indenter: &RigidIndenter,
    m: &Indent3dModel,
    dir: &Path,
) -> Result<Ccx3dRun, CalculixError> {
    let version = ccx_version()?;
    let (cmd, mesh, gmsh_cpu_s) = write_job_3d(job, indenter, m, dir)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lower_surface_is_counter_clockwise_from_above_and_touches_at_the_origin() {
        let p = Particle::builtin_example();
        let r = Vector3::new(0.3, -0.5, 0.8).normalize();
        let ind = posed_lower_surface(&p, &r);
        assert!(!ind.triangles.is_empty() && ind.triangles.len() < p.triangles.len());
        let z_min = ind
            .vertices_mm
            .iter()
            .map(|v| v[2])
            .fold(f64::INFINITY, f64::min);
        assert!(z_min.abs() < 1e-9, "{z_min}");
        let lowest = ind
            .vertices_mm
            .iter()
            .find(|v| v[2] < 1e-9)
            .expect("a vertex at the first contact point");
        assert!(lowest[0].hypot(lowest[1]) < 1e-9, "{lowest:?}");
        for t in &ind.triangles {
            let [a, b, c] = t.map(|i| ind.vertices_mm[i]);
            let area2 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
            assert!(area2 > 0.0, "{t:?}");
        }
        // the projected lower surface covers the particle's shadow once:
        // its area equals the projected area of the upper surface
        let up = posed_lower_surface(&p, &(-r));
        let area = |s: &RigidIndenter| -> f64 {
            s.triangles
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|i| s.vertices_mm[i]);
                    0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
                })
                .sum()
        };
        assert!((area(&ind) - area(&up)).abs() < 1e-9 * area(&ind));
    }

    #[test]
    fn mesh_has_the_top_face_as_contact_surface_and_one_wedge_per_triangle() {
        // one C3D10: corners (0,0,0), (1,0,0), (0,1,0), (0,0,-1), mid-sides after
        let c = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, -1.0],
        ];
        let mid = |a: usize, b: usize| [0, 1, 2].map(|k| 0.5 * (c[a][k] + c[b][k]));
        let pts = [
            c[0],
            c[1],
            c[2],
            c[3],
            mid(0, 1),
            mid(1, 2),
            mid(2, 0),
            mid(0, 3),
            mid(1, 3),
            mid(2, 3),
        ];
        let nodes: NodeMap = pts.iter().enumerate().map(|(i, p)| (i + 1, *p)).collect();
        let tets = [[7, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10]];
        let ind = RigidIndenter {
            vertices_mm: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.5], [0.0, 1.0, 0.5]],
            triangles: vec![[0, 1, 2]],
        };
        let (t, st) = mesh_3d_text(&nodes, &tets, &ind, 2.0).unwrap();
        assert_eq!(
            (st.contact_faces, st.indenter_elements, st.block_nodes),
            (1, 1, 10)
        );
        let sect = |name: &str| {
            t.split(name)
                .nth(1)
                .unwrap()
                .split('*')
                .next()
                .unwrap()
                .trim()
                .to_string()
        };
        assert_eq!(sect("*SURFACE, NAME=SBLOCKTOP, TYPE=ELEMENT"), "7, S1");
        assert_eq!(sect("*SURFACE, NAME=SINDENTER, TYPE=ELEMENT"), "8, S1");
        assert_eq!(sect("*NSET, NSET=NBASE"), "4");
        // wedge: bottom nodes 11, 13, 15, their copies 12, 14, 16 above
        assert_eq!(
            sect("*ELEMENT, TYPE=C3D6, ELSET=EINDENTER"),
            "8, 11, 13, 15, 12, 14, 16"
        );
        // a square that holds no top face is refused
        let off = RigidIndenter { ..ind };
        let e = mesh_3d_text(&nodes, &tets, &off, 0.1).unwrap_err();
        assert!(e.to_string().contains("no block face"), "{e}");
    }

    #[test]
    fn tet_faces_follow_the_ccx_numbering() {
        // S1 = 1-2-3 lacks corner 4, S2 = 1-4-2 lacks 3, S3 = 2-4-3 lacks 1, S4 = 3-4-1 lacks 2
        assert_eq!([0, 1, 2, 3].map(tet_face_without), [3, 4, 2, 1]);
    }
}
