//! An independent reference for the indentation decks: the rigid sphere on
//! an elastic–plastic block (docs/model.md §1.2) solved by CalculiX (`ccx` 2.20,
//! Debian `calculix-ccx`) on an axisymmetric CAX8 mesh, with or without
//! NLGEOM (finite or small strain). Not a backend: nothing in the pipeline
//! needs CalculiX; the example `calculix_reference` and the tests use it to
//! check the dolfinx and FreeFEM decks against code not written here.
//!
//! The deck is `templates/calculix/sphere_axi.inp` (Tera) plus a `mesh.inp`
//! written here: a structured quadratic mesh graded from the first contact
//! point, element size `h0 + g·s` up to the zone edge, geometric growth
//! beyond, and the sphere as a thin layer of elements whose nodes are all
//! driven (a rigid master surface). Units mm–N–MPa inside the deck.

use crate::fe::job::Material;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// Template of the CalculiX deck.
pub const DECK_TEMPLATE: &str = include_str!("../../templates/calculix/sphere_axi.inp");
/// Name of the rendered deck (ccx is called with the stem).
pub const DECK_FILE: &str = "sphere.inp";
/// Mesh include written next to the deck.
pub const MESH_FILE: &str = "mesh.inp";
/// CalculiX prints each axisymmetric element as a 2° wedge: reaction
/// forces in the .dat file are those of a 2° sector of the ring.
pub const AXISYMMETRIC_SECTOR_FACTOR: f64 = 180.0;

/// Failures of the CalculiX reference.
#[derive(Debug, thiserror::Error)]
pub enum CalculixError {
    /// A file could not be written or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The deck template did not render.
    #[error("rendering {DECK_FILE}: {0}")]
    Template(String),
    /// `ccx` is not installed.
    #[error("CalculiX `ccx` not found ({0}); install it with `apt-get install calculix-ccx` (scripts/install-solvers)")]
    MissingProgram(String),
    /// A model parameter is outside its valid range.
    #[error("invalid CalculiX model: {0}")]
    Invalid(String),
    /// The .dat file could not be read as ccx output.
    #[error("{path}: {msg}")]
    Parse {
        /// The .dat file.
        path: PathBuf,
        /// What was wrong.
        msg: String,
    },
}

/// Kinematics of a solve: geometrically linear or finite strain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CcxKinematics {
    /// Small strain (no NLGEOM).
    Small,
    /// Finite strain (NLGEOM).
    Finite,
}

/// Axisymmetric element of the block.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum CcxElement {
    /// 8-node quadratic, full (3×3) integration: the reference's element.
    /// With the perfectly plastic copper block the reduced-integration
    /// element's zero-energy modes stop ccx's equilibrium iterations on the
    /// finer meshes (docs/validation/finite-strain.md).
    Cax8,
    /// 8-node quadratic, reduced (2×2) integration.
    Cax8r,
}

impl CcxElement {
    /// [`CcxElement::Cax8r`] (serde default).
    pub fn reduced() -> Self {
        CcxElement::Cax8r
    }

    /// The ccx element type name.
    pub fn ccx_name(self) -> &'static str {
        match self {
            CcxElement::Cax8 => "CAX8",
            CcxElement::Cax8r => "CAX8R",
        }
    }
}

/// The axisymmetric rigid-sphere model.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AxiSphereModel {
    /// Job label (printed in the deck).
    pub label: String,
    /// Block law.
    pub material: Material,
    /// Kinematics.
    pub kinematics: CcxKinematics,
    /// Sphere radius, mm.
    pub radius_mm: f64,
    /// Element size at the first contact point, mm.
    pub h0_mm: f64,
    /// Grading g of the element size h0 + g·s inside the zone (dimensionless).
    pub grading: f64,
    /// Extent of the graded zone from the first contact point, radial and axial, mm.
    pub zone_mm: f64,
    /// Block radius and depth, mm.
    pub block_mm: f64,
    /// Final depth of the sphere, mm.
    pub depth_max_mm: f64,
    /// First depth increment, mm (ccx then adapts it, at most depth_max_mm/100,
    /// or the relative cap below).
    pub first_increment_mm: f64,
    /// Cap on each depth increment relative to the depth reached (Δd ≤ this·d
    /// beyond [`RAMP_START_MM`]): the plastic load path is first order in the
    /// relative increment, so a uniform cap of depth_max_mm/100 leaves the
    /// smallest depths with increments of 20 % and more. `None` (result files
    /// without the key): the uniform cap.
    #[serde(default)]
    pub max_increment_per_depth: Option<f64>,
    /// Penalty slope K = penalty_factor·E/h0.
    pub penalty_factor: f64,
    /// Element of the block (the rigid layer uses the same); a result file
    /// without the key holds CAX8R runs.
    #[serde(default = "CcxElement::reduced")]
    pub element: CcxElement,
    /// A sharp rigid cone H = s·r of this slope s instead of the sphere
    /// (`radius_mm` is then unused); its layer spans the graded zone with
    /// elements of length h0. Absent in result files of sphere runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cone_slope: Option<f64>,
}

