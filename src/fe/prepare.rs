//! Preparing the FE indentation jobs of a particle (docs/model.md §1.2, §4): one job
//! per support orientation r and body (copper, steel), pressing the face
//! that points along −r into a block of that body's material.
//!
//! For each job:
//! * expected contact radius `a` at the force target from
//!   [`levels::expected_contact_radius_m`] (Tabor, plastic), per material;
//! * depth limit ([`depth_limit_m`]), from a first height field over the
//!   particle's whole cross-section: the geometric interference depth at
//!   which the footprint (points below that depth) reaches the Tabor area
//!   π a², times [`DEPTH_MARGIN`], capped at [`MAX_DEPTH_PER_HEIGHT`]·h_p
//!   (the force target normally stops the job first);
//! * height field ([`crate::particle::lower_surface_height_field`]) over a
//!   square of half-width max([`HEIGHTFIELD_MARGIN`]·a,
//!   [`FOOTPRINT_MARGIN`]·footprint half-extent at the depth limit), at
//!   most the block's half-width, spacing
//!   h_fine/[`HEIGHTFIELD_POINTS_PER_H_FINE`] but at most
//!   [`MAX_HEIGHTFIELD_POINTS`] per side, an odd number of points so
//!   that the first contact point is a grid node;
//! * mesh and load control from [`levels::mesh_and_control`], the first
//!   depth increment from [`first_step_m`];
//! * the backend writes the files and returns the commands; the manifest
//!   stores them with the job's content hash ([`manifest::job_hash`]).
//!
//! Layout: see [`crate::fe::manifest`].

use crate::fe::backend::{Backend, JobInput};
use crate::fe::error::FeError;
use crate::fe::job::{HeightField, Kinematics, Material};
use crate::fe::levels::{self, AccuracyLevel, ShapeHint};
pub use crate::fe::manifest::folder_name;
use crate::fe::manifest::{
    self, Body, JobCommand, JobHashInput, Manifest, ManifestJob, ManifestOrientation,
    MANIFEST_FILE, MANIFEST_FORMAT,
};
pub use crate::fe::run::backend_by_name;
use crate::fe::sphere::sphere_height_field;
use crate::particle::support::{
    support_orientations_with, OrientationSet, SimplificationReport, SupportOptions,
};
use crate::particle::Particle;
use nalgebra::Vector3;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Force every job aims at, N (docs/model.md §1.2: curves should reach at least 5 kN).
pub const FORCE_TARGET_N: f64 = 5000.0;
/// Height-field half-width in units of the expected contact radius.
pub const HEIGHTFIELD_MARGIN: f64 = 1.5;
/// Height-field half-width over the footprint's half-extent at the depth limit.
pub const FOOTPRINT_MARGIN: f64 = 1.2;
/// Height-field points per finest element size.
pub const HEIGHTFIELD_POINTS_PER_H_FINE: f64 = 4.0;
/// Depth limit over the geometric depth of the Tabor area: a blunt contact
/// (an edge or a face) below full plasticity carries less than 3σ of mean
/// pressure and sinks in elastically, so it needs up to about twice the
/// geometric estimate to reach the force target (docs/model.md §1.2).
pub const DEPTH_MARGIN: f64 = 2.0;
/// Largest depth limit as a fraction of the particle height h_p(r).
pub const MAX_DEPTH_PER_HEIGHT: f64 = 0.4;
/// Most height-field points per side (the spacing h_fine/4 is widened to
/// stay below it; the first contact point stays a grid node).
pub const MAX_HEIGHTFIELD_POINTS: usize = 801;
/// First depth increment over the geometric depth at which the footprint
/// reaches the Tabor area at [`levels::SMALL_FORCE_N`].
pub const FIRST_STEP_PER_SMALL_FORCE_DEPTH: f64 = 0.5;

/// Odd number of height-field points per side for a field of half-width
/// `half_m` at spacing `spacing_m`, at most [`MAX_HEIGHTFIELD_POINTS`].
pub fn heightfield_points(half_m: f64, spacing_m: f64) -> usize {
    let n = ((2.0 * half_m / spacing_m).ceil() as usize + 1).min(MAX_HEIGHTFIELD_POINTS);
    n + 1 - n % 2
}

/// Geometric depth (m) at which the points of `hf` lower than it cover
/// `area_m2` (None if the field is too small for that area).
pub fn footprint_depth_m(hf: &HeightField, area_m2: f64) -> Option<f64> {
    sorted_heights(hf)
        .get((area_m2 / (hf.dx_m * hf.dy_m)).ceil() as usize)
        .copied()
}

/// The heights of the points of `hf` where the indenter is present, lowest first.
fn sorted_heights(hf: &HeightField) -> Vec<f64> {
    let mut h: Vec<f64> = hf
        .height_m
        .iter()
        .copied()
        .filter(|&v| v < HeightField::MISS_M)
        .collect();
    h.sort_by(f64::total_cmp);
    h
}

