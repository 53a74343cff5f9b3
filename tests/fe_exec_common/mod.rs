//! The six-orientation rigid sphere manifest (R = 1 mm, draft level, 40 N)
//! shared by the FE execution tests: all copper jobs share one content
//! hash and all steel jobs another, so a batch solves just two jobs.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use tribo::fe::backend::freefem::FreeFem;
use tribo::fe::backend::{Backend, JobInput};
use tribo::fe::levels::{self, AccuracyLevel, ShapeHint};
use tribo::fe::manifest::{
    self, Body, JobCommand, JobHashInput, Manifest, ManifestJob, ManifestOrientation,
    MANIFEST_FORMAT,
};

pub const RADIUS_M: f64 = 1e-3;
pub const FORCE_N: f64 = 40.0;

/// Writes the six-orientation sphere manifest under `root` (as fe-prepare
/// would for a sphere) and returns its path.
pub fn sphere_manifest(root: &Path, backend: &FreeFem) -> PathBuf {
    let version = backend
        .version()
        .expect("FreeFEM and gmsh must be installed");
    let templates = backend.templates();
    let mdir = root.join("solver_decks/sphere/draft-freefem");
    let dirs: [[f64; 3]; 6] = [
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ];
    let mut jobs = Vec::new();
    for (i, _) in dirs.iter().enumerate() {
        for body in Body::ALL {
            let material = body.material();
            let a = levels::expected_contact_radius_m(
                &material,
                FORCE_N,
                ShapeHint::Sphere { radius_m: RADIUS_M },
            );
            let (mesh0, _) =
                levels::mesh_and_control(AccuracyLevel::Draft, &material, a, 1.0, FORCE_N);
            let half = 1.5 * a;
            let n = tribo::fe::prepare::heightfield_points(half, mesh0.h_fine_m / 4.0);
            let hf = tribo::fe::sphere::sphere_height_field(RADIUS_M, half, n);
            // Fully plastic estimate F = 3σ·2πRd, with a margin.
            let d_est = FORCE_N
                / (3.0
                    * levels::tabor_flow_stress_pa(&material)
                    * 2.0
                    * std::f64::consts::PI
                    * RADIUS_M);
            let (mut mesh, control) =
                levels::mesh_and_control(AccuracyLevel::Draft, &material, a, 2.0 * d_est, FORCE_N);
            // These tests exercise the executors, not the mesh: without the
            // contact cover each job is a short point-graded run, which suits
            // a sphere (its contact grows from the first point).
            mesh.cover_cells = 0;
            let id = format!("o{i:02}-{}", body.tag());
            let input = JobInput {
                material,
                mesh,
                control,
                height_field: hf,
                hull_planes: None,
                label: format!("sphere {id}"),
            };
            let hash = manifest::job_hash(&JobHashInput {
                height_field: &input.height_field,
                hull_planes: &input.hull_planes,
                band_rule: None,
                material: &input.material,
                mesh: &input.mesh,
                control: &input.control,
                backend_name: backend.name(),
                backend_version: &version,
                templates: &templates,
            });
            let dir = mdir.join(&id);
            let cmds = backend.write_job(&input, &dir).unwrap();
            tribo::fe::run::write_job_input(&dir, &input).unwrap();
            jobs.push(ManifestJob {
                id: id.clone(),
                orientation: i,
                body,
                material,
                hash,
                dir: PathBuf::from(&id),
                commands: cmds
                    .iter()
                    .map(|c| JobCommand::from_command(c, &dir))
                    .collect(),
                mesh,
                control,
                heightfield_half_width_m: half,
                heightfield_n: n,
            });
        }
    }
    let m = Manifest {
        format: MANIFEST_FORMAT.into(),
        particle_name: "sphere".into(),
        particle_hash: tribo::util::sha256_hex(b"sphere R=1mm"),
        accuracy: "draft".into(),
        solver: "freefem".into(),
        solver_version: version,
        kinematics: Default::default(),
        tribo_version: "test".into(),
        extra_pairs: 0,
        h_min_m: 2.0 * RADIUS_M,
        h_max_m: 2.0 * RADIUS_M,
        morse: 2,
        orientations: dirs
            .iter()
            .enumerate()
            .map(|(i, r)| ManifestOrientation {
                r_body: *r,
                alpha: 0.0,
                beta: 0.0,
                h_p_m: 2.0 * RADIUS_M,
                kind: "extra".into(),
                antipode: i ^ 1,
            })
            .collect(),
        jobs,
        results_dir: PathBuf::from("../../../results"),
        prepare_wall_time_s: 0.0,
        support_simplification: None,
    };
    let path = mdir.join("manifest.json");
    m.save(&path).unwrap();
    path
}