impl AxiSphereModel {
    /// The reference model for a sphere of radius `radius_mm` pushed to
    /// `depth_max_mm` at mesh level `level` (0 coarsest; each level halves
    /// h0 and g): h0 = 0.02 mm·2^−level, g = 0.12·2^−level, zone 1 mm,
    /// block 4 mm (≥ 6 contact radii at d = 0.2 mm), K = 2·E/h0 (stiffer
    /// penalties made ccx chatter between contact states), first increment
    /// d_max/800.
    pub fn reference(
        material: Material,
        kinematics: CcxKinematics,
        radius_mm: f64,
        depth_max_mm: f64,
        level: u32,
    ) -> Self {
        let f = 0.5f64.powi(level as i32);
        AxiSphereModel {
            label: format!("sphere-R{radius_mm}mm-level{level}"),
            material,
            kinematics,
            radius_mm,
            h0_mm: 0.02 * f,
            grading: 0.12 * f,
            zone_mm: 1.0,
            block_mm: 4.0,
            depth_max_mm,
            first_increment_mm: depth_max_mm / 800.0,
            penalty_factor: 2.0,
            element: CcxElement::Cax8,
            max_increment_per_depth: None,
            cone_slope: None,
        }
    }

    /// The reference model for a sharp cone H = `slope`·r pushed to
    /// `depth_max_mm` at mesh level `level`, with the sphere reference's
    /// rules for everything but the indenter and the graded zone, which is
    /// 1.5 contact radii d_max/s wide (at least 10 h0).
    pub fn cone_reference(
        material: Material,
        kinematics: CcxKinematics,
        slope: f64,
        depth_max_mm: f64,
        level: u32,
        h0_level0_mm: f64,
    ) -> Self {
        let f = 0.5f64.powi(level as i32);
        let h0_mm = h0_level0_mm * f;
        let zone_mm = (1.5 * depth_max_mm / slope).max(10.0 * h0_mm);
        AxiSphereModel {
            label: format!("cone-s{slope}-level{level}"),
            radius_mm: f64::INFINITY,
            h0_mm,
            grading: 0.12 * f,
            zone_mm,
            block_mm: 4.0 * zone_mm,
            cone_slope: Some(slope),
            ..Self::reference(material, kinematics, 1.0, depth_max_mm, level)
        }
    }

    /// The indenter as the deck's comment names it.
    pub fn indenter_name(&self) -> String {
        match self.cone_slope {
            Some(s) => format!("cone H = {s}·r"),
            None => format!("sphere R = {} mm", self.radius_mm),
        }
    }

    fn validate(&self) -> Result<(), CalculixError> {
        let radius = match self.cone_slope {
            Some(s) => ("cone_slope", s),
            None => ("radius_mm", self.radius_mm),
        };
        let pos = [
            radius,
            ("h0_mm", self.h0_mm),
            ("zone_mm", self.zone_mm),
            ("block_mm", self.block_mm),
            ("depth_max_mm", self.depth_max_mm),
            ("penalty_factor", self.penalty_factor),
        ];
        for (k, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(CalculixError::Invalid(format!(
                    "{k} = {v} must be positive"
                )));
            }
        }
        if !(self.grading.is_finite() && self.grading >= 0.0) {
            return Err(CalculixError::Invalid(format!(
                "grading = {} must be ≥ 0",
                self.grading
            )));
        }
        let too_deep = self.cone_slope.is_none() && self.depth_max_mm >= 0.5 * self.radius_mm;
        if self.zone_mm >= self.block_mm || too_deep {
            return Err(CalculixError::Invalid(format!(
                "need zone_mm < block_mm and depth_max_mm < radius_mm/2 (got {}, {}, {}, {})",
                self.zone_mm, self.block_mm, self.depth_max_mm, self.radius_mm
            )));
        }
        if !(self.first_increment_mm > 0.0 && self.first_increment_mm <= self.depth_max_mm) {
            return Err(CalculixError::Invalid(format!(
                "first_increment_mm = {} must be in (0, depth_max_mm]",
                self.first_increment_mm
            )));
        }
        if let Some(q) = self.max_increment_per_depth {
            if !(q.is_finite() && q > 0.0 && q <= 1.0) {
                return Err(CalculixError::Invalid(format!(
                    "max_increment_per_depth = {q} must be in (0, 1]"
                )));
            }
            if self.depth_max_mm <= RAMP_START_MM {
                return Err(CalculixError::Invalid(format!(
                    "max_increment_per_depth needs depth_max_mm > {RAMP_START_MM} mm (got {})",
                    self.depth_max_mm
                )));
            }
        }
        Ok(())
    }

    /// The depth schedule of the load step ([`depth_schedule`]).
    pub fn depth_schedule(&self) -> (Vec<(f64, f64)>, f64) {
        depth_schedule(self.depth_max_mm, self.max_increment_per_depth)
    }

    /// Step time at which the schedule reaches `d_mm`.
    pub fn time_at_depth(&self, d_mm: f64) -> f64 {
        time_at_depth(&self.depth_schedule().0, self.depth_max_mm, d_mm)
    }

    /// Depth (mm) at step time `t` of the schedule.
    pub fn depth_at_time_mm(&self, t: f64) -> f64 {
        depth_at_time_mm(&self.depth_schedule().0, self.depth_max_mm, t)
    }
}