/// First depth increment (m) of a job whose indenter has the height field
/// `hf`: [`FIRST_STEP_PER_SMALL_FORCE_DEPTH`] × the geometric depth at which
/// the footprint reaches the Tabor area of `material` at
/// [`levels::SMALL_FORCE_N`]. A flat face reaches that area at once (depth
/// below 1/1000 of the Tabor radius): then the depth at which a rigid flat
/// punch of the face's area carries [`levels::SMALL_FORCE_N`] elastically,
/// `F/(2·E/(1 − ν²)·a)` (0, the deck's default, if the field cannot tell).
pub fn first_step_m(hf: &HeightField, material: &Material) -> f64 {
    let a1 = levels::tabor_contact_radius_m(material, levels::SMALL_FORCE_N);
    match footprint_depth_m(hf, std::f64::consts::PI * a1 * a1) {
        Some(d) if d > 1e-3 * a1 => FIRST_STEP_PER_SMALL_FORCE_DEPTH * d,
        Some(d) => {
            let flat = d.max(0.0) + 1e-3 * a1;
            let n = sorted_heights(hf).partition_point(|&h| h <= flat);
            let a = (n as f64 * hf.dx_m * hf.dy_m / std::f64::consts::PI).sqrt();
            let e_star = material.e_pa() / (1.0 - material.nu() * material.nu());
            levels::SMALL_FORCE_N / (2.0 * e_star * a)
        }
        None => 0.0,
    }
}

/// Settings of [`prepare`].
#[derive(Debug, Clone)]
pub struct PrepareOptions {
    /// Accuracy level (mesh, steps, tolerances).
    pub accuracy: AccuracyLevel,
    /// Extra well-spread orientation pairs beyond the critical points.
    pub extra_pairs: usize,
    /// Project root: jobs go to `<out>/solver_decks/...`, results to `<out>/results`.
    pub out_dir: PathBuf,
    /// Force target of every job, N.
    pub force_target_n: f64,
    /// Kinematics of every job (finite strain needs a backend that has it).
    pub kinematics: Kinematics,
    /// Support-orientation search: persistence threshold and orientation
    /// budget (docs/model.md §1.1).
    pub support: SupportOptions,
}

impl PrepareOptions {
    /// Defaults: the given level, no extra pairs, out `.`, 5 kN.
    pub fn new(accuracy: AccuracyLevel) -> Self {
        PrepareOptions {
            accuracy,
            extra_pairs: 0,
            out_dir: PathBuf::from("."),
            force_target_n: FORCE_TARGET_N,
            kinematics: Kinematics::Small,
            support: SupportOptions::default(),
        }
    }
}

/// What [`prepare`] did.
#[derive(Debug, Clone)]
pub struct PrepareSummary {
    /// Path of the written manifest.
    pub manifest_path: PathBuf,
    /// The manifest itself.
    pub manifest: Manifest,
    /// Jobs that already have a complete cached result (fe-run skips them).
    pub cached_jobs: usize,
    /// Things the user should know (height field too small, depth cap hit).
    pub warnings: Vec<String>,
    /// Wall time of the preparation, s.
    pub wall_s: f64,
}

/// Manifest path of `particle_name` at `level` with `solver` under `out_dir`.
pub fn manifest_path(
    out_dir: &Path,
    particle_name: &str,
    level: AccuracyLevel,
    solver: &str,
) -> PathBuf {
    out_dir
        .join("solver_decks")
        .join(folder_name(particle_name))
        .join(format!("{}-{solver}", level.name()))
        .join(MANIFEST_FILE)
}

/// Index of the antipode of every orientation (the one with r·r' closest
/// to −1, which must be within 1e-6 of it).
pub fn antipodes(r: &[Vector3<f64>]) -> Result<Vec<usize>, FeError> {
    (0..r.len())
        .map(|i| {
            let (j, dot) = (0..r.len())
                .map(|j| (j, r[i].dot(&r[j])))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .ok_or_else(|| FeError::Pairing("no orientations".into()))?;
            if dot > -1.0 + 1e-6 {
                return Err(FeError::Pairing(format!(
                    "orientation {i} r = {:?} has no antipode in the set (closest r·r' = {dot})",
                    r[i].as_slice()
                )));
            }
            Ok(j)
        })
        .collect()
}