/// The depth schedule of a load step to `depth_max_mm`: (step time,
/// depth / depth_max) breakpoints of ccx's piecewise-linear amplitude and
/// the cap on the time increment. Uniform (one segment, cap 1/100) without
/// a relative cap; otherwise a linear ramp to [`RAMP_START_MM`] and then
/// segments of depth ratio q = 1 + 4·cap of equal duration, each allowed at
/// least four increments, so that Δd ≤ cap·d beyond the ramp.
pub fn depth_schedule(depth_max_mm: f64, cap: Option<f64>) -> (Vec<(f64, f64)>, f64) {
    let Some(cap) = cap else {
        return (vec![(0.0, 0.0), (1.0, 1.0)], 0.01);
    };
    let q = 1.0 + 4.0 * cap;
    let ratio = depth_max_mm / RAMP_START_MM;
    let n_geo = (ratio.ln() / q.ln()).ceil().max(1.0) as usize;
    let n_seg = n_geo + 1;
    let dt = 1.0 / n_seg as f64;
    let mut pts = vec![(0.0, 0.0)];
    for j in 0..=n_geo {
        let d = RAMP_START_MM * ratio.powf(j as f64 / n_geo as f64);
        pts.push(((j + 1) as f64 * dt, d / depth_max_mm));
    }
    if let Some(last) = pts.last_mut() {
        *last = (1.0, 1.0);
    }
    (pts, dt / 4.0)
}

/// Step time at which the schedule `pts` ([`depth_schedule`]) reaches `d_mm`.
pub fn time_at_depth(pts: &[(f64, f64)], depth_max_mm: f64, d_mm: f64) -> f64 {
    let a = (d_mm / depth_max_mm).clamp(0.0, 1.0);
    let i = pts.partition_point(|p| p.1 < a).clamp(1, pts.len() - 1);
    let (t0, a0) = pts[i - 1];
    let (t1, a1) = pts[i];
    t0 + (t1 - t0) * ((a - a0) / (a1 - a0)).clamp(0.0, 1.0)
}

/// Depth (mm) at step time `t` of the schedule `pts` ([`depth_schedule`]).
pub fn depth_at_time_mm(pts: &[(f64, f64)], depth_max_mm: f64, t: f64) -> f64 {
    let i = pts.partition_point(|p| p.0 < t).clamp(1, pts.len() - 1);
    let (t0, a0) = pts[i - 1];
    let (t1, a1) = pts[i];
    let w = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
    (a0 + w * (a1 - a0)) * depth_max_mm
}

/// Depth below which the relative increment cap of
/// [`AxiSphereModel::max_increment_per_depth`] is not applied (a linear
/// ramp), mm: 1 µm, a tenth of the smallest probe depth.
pub const RAMP_START_MM: f64 = 0.001;

/// Node positions along one axis of the block: `h0 + g·s` inside
/// `[0, zone]`, then growth ×1.3 per element to `length` (the last element
/// absorbs the remainder).
pub fn graded_spacing(h0: f64, g: f64, zone: f64, length: f64) -> Vec<f64> {
    let mut s = vec![0.0];
    let mut h = h0;
    while *s.last().unwrap() < zone - 1e-12 {
        let last = *s.last().unwrap();
        h = h0 + g * last;
        let next = if zone - last < 1.5 * h {
            zone
        } else {
            last + h
        };
        s.push(next);
    }
    while *s.last().unwrap() < length - 1e-12 {
        let last = *s.last().unwrap();
        h *= 1.3;
        let next = if length - last < 1.5 * h {
            length
        } else {
            last + h
        };
        s.push(next);
    }
    s
}

/// Mesh statistics.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct MeshStats {
    /// Block elements.
    pub block_elements: usize,
    /// Sphere elements.
    pub indenter_elements: usize,
    /// Nodes.
    pub nodes: usize,
}

/// Writes `mesh.inp`: nodes, CAX8 / CAX8R elements (sets EBLOCK, EINDENTER), node
/// sets NBASE, NAXIS, NINDENTER and surfaces SBLOCKTOP, SINDENTER.
pub fn mesh_text(m: &AxiSphereModel) -> (String, MeshStats) {
    let xs = graded_spacing(m.h0_mm, m.grading, m.zone_mm, m.block_mm);
    let ys: Vec<f64> = graded_spacing(m.h0_mm, m.grading, m.zone_mm, m.block_mm)
        .iter()
        .rev()
        .map(|s| -s)
        .collect();
    let (nx, ny) = (xs.len(), ys.len());
    // quadratic grid (corner and mid-side positions); cell centres unused
    let fine = |v: &[f64]| {
        let mut o = Vec::with_capacity(2 * v.len() - 1);
        for k in 0..v.len() {
            o.push(v[k]);
            if k + 1 < v.len() {
                o.push(0.5 * (v[k] + v[k + 1]));
            }
        }
        o
    };
    let (gx, gy) = (fine(&xs), fine(&ys));
    let mut ids = vec![0usize; gx.len() * gy.len()];
    let mut nodes: Vec<(f64, f64)> = Vec::new();
    let mut node = |i: usize, j: usize, nodes: &mut Vec<(f64, f64)>| {
        let k = j * gx.len() + i;
        if ids[k] == 0 {
            nodes.push((gx[i], gy[j]));
            ids[k] = nodes.len();
        }
        ids[k]
    };
    let mut elems: Vec<[usize; 8]> = Vec::new();
    let mut top = Vec::new();
    for j in 0..ny - 1 {
        for (i, &x_left) in xs.iter().enumerate().take(nx - 1) {
            let (a, b) = (2 * i, 2 * j);
            elems.push([
                node(a, b, &mut nodes),
                node(a + 2, b, &mut nodes),
                node(a + 2, b + 2, &mut nodes),
                node(a, b + 2, &mut nodes),
                node(a + 1, b, &mut nodes),
                node(a + 2, b + 1, &mut nodes),
                node(a + 1, b + 2, &mut nodes),
                node(a, b + 1, &mut nodes),
            ]);
            if j == ny - 2 && x_left < 1.6 * m.zone_mm {
                top.push(elems.len());
            }
        }
    }
    let base: Vec<usize> = (0..gx.len()).map(|i| node(i, 0, &mut nodes)).collect();
    let axis: Vec<usize> = (0..gy.len()).map(|j| node(0, j, &mut nodes)).collect();
    let n_block_nodes = nodes.len();
    let n_block = elems.len();
    // The rigid layer, lowest point at the origin. Sphere: thickness t, arc
    // up to 65°, at(depth into the layer, angle). Cone: thickness t
    // vertically, segments of length h0 across the graded zone,
    // at(depth into the layer, r).
    let (nseg, t, p_max) = match m.cone_slope {
        None => {
            let r = m.radius_mm;
            let th_max = 65f64.to_radians();
            let nseg = ((th_max * r / m.h0_mm).ceil() as usize).max(4);
            (nseg, (0.05 * r).min(0.05), th_max)
        }
        Some(_) => (
            ((m.zone_mm / m.h0_mm).ceil() as usize).max(4),
            (10.0 * m.h0_mm).min(0.05),
            m.zone_mm,
        ),
    };
    let at = |into: f64, p: f64| match m.cone_slope {
        None => {
            let rr = m.radius_mm - into;
            (rr * p.sin(), m.radius_mm - rr * p.cos())
        }
        Some(s) => (p, s * p + into),
    };
    let mut ind = Vec::new();
    for s in 0..nseg {
        let a0 = p_max * s as f64 / nseg as f64;
        let a1 = p_max * (s + 1) as f64 / nseg as f64;
        let am = 0.5 * (a0 + a1);
        let mut e = [0usize; 8];
        let pts = [
            at(0.0, a0),
            at(0.0, a1),
            at(t, a1),
            at(t, a0),
            at(0.0, am),
            at(0.5 * t, a1),
            at(t, am),
            at(0.5 * t, a0),
        ];
        for (k, p) in pts.iter().enumerate() {
            // shared nodes with the previous element: its corners 2, 3 and mid-side 6
            let reuse = match (s, k) {
                (0, _) => None,
                (_, 0) => Some(ind.last().map(|p: &[usize; 8]| p[1]).unwrap()),
                (_, 3) => Some(ind.last().map(|p: &[usize; 8]| p[2]).unwrap()),
                (_, 7) => Some(ind.last().map(|p: &[usize; 8]| p[5]).unwrap()),
                _ => None,
            };
            e[k] = match reuse {
                Some(id) => id,
                None => {
                    nodes.push(*p);
                    nodes.len()
                }
            };
        }
        ind.push(e);
    }
    let mut s = String::new();
    let _ = writeln!(s, "** mesh of {}: mm", m.label);
    s.push_str("*NODE, NSET=NALL\n");
    for (k, (x, y)) in nodes.iter().enumerate() {
        let _ = writeln!(s, "{}, {:.12e}, {:.12e}, 0", k + 1, x, y);
    }
    let _ = writeln!(s, "*ELEMENT, TYPE={}, ELSET=EBLOCK", m.element.ccx_name());
    for (k, e) in elems.iter().enumerate() {
        let _ = writeln!(s, "{}, {}", k + 1, join(e));
    }
    let _ = writeln!(
        s,
        "*ELEMENT, TYPE={}, ELSET=EINDENTER",
        m.element.ccx_name()
    );
    for (k, e) in ind.iter().enumerate() {
        let _ = writeln!(s, "{}, {}", n_block + k + 1, join(e));
    }
    let nset = |s: &mut String, name: &str, l: &[usize]| {
        let _ = writeln!(s, "*NSET, NSET={name}");
        for c in l.chunks(8) {
            let _ = writeln!(s, "{},", join(c));
        }
    };
    nset(&mut s, "NBASE", &base);
    nset(&mut s, "NAXIS", &axis);
    let indn: Vec<usize> = (n_block_nodes + 1..=nodes.len()).collect();
    nset(&mut s, "NINDENTER", &indn);
    s.push_str("*SURFACE, NAME=SBLOCKTOP, TYPE=ELEMENT\n");
    for e in &top {
        let _ = writeln!(s, "{e}, S3");
    }
    s.push_str("*SURFACE, NAME=SINDENTER, TYPE=ELEMENT\n");
    for k in 0..ind.len() {
        let _ = writeln!(s, "{}, S1", n_block + k + 1);
    }
    let stats = MeshStats {
        block_elements: n_block,
        indenter_elements: ind.len(),
        nodes: nodes.len(),
    };
    (s, stats)
}