/// Checks a support-orientation set before any job is planned: every r a
/// finite unit vector with a finite h_p > 0, no orientation twice, every
/// orientation's antipode in the set (r·r' within 1e-6 of −1), the pairing
/// one to one, and both members of a pair at the same height and of the
/// same kind (h_p(r) = h_p(−r) for every body). `origin` names where the set
/// comes from (the particle file). Returns the antipode of every orientation.
pub fn check_orientation_set(set: &OrientationSet, origin: &str) -> Result<Vec<usize>, FeError> {
    let bad = |reason: String| FeError::OrientationSet {
        origin: origin.to_owned(),
        reason,
    };
    let o = &set.orientations;
    if o.is_empty() {
        return Err(bad("it has no orientations".into()));
    }
    for (i, s) in o.iter().enumerate() {
        let n = s.r_body.norm();
        if !(n.is_finite() && (n - 1.0).abs() < 1e-9) {
            return Err(bad(format!(
                "orientation {i}: r = {:?} is not a unit vector (|r| = {n})",
                s.r_body.as_slice()
            )));
        }
        if !(s.h_p_m.is_finite() && s.h_p_m > 0.0) {
            return Err(bad(format!(
                "orientation {i}: h_p = {} m is not finite and > 0",
                s.h_p_m
            )));
        }
    }
    for i in 0..o.len() {
        for j in i + 1..o.len() {
            if o[i].r_body.dot(&o[j].r_body) > 1.0 - 1e-12 {
                return Err(bad(format!(
                    "orientations {i} and {j} are the same direction r = {:?}",
                    o[i].r_body.as_slice()
                )));
            }
        }
    }
    let r: Vec<Vector3<f64>> = o.iter().map(|s| s.r_body).collect();
    let anti = antipodes(&r).map_err(|e| match e {
        FeError::Pairing(m) => bad(m),
        other => other,
    })?;
    for (i, &j) in anti.iter().enumerate() {
        if anti[j] != i {
            return Err(bad(format!(
                "orientations {i} and {} both pair with orientation {j} (mismatched pairs)",
                anti[j]
            )));
        }
        let (hi, hj) = (o[i].h_p_m, o[j].h_p_m);
        if (hi - hj).abs() > 1e-9 * hi.max(hj) {
            return Err(bad(format!(
                "orientation {i} (h_p = {hi:e} m) and its antipode {j} (h_p = {hj:e} m) differ in \
                 height (mismatched pair)"
            )));
        }
        if o[i].kind != o[j].kind {
            return Err(bad(format!(
                "orientation {i} ({:?}) and its antipode {j} ({:?}) differ in kind (mismatched pair)",
                o[i].kind, o[j].kind
            )));
        }
    }
    Ok(anti)
}

/// Depth limit (m) for a height field: DEPTH_MARGIN × the depth at which
/// the area of points lower than it reaches `area_m2`, capped at `cap_m`.
/// Returns the limit and whether the cap (or the field's extent) bounded it.
pub fn depth_limit_m(hf: &HeightField, area_m2: f64, cap_m: f64) -> (f64, bool) {
    let h = sorted_heights(hf);
    let k = (area_m2 / (hf.dx_m * hf.dy_m)).ceil() as usize;
    let (d_geo, short) = match h.get(k) {
        Some(&d) => (d, false),
        None => (h.last().copied().unwrap_or(cap_m), true),
    };
    let d = DEPTH_MARGIN * d_geo;
    if d > cap_m || d <= 0.0 {
        (cap_m, true)
    } else {
        (d, short)
    }
}

/// Largest |x| or |y| of the points of `hf` lower than `depth_m`, m (0 if none).
pub fn footprint_half_extent_m(hf: &HeightField, depth_m: f64) -> f64 {
    let mut r: f64 = 0.0;
    for iy in 0..hf.ny {
        for ix in 0..hf.nx {
            if hf.height_m[iy * hf.nx + ix] < depth_m {
                let x = hf.x0_m + ix as f64 * hf.dx_m;
                let y = hf.y0_m + iy as f64 * hf.dy_m;
                r = r.max(x.abs()).max(y.abs());
            }
        }
    }
    r
}

/// True if any point on the outer ring of `hf` lies below `depth_m` (the
/// contact would reach the edge of the described surface).
pub fn edge_in_contact(hf: &HeightField, depth_m: f64) -> bool {
    let (nx, ny) = (hf.nx, hf.ny);
    (0..nx)
        .flat_map(|ix| [(ix, 0), (ix, ny - 1)])
        .chain((0..ny).flat_map(|iy| [(0, iy), (nx - 1, iy)]))
        .any(|(ix, iy)| hf.height_m[iy * nx + ix] < depth_m)
}

/// One planned job (one orientation, one body) before its files are
/// written: the solver input and the sizing facts `prepare` reports.
#[derive(Debug, Clone)]
pub struct PlannedJob {
    /// Everything the backend needs (material, mesh, control, height field, label).
    pub input: JobInput,
    /// Half-width of the height field, m.
    pub hf_half_width_m: f64,
    /// Points per side of the height field (odd).
    pub hf_n: usize,
    /// The depth limit was capped at [`MAX_DEPTH_PER_HEIGHT`]·h_p (or by the field's extent).
    pub capped: bool,
    /// The contact would reach the edge of the height field at the depth limit.
    pub edge: bool,
}

/// Plans the job that presses the face of `particle` pointing along −`r_body`
/// (unit, body frame) into a block of `body`'s material, with exactly the
/// sizing rules of [`prepare`] (module docs): Tabor contact radius at
/// `force_target_n`, depth limit from a first height field over the whole
/// cross-section (`h_max_m`: the particle's largest height, m, as in the
/// manifest), capped at [`MAX_DEPTH_PER_HEIGHT`]·`h_p_m` (`h_p_m`: the
/// particle height along `r_body`, m), second height field sized to the
/// footprint, mesh and control from [`levels::mesh_and_control`].
#[allow(clippy::too_many_arguments)]
pub fn plan_job(
    particle: &Particle,
    r_body: &Vector3<f64>,
    h_p_m: f64,
    h_max_m: f64,
    body: Body,
    accuracy: AccuracyLevel,
    force_target_n: f64,
    label: String,
) -> PlannedJob {
    plan_job_for_surface(
        |half, n| crate::particle::lower_surface_height_field(particle, r_body, half, n),
        h_p_m,
        h_max_m,
        body,
        accuracy,
        force_target_n,
        label,
    )
}

/// [`plan_job`] for any rigid lower surface: `surface(half_m, n)` samples
/// it on an `n × n` grid over `[-half_m, half_m]²`, lowest point at the
/// origin (a particle's face, or an analytic indenter such as
/// [`crate::fe::sphere::cone_height_field`]), with the same sizing rules.
pub fn plan_job_for_surface(
    surface: impl Fn(f64, usize) -> HeightField,
    h_p_m: f64,
    h_max_m: f64,
    body: Body,
    accuracy: AccuracyLevel,
    force_target_n: f64,
    label: String,
) -> PlannedJob {
    let material: Material = body.material();
    let a = levels::expected_contact_radius_m(&material, force_target_n, ShapeHint::Unknown);
    // levels' mesh spec does not depend on the depth limit: get h_fine first.
    let (mesh0, _) = levels::mesh_and_control(accuracy, &material, a, 1.0, force_target_n);
    let spacing = mesh0.h_fine_m / HEIGHTFIELD_POINTS_PER_H_FINE;
    let field = |half: f64| {
        let n = heightfield_points(half, spacing);
        (surface(half, n), n)
    };
    // Pass 1 over the particle's whole cross-section: depth limit.
    // (the lowest point may lie at the rim: cover one diameter around it).
    let half1 = (HEIGHTFIELD_MARGIN * a).max(h_max_m);
    let (hf1, _) = field(half1);
    let area = std::f64::consts::PI * a * a;
    let (depth_max, capped) = depth_limit_m(&hf1, area, MAX_DEPTH_PER_HEIGHT * h_p_m);
    // Pass 2 sized to the footprint at the depth limit.
    let reach = footprint_half_extent_m(&hf1, depth_max);
    let hf_half = (HEIGHTFIELD_MARGIN * a)
        .max(FOOTPRINT_MARGIN * reach)
        .min(mesh0.half_width_m);
    let (hf, n) = field(hf_half);
    let (mesh, mut control) =
        levels::mesh_and_control(accuracy, &material, a, depth_max, force_target_n);
    control.first_step_m = first_step_m(&hf, &material);
    let edge = edge_in_contact(&hf, depth_max);
    PlannedJob {
        input: JobInput {
            material,
            mesh,
            control,
            height_field: hf,
            hull_planes: None,
            label,
        },
        hf_half_width_m: hf_half,
        hf_n: n,
        capped,
        edge,
    }
}

/// Smoothing length ε of the hull planes as a fraction of the job's h_fine
/// (docs/model.md §1.2): the tip of a vertex sits at most ε·ln 3 ≈ h_fine/29
/// above the exact hull, and the contact normal turns over a width of
/// about ε per unit change of slope.
pub const HULL_SMOOTHING_PER_H_FINE: f64 = 1.0 / 32.0;

/// Turns `job`, planned for the face of `particle` along −`r_body`, into
/// its finite-strain job: finite kinematics, the mesh bands its depth range
/// needs ([`crate::fe::bands`]), and the exact hull planes (smoothed by
/// [`HULL_SMOOTHING_PER_H_FINE`]·h_fine) as the indenter where the
/// particle is convex.
pub fn use_finite_strain(job: &mut JobInput, particle: &Particle, r_body: &Vector3<f64>) {
    job.control.kinematics = Kinematics::Finite;
    job.control.mesh_bands =
        crate::fe::bands::bands_needed(job.control.depth_max_m, job.mesh.h_fine_m);
    job.hull_planes = crate::particle::lower_surface_planes(
        particle,
        r_body,
        &job.height_field,
        HULL_SMOOTHING_PER_H_FINE * job.mesh.h_fine_m,
    );
}