fn join(v: &[usize]) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// `*PLASTIC` table of the law: (true stress MPa, logarithmic plastic
/// strain). Perfect plasticity: one row. Johnson–Cook: σ0 at 0, then 60
/// log-spaced strains 1e-6…5 (linear interpolation in between: the table
/// resolves the infinite initial slope of ε_p^n to 1e-6).
pub fn plastic_table(material: &Material) -> Vec<(f64, f64)> {
    match *material {
        Material::Elastic { .. } => Vec::new(),
        Material::PerfectPlastic { sigma0_pa, .. } => vec![(sigma0_pa * 1e-6, 0.0)],
        Material::JohnsonCook { a_pa, b_pa, n, .. } => {
            let mut t = vec![(a_pa * 1e-6, 0.0)];
            for k in 0..60 {
                let e = 1e-6 * (5e6f64).powf(k as f64 / 59.0);
                t.push(((a_pa + b_pa * e.powf(n)) * 1e-6, e));
            }
            t
        }
    }
}

/// Renders the deck and the mesh into `dir` (created); returns the ccx
/// command (with OpenBLAS single-threaded, one process per core) and the
/// mesh statistics.
pub fn write_job(m: &AxiSphereModel, dir: &Path) -> Result<(Command, MeshStats), CalculixError> {
    m.validate()?;
    let io = |path: &Path| {
        let p = path.to_path_buf();
        move |source| CalculixError::Io { path: p, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let (mesh, stats) = mesh_text(m);
    let mp = dir.join(MESH_FILE);
    crate::util::atomic_write(&mp, mesh.as_bytes()).map_err(io(&mp))?;
    let mut ctx = deck_context(&DeckCommon {
        label: &m.label,
        kinematics: m.kinematics,
        material: &m.material,
        penalty_factor: m.penalty_factor,
        contact_h_mm: m.h0_mm,
        depth_max_mm: m.depth_max_mm,
        max_increment_per_depth: m.max_increment_per_depth,
        first_increment_mm: m.first_increment_mm,
    });
    ctx.insert("block_mm", &m.block_mm);
    ctx.insert("element", m.element.ccx_name());
    ctx.insert("zone_mm", &m.zone_mm);
    ctx.insert("h0_mm", &m.h0_mm);
    ctx.insert("grading", &m.grading);
    ctx.insert("indenter", &m.indenter_name());
    let deck = tera::Tera::one_off(DECK_TEMPLATE, &ctx, false)
        .map_err(|e| CalculixError::Template(format!("{e:?}")))?;
    let dp = dir.join(DECK_FILE);
    crate::util::atomic_write(&dp, deck.as_bytes()).map_err(io(&dp))?;
    let _ = std::fs::remove_file(dir.join("sphere.dat"));
    Ok((ccx_command(dir, DECK_FILE), stats))
}

/// What both CalculiX decks (axisymmetric and 3-D) take alike.
pub struct DeckCommon<'a> {
    /// Run label.
    pub label: &'a str,
    /// Kinematics.
    pub kinematics: CcxKinematics,
    /// Block law.
    pub material: &'a Material,
    /// Penalty K = penalty_factor·E/`contact_h_mm`.
    pub penalty_factor: f64,
    /// Element size at the first contact point, mm.
    pub contact_h_mm: f64,
    /// Final depth, mm.
    pub depth_max_mm: f64,
    /// Relative increment cap ([`depth_schedule`]).
    pub max_increment_per_depth: Option<f64>,
    /// First depth increment, mm.
    pub first_increment_mm: f64,
}

/// The tera context of the keys both decks share: label, kinematics,
/// elastic constants and plastic table, penalty, depth amplitude and the
/// increment settings of the load step.
pub fn deck_context(c: &DeckCommon) -> tera::Context {
    let e_mpa = c.material.e_pa() * 1e-6;
    let mut ctx = tera::Context::new();
    ctx.insert("label", c.label);
    ctx.insert(
        "kinematics",
        match c.kinematics {
            CcxKinematics::Small => "small",
            CcxKinematics::Finite => "finite",
        },
    );
    ctx.insert("nlgeom", &(c.kinematics == CcxKinematics::Finite));
    ctx.insert("penalty_factor", &c.penalty_factor);
    ctx.insert("depth_max_mm", &c.depth_max_mm);
    ctx.insert("e_mpa", &e_mpa);
    ctx.insert("nu", &c.material.nu());
    let table = plastic_table(c.material);
    ctx.insert("plastic", &!table.is_empty());
    let rows: Vec<(String, String)> = table
        .iter()
        .map(|(s, e)| (format!("{s:.8e}"), format!("{e:.8e}")))
        .collect();
    ctx.insert("plastic_table", &rows);
    ctx.insert(
        "penalty_mpa_per_mm",
        &format!("{:.6e}", c.penalty_factor * e_mpa / c.contact_h_mm),
    );
    ctx.insert("c0_mm", &format!("{:.6e}", 0.1 * c.contact_h_mm));
    ctx.insert("max_increments", &5000);
    let (amplitude, dt_max) = depth_schedule(c.depth_max_mm, c.max_increment_per_depth);
    let rows: Vec<(String, String)> = amplitude
        .iter()
        .map(|(t, a)| (format!("{t:.10e}"), format!("{a:.10e}")))
        .collect();
    ctx.insert("amplitude", &rows);
    ctx.insert("dt_min", &"1e-7");
    ctx.insert("dt_max", &format!("{dt_max:.6e}"));
    let dt0 = time_at_depth(&amplitude, c.depth_max_mm, c.first_increment_mm).min(dt_max);
    ctx.insert("dt0", &format!("{dt0:.6e}"));
    ctx
}

/// The ccx command for the deck `deck_file` in `dir` (one equation-solver
/// thread, OpenBLAS single-threaded: one process per core).
pub fn ccx_command(dir: &Path, deck_file: &str) -> Command {
    let mut cmd = Command::new("ccx");
    cmd.arg(deck_file.trim_end_matches(".inp"))
        .current_dir(dir)
        .env("CCX_NPROC_EQUATION_SOLVER", "1");
    crate::fe::backend::set_solver_env(
        &mut cmd,
        crate::fe::backend::default_openblas_dir().as_deref(),
    );
    cmd
}

/// Reads the reaction on the sphere at every increment from ccx's .dat
/// file: (depth mm, force N), force = −F_z of the 2° sector × 180.
pub fn read_curve(dir: &Path, m: &AxiSphereModel) -> Result<Vec<(f64, f64)>, CalculixError> {
    Ok(read_total_forces(&dir.join("sphere.dat"), "NINDENTER")?
        .into_iter()
        .map(|(t, f)| (m.depth_at_time_mm(t), -f[1] * AXISYMMETRIC_SECTOR_FACTOR))
        .collect())
}

/// The `TOTALS=ONLY` force blocks of node set `set` in a ccx .dat file:
/// (step time, [f_x, f_y, f_z]) per printed increment.
pub fn read_total_forces(path: &Path, set: &str) -> Result<Vec<(f64, [f64; 3])>, CalculixError> {
    let text = std::fs::read_to_string(path).map_err(|source| CalculixError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let head = format!("total force (fx,fy,fz) for set {set} and time");
    let bad = |msg: String| CalculixError::Parse {
        path: path.to_path_buf(),
        msg,
    };
    let mut out = Vec::new();
    let mut lines = text.lines();
    while let Some(l) = lines.next() {
        if let Some(rest) = l.trim().strip_prefix(head.as_str()) {
            let time: f64 = rest
                .trim()
                .parse()
                .map_err(|_| bad(format!("bad time in `{l}`")))?;
            let vals = lines
                .by_ref()
                .find(|x| !x.trim().is_empty())
                .ok_or_else(|| bad("force block without values".into()))?;
            let v: Vec<f64> = vals
                .split_whitespace()
                .filter_map(|t| t.parse().ok())
                .collect();
            if v.len() != 3 {
                return Err(bad(format!("expected 3 force components, got `{vals}`")));
            }
            out.push((time, [v[0], v[1], v[2]]));
        }
    }
    Ok(out)
}

/// F at depth `d_mm` by interpolation of `curve` linear in (ln d, ln F)
/// between the bracketing points (None outside the curve).
pub fn force_at(curve: &[(f64, f64)], d_mm: f64) -> Option<f64> {
    let pts: Vec<(f64, f64)> = curve
        .iter()
        .copied()
        .filter(|p| p.0 > 0.0 && p.1 > 0.0)
        .collect();
    if let Some(p) = pts.iter().find(|p| (p.0 - d_mm).abs() <= 1e-9 * d_mm) {
        return Some(p.1);
    }
    let w = pts.windows(2).find(|w| w[0].0 < d_mm && d_mm < w[1].0)?;
    let t = (d_mm.ln() - w[0].0.ln()) / (w[1].0.ln() - w[0].0.ln());
    Some((w[0].1.ln() + t * (w[1].1.ln() - w[0].1.ln())).exp())
}

/// Result of one CalculiX run of a model `M` with mesh statistics `S`
/// (by default the axisymmetric sphere).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CcxRun<M = AxiSphereModel, S = MeshStats> {
    /// The model.
    pub model: M,
    /// Mesh statistics.
    pub mesh: S,
    /// (depth mm, force N) at the printed depths reached.
    pub curve: Vec<(f64, f64)>,
    /// True when the final depth was reached.
    pub completed: bool,
    /// Increments ccx took (converged and cut).
    pub increments: usize,
    /// CPU seconds of the ccx process (user + system).
    pub cpu_s: f64,
    /// Wall seconds.
    pub wall_s: f64,
    /// ccx version line.
    pub ccx_version: String,
}

/// CalculiX's version line (`ccx -v`).
pub fn ccx_version() -> Result<String, CalculixError> {
    let out = Command::new("ccx")
        .arg("-v")
        .output()
        .map_err(|e| CalculixError::MissingProgram(e.to_string()))?;
    let s = String::from_utf8_lossy(&out.stdout);
    Ok(s.lines()
        .find(|l| l.contains("Version"))
        .unwrap_or("")
        .trim()
        .to_string())
}

fn children_cpu_s() -> f64 {
    // SAFETY: getrusage writes into the zeroed struct we pass.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut ru) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

/// Writes, runs (blocking, stdout to `dir/ccx.log`) and reads one model.
/// A run that stops before the final depth (ccx's increment fell below
/// the minimum) is returned with `completed = false` and the depths it
/// reached.
pub fn run_blocking(m: &AxiSphereModel, dir: &Path) -> Result<CcxRun, CalculixError> {
    let version = ccx_version()?;
    let (cmd, mesh) = write_job(m, dir)?;
    let done = run_logged(cmd, dir)?;
    let curve = read_curve(dir, m)?;
    let completed = done.success
        && curve
            .last()
            .is_some_and(|p| p.0 >= m.depth_max_mm * (1.0 - 1e-6));
    Ok(CcxRun {
        model: m.clone(),
        mesh,
        curve,
        completed,
        increments: done.increments,
        cpu_s: done.cpu_s,
        wall_s: done.wall_s,
        ccx_version: version,
    })
}

/// What [`run_logged`] saw of one ccx process.
#[derive(Debug, Clone)]
pub struct CcxProcess {
    /// Zero exit status.
    pub success: bool,
    /// Increments ccx took (converged and cut), counted in its log.
    pub increments: usize,
    /// CPU seconds of the process (user + system).
    pub cpu_s: f64,
    /// Wall seconds.
    pub wall_s: f64,
}

/// Runs `cmd` (blocking) with stdout and stderr in `dir/ccx.log`.
pub fn run_logged(mut cmd: Command, dir: &Path) -> Result<CcxProcess, CalculixError> {
    let logp = dir.join("ccx.log");
    let io = |source| CalculixError::Io {
        path: logp.clone(),
        source,
    };
    let log = std::fs::File::create(&logp).map_err(io)?;
    let log2 = log.try_clone().map_err(io)?;
    let cpu0 = children_cpu_s();
    let t0 = Instant::now();
    let status = cmd
        .stdout(log)
        .stderr(log2)
        .status()
        .map_err(|e| CalculixError::MissingProgram(e.to_string()))?;
    let wall_s = t0.elapsed().as_secs_f64();
    let cpu_s = children_cpu_s() - cpu0;
    let logtext = std::fs::read_to_string(&logp).unwrap_or_default();
    Ok(CcxProcess {
        success: status.success(),
        increments: logtext.matches(" increment size=").count(),
        cpu_s,
        wall_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spacing_is_graded_then_grows_and_ends_exactly() {
        let s = graded_spacing(0.01, 0.06, 1.0, 4.0);
        assert_eq!(s[0], 0.0);
        assert!((s[1] - 0.01).abs() < 1e-15);
        assert!(s.windows(2).all(|w| w[1] > w[0]));
        assert!(s.contains(&1.0));
        assert_eq!(*s.last().unwrap(), 4.0);
    }

    #[test]
    fn mesh_has_the_expected_sets_and_a_closed_indenter_layer() {
        let m = AxiSphereModel::reference(Material::copper(), CcxKinematics::Finite, 1.0, 0.2, 0);
        let (t, st) = mesh_text(&m);
        for k in ["NBASE", "NAXIS", "NINDENTER", "SBLOCKTOP", "SINDENTER"] {
            assert!(t.contains(k), "{k}");
        }
        assert_eq!(
            t.matches("*ELEMENT, TYPE=CAX8,").count(),
            2,
            "full integration"
        );
        let mut r = m.clone();
        r.element = CcxElement::Cax8r;
        assert_eq!(mesh_text(&r).0.matches("*ELEMENT, TYPE=CAX8R,").count(), 2);
        assert_eq!(
            st.indenter_elements,
            (65f64.to_radians() / 0.02).ceil() as usize
        );
        // corners + mid-sides of a row of k quadratic quads: 5k + 3 nodes
        let k = st.indenter_elements;
        let n_ind = t.split("*NSET, NSET=NINDENTER").nth(1).unwrap();
        let n_ind = n_ind.split('*').next().unwrap();
        let count = n_ind.split(',').filter(|x| !x.trim().is_empty()).count();
        assert_eq!(count, 5 * k + 3);
    }

    #[test]
    fn cone_layer_lies_on_the_cone_from_its_tip_across_the_zone() {
        let m = AxiSphereModel::cone_reference(
            Material::copper(),
            CcxKinematics::Small,
            0.358,
            0.1,
            0,
            0.008,
        );
        m.validate().unwrap();
        assert!((m.zone_mm - 1.5 * 0.1 / 0.358).abs() < 1e-12 && m.block_mm == 4.0 * m.zone_mm);
        let (t, st) = mesh_text(&m);
        assert_eq!(st.indenter_elements, (m.zone_mm / 0.008).ceil() as usize);
        let nodes: Vec<(usize, f64, f64)> = t
            .split("*NODE, NSET=NALL\n")
            .nth(1)
            .unwrap()
            .lines()
            .take_while(|l| !l.starts_with('*'))
            .map(|l| {
                let v: Vec<&str> = l.split(',').map(str::trim).collect();
                (
                    v[0].parse().unwrap(),
                    v[1].parse().unwrap(),
                    v[2].parse().unwrap(),
                )
            })
            .collect();
        let ind = t.split("*NSET, NSET=NINDENTER").nth(1).unwrap();
        let ind: Vec<usize> = ind
            .split('*')
            .next()
            .unwrap()
            .split(',')
            .filter_map(|x| x.trim().parse().ok())
            .collect();
        let on_cone: Vec<f64> = ind
            .iter()
            .map(|&i| nodes[i - 1])
            .filter(|&(_, r, z)| (z - 0.358 * r).abs() < 1e-12)
            .map(|(_, r, _)| r)
            .collect();
        assert_eq!(
            on_cone.len(),
            2 * st.indenter_elements + 1,
            "corners and mid-sides of the face"
        );
        assert_eq!(on_cone.iter().cloned().fold(f64::INFINITY, f64::min), 0.0);
        assert!((on_cone.iter().cloned().fold(0.0, f64::max) - m.zone_mm).abs() < 1e-9);
        assert!(ind
            .iter()
            .all(|&i| nodes[i - 1].2 >= 0.358 * nodes[i - 1].1 - 1e-12));
        assert_eq!(m.indenter_name(), "cone H = 0.358·r");
    }

    #[test]
    fn relative_increment_schedule_caps_each_increment_by_the_depth() {
        let mut m =
            AxiSphereModel::reference(Material::copper(), CcxKinematics::Finite, 1.0, 0.2, 0);
        let (pts, dt) = m.depth_schedule();
        assert_eq!(pts, vec![(0.0, 0.0), (1.0, 1.0)]);
        assert_eq!(dt, 0.01);
        m.max_increment_per_depth = Some(0.05);
        let (pts, dt) = m.depth_schedule();
        assert_eq!(pts[0], (0.0, 0.0));
        assert_eq!(*pts.last().unwrap(), (1.0, 1.0));
        assert!((pts[1].1 * 0.2 - RAMP_START_MM).abs() < 1e-15);
        // every increment of at most dt beyond the ramp is ≤ 5 % of the depth
        let mut t = pts[1].0;
        while t + dt <= 1.0 {
            let (d0, d1) = (m.depth_at_time_mm(t), m.depth_at_time_mm(t + dt));
            assert!(
                d1 > d0 && d1 - d0 <= 0.05 * d0 * (1.0 + 1e-9),
                "{t}: {d0} → {d1}"
            );
            t += 0.37 * dt;
        }
        for d in [0.0005, 0.001, 0.013, 0.2] {
            assert!(
                (m.depth_at_time_mm(m.time_at_depth(d)) - d).abs() < 1e-12,
                "{d}"
            );
        }
        m.max_increment_per_depth = Some(0.0);
        let e = write_job(&m, Path::new("/nonexistent")).unwrap_err();
        assert!(e.to_string().contains("max_increment_per_depth"), "{e}");
    }

    #[test]
    fn johnson_cook_table_is_monotone_and_starts_at_a() {
        let t = plastic_table(&Material::steel_16mncr5());
        assert_eq!(t[0], (588.0, 0.0));
        assert!(t.windows(2).all(|w| w[1].0 > w[0].0 && w[1].1 > w[0].1));
        let (s, e) = t[t.len() - 1];
        assert!((s - (588.0 + 680.0 * e.powf(0.4))).abs() < 1e-9);
    }

    #[test]
    fn invalid_models_are_refused_with_the_key() {
        let mut m =
            AxiSphereModel::reference(Material::copper(), CcxKinematics::Small, 1.0, 0.2, 0);
        m.h0_mm = -1.0;
        let e = write_job(&m, Path::new("/nonexistent")).unwrap_err();
        assert!(e.to_string().contains("h0_mm"), "{e}");
    }
}