/// Content hash ([`manifest::job_hash`]) of a planned job for a backend
/// called `backend_name` at `backend_version` with `templates`: the key of
/// its result in the cache (`results/cache/<hash>`).
pub fn planned_job_hash(
    job: &PlannedJob,
    backend_name: &str,
    backend_version: &str,
    templates: &std::collections::BTreeMap<String, String>,
) -> String {
    manifest::job_hash(&JobHashInput::new(
        &job.input,
        backend_name,
        backend_version,
        templates,
    ))
}

/// The Eq. 1 job pair (docs/model.md §1.3) of one arbitrary orientation.
#[derive(Debug, Clone)]
pub struct PlannedPair {
    /// The orientation r (unit, body frame).
    pub r_body: [f64; 3],
    /// Particle height h_p(r) = h_p(−r), m.
    pub h_p_m: f64,
    /// Copper job: the face along −r pressed into copper (gives Δz1).
    pub copper: PlannedJob,
    /// Steel job of −r: the face along +r pressed into steel (gives Δz2).
    pub steel: PlannedJob,
}

/// Plans the job pair of ONE orientation `r_body` (normalised here unless
/// it is a unit vector to 1e-12) of
/// `particle`, paired as `fe::post::build_library` pairs a library
/// orientation: the copper job of r and the steel job of −r, each sized by
/// [`plan_job`] with the rules of [`prepare`]. `h_p_m` is h_p(r), m (pass
/// the manifest's value at a support orientation, else
/// `particle.height_m(r)`); `h_max_m` the manifest's largest height, m.
/// Labels start with `label_prefix`. Hashes: [`planned_job_hash`].
pub fn plan_orientation_pair(
    particle: &Particle,
    r_body: &Vector3<f64>,
    h_p_m: f64,
    h_max_m: f64,
    accuracy: AccuracyLevel,
    force_target_n: f64,
    label_prefix: &str,
) -> PlannedPair {
    // Renormalising a unit vector would change its last bits (and the hash).
    let r = if (r_body.norm() - 1.0).abs() > 1e-12 {
        r_body.normalize()
    } else {
        *r_body
    };
    let label = |s: &Vector3<f64>, what: &str| {
        format!(
            "{label_prefix} r=({:+.4},{:+.4},{:+.4}) h_p={:.4} mm {what} {accuracy}",
            s.x,
            s.y,
            s.z,
            h_p_m * 1e3
        )
    };
    let copper = plan_job(
        particle,
        &r,
        h_p_m,
        h_max_m,
        Body::Copper,
        accuracy,
        force_target_n,
        label(&r, "copper"),
    );
    let steel = plan_job(
        particle,
        &(-r),
        h_p_m,
        h_max_m,
        Body::Steel,
        accuracy,
        force_target_n,
        label(&(-r), "steel"),
    );
    PlannedPair {
        r_body: [r.x, r.y, r.z],
        h_p_m,
        copper,
        steel,
    }
}

/// Prepares every job of `particle` (see the module docs) with `backend`
/// and writes the manifest. Existing job folders are rewritten; cached
/// results are untouched and reused by `fe-run` when the hash matches.
pub fn prepare(
    particle: &Particle,
    backend: &dyn Backend,
    opts: &PrepareOptions,
) -> Result<PrepareSummary, FeError> {
    let (set, stats) = support_orientations_with(particle, opts.extra_pairs, &opts.support);
    let report = SimplificationReport::new(&set, &stats, opts.support.persistence);
    prepare_with_report(particle, &set, Some(report), backend, opts)
}

/// [`prepare`] on a given support-orientation set (checked first by
/// [`check_orientation_set`]: an inconsistent set writes nothing); the
/// manifest records no simplification report.
pub fn prepare_with_set(
    particle: &Particle,
    set: &OrientationSet,
    backend: &dyn Backend,
    opts: &PrepareOptions,
) -> Result<PrepareSummary, FeError> {
    prepare_with_report(particle, set, None, backend, opts)
}

/// [`prepare_with_set`] with the report of the persistence simplification
/// that chose `set` ([`SimplificationReport::new`]), recorded as
/// [`Manifest::support_simplification`] and from there in the library's
/// provenance. The report enters no job hash.
pub fn prepare_with_report(
    particle: &Particle,
    set: &OrientationSet,
    simplification: Option<SimplificationReport>,
    backend: &dyn Backend,
    opts: &PrepareOptions,
) -> Result<PrepareSummary, FeError> {
    let t0 = Instant::now();
    let anti = check_orientation_set(set, &particle.name)?;
    if !backend.supports(opts.kinematics) {
        return Err(FeError::Backend(
            crate::fe::backend::BackendError::InvalidJob {
                label: format!("fe-prepare {}", particle.name),
                reason: format!(
                "the {} backend is small strain only: use `--solver dolfinx` for `--kinematics {}`",
                backend.name(),
                opts.kinematics.as_str()
            ),
            },
        ));
    }
    let solver_version = backend.version()?;
    let templates = backend.templates_for(opts.kinematics);
    let r: Vec<Vector3<f64>> = set.orientations.iter().map(|o| o.r_body).collect();
    let orientations: Vec<ManifestOrientation> = set
        .orientations
        .iter()
        .zip(&anti)
        .map(|(o, &a)| ManifestOrientation {
            r_body: [o.r_body.x, o.r_body.y, o.r_body.z],
            alpha: o.alpha,
            beta: o.beta,
            h_p_m: o.h_p_m,
            kind: serde_json::to_value(o.kind)
                .ok()
                .and_then(|v| v.as_str().map(str::to_owned))
                .unwrap_or_else(|| format!("{:?}", o.kind).to_lowercase()),
            antipode: a,
        })
        .collect();

    let folder_solver = match opts.kinematics {
        Kinematics::Small => backend.name().to_string(),
        Kinematics::Finite => format!("{}-finite", backend.name()),
    };
    let mpath = manifest_path(&opts.out_dir, &particle.name, opts.accuracy, &folder_solver);
    let base = Manifest::base_dir(&mpath);
    let results_rel = PathBuf::from("../../../results");

    // Inputs of every job (height fields in parallel: the expensive part).
    struct Planned {
        id: String,
        orientation: usize,
        body: Body,
        input: JobInput,
        hf_half_width_m: f64,
        hf_n: usize,
        capped: bool,
        edge: bool,
    }
    let pairs: Vec<(usize, Body)> = (0..orientations.len())
        .flat_map(|i| Body::ALL.into_iter().map(move |b| (i, b)))
        .collect();
    let planned: Vec<Planned> = pairs
        .par_iter()
        .map(|&(i, body)| {
            let o = &orientations[i];
            let id = format!("o{i:02}-{}", body.tag());
            let label = format!(
                "{} {id} r=({:+.4},{:+.4},{:+.4}) {} h_p={:.4} mm {} {}",
                particle.name,
                o.r_body[0],
                o.r_body[1],
                o.r_body[2],
                o.kind,
                o.h_p_m * 1e3,
                match body {
                    Body::Copper => "copper",
                    Body::Steel => "steel",
                },
                opts.accuracy
            );
            let label = match opts.kinematics {
                Kinematics::Small => label,
                Kinematics::Finite => format!("{label} finite-strain"),
            };
            let mut p = plan_job(
                particle,
                &r[i],
                o.h_p_m,
                set.h_max_m,
                body,
                opts.accuracy,
                opts.force_target_n,
                label,
            );
            if opts.kinematics == Kinematics::Finite {
                use_finite_strain(&mut p.input, particle, &r[i]);
            }
            Planned {
                id,
                orientation: i,
                body,
                input: p.input,
                hf_half_width_m: p.hf_half_width_m,
                hf_n: p.hf_n,
                capped: p.capped,
                edge: p.edge,
            }
        })
        .collect();

    let mut warnings = Vec::new();
    let list = |ids: Vec<&str>| -> String {
        let n = ids.len();
        let mut s = ids.into_iter().take(8).collect::<Vec<_>>().join(", ");
        if n > 8 {
            s.push_str(", …");
        }
        s
    };
    let capped: Vec<&str> = planned
        .iter()
        .filter(|p| p.capped)
        .map(|p| p.id.as_str())
        .collect();
    if !capped.is_empty() {
        warnings.push(format!(
            "{} jobs have their depth limit capped at {MAX_DEPTH_PER_HEIGHT}·h_p ({}): their curves may end below {} N, where the library's grid then ends (fe-run --grid-top max extends them instead)",
            capped.len(),
            list(capped),
            opts.force_target_n
        ));
    }
    let edge: Vec<&str> = planned
        .iter()
        .filter(|p| p.edge)
        .map(|p| p.id.as_str())
        .collect();
    if !edge.is_empty() {
        warnings.push(format!(
            "{} jobs would reach the edge of their height field (the block's top face) at the depth limit ({})",
            edge.len(),
            list(edge)
        ));
    }
    // Job folders in parallel: the dolfinx backend meshes each block with
    // gmsh here, one process per job.
    let jobs: Vec<ManifestJob> = planned
        .into_par_iter()
        .map(|p| -> Result<ManifestJob, FeError> {
            let dir = base.join(&p.id);
            let hash = manifest::job_hash(&JobHashInput::new(
                &p.input,
                backend.name(),
                &solver_version,
                &templates,
            ));
            for f in [crate::fe::run::LOG_FILE, crate::fe::run::RUN_STATUS_FILE] {
                let _ = std::fs::remove_file(dir.join(f));
            }
            let cmds = backend.write_job(&p.input, &dir)?;
            crate::fe::run::write_job_input(&dir, &p.input)?;
            let commands: Vec<JobCommand> = cmds
                .iter()
                .map(|c| JobCommand::from_command(c, &dir))
                .collect();
            let info = serde_json::json!({
                "id": p.id,
                "hash": hash,
                "label": p.input.label,
                "material": p.input.material,
                "mesh": p.input.mesh,
                "control": p.input.control,
                "heightfield_half_width_m": p.hf_half_width_m,
                "heightfield_n": p.hf_n,
                "commands": commands,
            });
            let jp = dir.join("job.json");
            crate::util::atomic_write_json(&jp, &info)
                .map_err(|e| FeError::io("cannot write", &jp, e))?;
            Ok(ManifestJob {
                id: p.id.clone(),
                orientation: p.orientation,
                body: p.body,
                material: p.input.material,
                hash,
                dir: PathBuf::from(&p.id),
                commands,
                mesh: p.input.mesh,
                control: p.input.control,
                heightfield_half_width_m: p.hf_half_width_m,
                heightfield_n: p.hf_n,
            })
        })
        .collect::<Result<_, _>>()?;

    let mut manifest = Manifest {
        format: MANIFEST_FORMAT.into(),
        particle_name: particle.name.clone(),
        particle_hash: particle.hash.clone(),
        accuracy: opts.accuracy.name().into(),
        solver: backend.name().into(),
        kinematics: opts.kinematics,
        solver_version,
        tribo_version: env!("CARGO_PKG_VERSION").into(),
        extra_pairs: opts.extra_pairs,
        h_min_m: set.h_min_m,
        h_max_m: set.h_max_m,
        morse: set.morse,
        orientations,
        jobs,
        results_dir: results_rel,
        prepare_wall_time_s: 0.0,
        support_simplification: simplification,
    };
    manifest.validate(&mpath)?;
    manifest.prepare_wall_time_s = t0.elapsed().as_secs_f64();
    manifest.save(&mpath)?;
    let results_dir = base.join(&manifest.results_dir);
    let cached_jobs = manifest
        .jobs
        .iter()
        .filter(|j| crate::fe::run::load_cached(&results_dir, &j.hash).is_some())
        .count();
    Ok(PrepareSummary {
        manifest_path: mpath,
        manifest,
        cached_jobs,
        warnings,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

/// One FE job of a rigid sphere pressed into a block (docs/model.md §1.2), planned
/// as `fe-prepare` plans a particle's job, with the
/// exact sphere instead of a ray-cast mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct SphereJobPlan {
    /// Material, mesh, load control and the sphere's height field.
    pub input: JobInput,
    /// Half-width of the height field, m.
    pub heightfield_half_width_m: f64,
    /// Grid points per side of the height field (odd: the lowest point is a node).
    pub heightfield_n: usize,
}

/// Plans the job of a rigid sphere of radius `radius_m` pressed into a
/// block of `material` at `level` up to `force_target_n`, with the sizing
/// rules of this module: expected contact radius `a` from
/// [`levels::expected_contact_radius_m`] (sphere hint), depth
/// limit from the depth at which the sphere's footprint reaches π a²
/// (times `DEPTH_MARGIN`, capped at `MAX_DEPTH_PER_HEIGHT`·2R), height
/// field over max(`HEIGHTFIELD_MARGIN`·a, `FOOTPRINT_MARGIN`·footprint
/// reach) at most the block's half-width, spacing
/// h_fine/`HEIGHTFIELD_POINTS_PER_H_FINE`. A pure function: the same
/// inputs give the same job and so the same content hash.
pub fn sphere_job_plan(
    radius_m: f64,
    material: Material,
    level: AccuracyLevel,
    force_target_n: f64,
    label: &str,
) -> SphereJobPlan {
    let a = levels::expected_contact_radius_m(
        &material,
        force_target_n,
        ShapeHint::Sphere { radius_m },
    );
    let (mesh0, _) = levels::mesh_and_control(level, &material, a, 1.0, force_target_n);
    let spacing = mesh0.h_fine_m / HEIGHTFIELD_POINTS_PER_H_FINE;
    let field = |half: f64| {
        let n = heightfield_points(half, spacing);
        (sphere_height_field(radius_m, half, n), n)
    };
    // Pass 1 over the whole lower hemisphere: depth limit.
    let (hf1, _) = field((HEIGHTFIELD_MARGIN * a).max(radius_m));
    let area_m2 = std::f64::consts::PI * a * a;
    let (depth_max_m, _) = depth_limit_m(&hf1, area_m2, MAX_DEPTH_PER_HEIGHT * 2.0 * radius_m);
    // Pass 2 sized to the footprint at the depth limit.
    let reach = footprint_half_extent_m(&hf1, depth_max_m);
    let half = (HEIGHTFIELD_MARGIN * a)
        .max(FOOTPRINT_MARGIN * reach)
        .min(mesh0.half_width_m);
    let (height_field, n) = field(half);
    let (mesh, mut control) =
        levels::mesh_and_control(level, &material, a, depth_max_m, force_target_n);
    control.first_step_m = first_step_m(&height_field, &material);
    SphereJobPlan {
        input: JobInput {
            material,
            mesh,
            control,
            height_field,
            hull_planes: None,
            label: label.to_owned(),
        },
        heightfield_half_width_m: half,
        heightfield_n: n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_finite_strain_job_of_the_example_carries_its_hull_planes_and_bands() {
        let p = Particle::builtin_example();
        let r = Vector3::new(
            0.01658458530161477,
            0.9261645665527394,
            -0.37675475735888186,
        );
        let planned = plan_job(
            &p,
            &r,
            p.height_m(&r),
            4.9e-3,
            Body::Copper,
            AccuracyLevel::Draft,
            5000.0,
            "t".into(),
        );
        assert!(planned.input.hull_planes.is_none() && planned.input.control.mesh_bands == 0);
        let mut fin = planned.input.clone();
        use_finite_strain(&mut fin, &p, &r);
        assert_eq!(fin.control.kinematics, Kinematics::Finite);
        let hp = fin.hull_planes.as_ref().expect("the example is convex");
        assert_eq!(
            hp.smoothing_m,
            fin.mesh.h_fine_m * HULL_SMOOTHING_PER_H_FINE
        );
        assert_eq!(
            fin.control.mesh_bands,
            crate::fe::bands::bands_needed(fin.control.depth_max_m, fin.mesh.h_fine_m)
        );
        assert!(
            fin.control.mesh_bands > 1,
            "a vertex-down job 1.6 mm deep needs bands"
        );
        // everything else is the small-strain job's
        assert_eq!(fin.height_field, planned.input.height_field);
        assert_eq!(fin.mesh, planned.input.mesh);
    }

    #[test]
    fn a_flat_face_starts_at_the_elastic_punch_depth_of_one_newton() {
        let m = Material::copper();
        // a square punch of half-side 0.3 mm in a field of half-width 0.6 mm
        let hf = crate::fe::sphere::flat_punch_height_field(3e-4, 6e-4, 121);
        let d = first_step_m(&hf, &m);
        let n = hf.height_m.iter().filter(|&&h| h <= 1e-9).count() as f64;
        let a = (n * hf.dx_m * hf.dy_m / std::f64::consts::PI).sqrt();
        let f = 2.0 * m.e_pa() / (1.0 - m.nu() * m.nu()) * a * d;
        assert!((f - levels::SMALL_FORCE_N).abs() < 1e-9, "{f} N at {d} m");
        // and far below the deck's default (1/8 of a planned increment)
        assert!(d > 0.0 && d < 1e-7, "{d}");
    }

    #[test]
    fn antipodes_pair_opposite_vectors_and_reject_an_open_set() {
        let r = vec![
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 0.0, -1.0),
            Vector3::new(-1.0, 0.0, 0.0),
        ];
        assert_eq!(antipodes(&r).unwrap(), vec![2, 3, 0, 1]);
        assert!(antipodes(&r[..3]).is_err());
    }

    #[test]
    fn depth_limit_of_a_sphere_matches_the_geometric_cap_depth() {
        // Sphere R = 1 mm: footprint area at depth d is ≈ 2πRd.
        let r = 1e-3;
        let hf = crate::fe::sphere::sphere_height_field(r, 0.5e-3, 201);
        let area = 2.0 * std::f64::consts::PI * r * 20e-6;
        let (d, capped) = depth_limit_m(&hf, area, 1.0);
        assert!(!capped);
        assert!((d / (DEPTH_MARGIN * 20e-6) - 1.0).abs() < 0.05, "{d}");
        let (d, capped) = depth_limit_m(&hf, area, 10e-6);
        assert!(capped && d == 10e-6);
        assert!(edge_in_contact(&hf, 0.2e-3));
        assert!(!edge_in_contact(&hf, 50e-6));
    }

    #[test]
    fn folder_names_are_sanitised() {
        assert_eq!(folder_name("my grain #1"), "my_grain__1");
        assert_eq!(folder_name(""), "particle");
    }
}
