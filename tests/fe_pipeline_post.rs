//! Post-processing of the FE pipeline (`tribo::fe::post`) on synthetic job
//! results from the Hertz model of a rigid sphere on an elastic half-space,
//! F = 4/3 · E/(1−ν²) · √R · Δz^{3/2} (docs/model.md §1.2), with a different sphere
//! radius for every orientation, so that a wrong Eq. 1 pairing (copper at r
//! with steel at −r) shows up as a wrong gap height.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use tribo::fe::error::FeError;
use tribo::fe::job::{Control, Material, MeshSpec, StepRecord};
use tribo::fe::manifest::{
    Body, JobCommand, Manifest, ManifestJob, ManifestOrientation, MANIFEST_FORMAT,
};
use tribo::fe::post::{build_library, GridTop, PostOptions};
use tribo::fe::run::{CachedResult, RESULT_FORMAT};

const DEPTH_STEP_M: f64 = 0.5e-6;
const N_STEPS: usize = 200;

/// Sphere radius of the "face" of orientation i, m.
fn radius_m(i: usize) -> f64 {
    0.5e-3 * (1.0 + 0.25 * i as f64)
}

/// Particle height of orientation i (equal for antipodes 2k, 2k+1), m.
fn h_p_m(i: usize) -> f64 {
    2e-3 + 1e-4 * (i / 2) as f64
}

fn e_star(m: &Material) -> f64 {
    m.e_pa() / (1.0 - m.nu() * m.nu())
}

fn hertz_force_n(m: &Material, r: f64, d: f64) -> f64 {
    4.0 / 3.0 * e_star(m) * r.sqrt() * d.powf(1.5)
}

fn hertz_depth_m(m: &Material, r: f64, f: f64) -> f64 {
    (3.0 * f / (4.0 * e_star(m) * r.sqrt())).powf(2.0 / 3.0)
}

/// ±x, ±y, ±z: orientation 2k and 2k+1 are antipodes.
fn manifest() -> Manifest {
    let dirs = [
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ];
    let orientations = dirs
        .iter()
        .enumerate()
        .map(|(i, r)| ManifestOrientation {
            r_body: *r,
            alpha: 0.0,
            beta: 0.0,
            h_p_m: h_p_m(i),
            kind: if i < 2 { "max" } else { "saddle" }.into(),
            antipode: i ^ 1,
        })
        .collect();
    let mesh = MeshSpec {
        half_width_m: 2e-3,
        depth_m: 2e-3,
        h_fine_m: 2e-5,
        grading: 0.3,
        h_max_m: 3e-4,
        cover_cells: 0,
    };
    let control = Control {
        force_target_n: 5000.0,
        depth_max_m: 1e-4,
        n_steps: N_STEPS,
        penalty_factor: 10.0,
        newton_rtol: 1e-8,
        max_newton_its: 30,
        max_cutbacks: 5,
        kinematics: Default::default(),
        first_step_m: 0.0,
        max_step_per_depth: 0.0,
        mesh_bands: 0,
    };
    let mut jobs = Vec::new();
    for i in 0..6 {
        for body in Body::ALL {
            let id = format!("o{i:02}-{}", body.tag());
            jobs.push(ManifestJob {
                hash: tribo::util::sha256_hex(id.as_bytes()),
                dir: PathBuf::from(&id),
                id,
                orientation: i,
                body,
                material: body.material(),
                commands: vec![JobCommand {
                    program: "true".into(),
                    args: vec![],
                    env: BTreeMap::new(),
                    cwd: None,
                }],
                mesh,
                control,
                heightfield_half_width_m: 1e-3,
                heightfield_n: 8,
            });
        }
    }
    Manifest {
        format: MANIFEST_FORMAT.into(),
        particle_name: "hertz-test".into(),
        particle_hash: "ab".repeat(32),
        accuracy: "draft".into(),
        solver: "analytic-hertz".into(),
        solver_version: "0".into(),
        kinematics: Default::default(),
        tribo_version: "test".into(),
        extra_pairs: 0,
        h_min_m: 2e-3,
        h_max_m: 2.2e-3,
        morse: 2,
        orientations,
        jobs,
        results_dir: PathBuf::from("results"),
        prepare_wall_time_s: 0.0,
        support_simplification: None,
    }
}

/// Hertz steps of job j, with a spurious non-monotone point after step 10
/// (a force drop, as a ring of nodes snapping into contact can cause).
fn results(m: &Manifest) -> BTreeMap<String, CachedResult> {
    m.jobs
        .iter()
        .map(|j| {
            let r = radius_m(j.orientation);
            let mut steps = Vec::new();
            for k in 1..=N_STEPS {
                let d = k as f64 * DEPTH_STEP_M;
                let f = hertz_force_n(&j.material, r, d);
                steps.push(StepRecord {
                    depth_m: d,
                    force_n: f,
                    area_m2: std::f64::consts::PI * r * d,
                    newton_its: 5,
                    cutbacks: 0,
                });
                if k == 10 {
                    steps.push(StepRecord {
                        depth_m: d + 0.3 * DEPTH_STEP_M,
                        force_n: 0.5 * f,
                        area_m2: 0.0,
                        newton_its: 5,
                        cutbacks: 1,
                    });
                }
            }
            let res = CachedResult {
                format: RESULT_FORMAT.into(),
                job_id: j.id.clone(),
                hash: j.hash.clone(),
                solver: "analytic-hertz".into(),
                solver_version: "0".into(),
                steps,
                stop_reason: "depth_limit".into(),
                dofs: 1000,
                solver_wall_s: 2.0,
                solver_cpu_s: 2.0,
                runner_wall_s: 2.5,
                timings: serde_json::Value::Null,
            };
            (j.id.clone(), res)
        })
        .collect()
}

#[test]
fn eq1_pairs_copper_at_r_with_steel_at_minus_r_and_reproduces_hertz() {
    let m = manifest();
    let res = results(&m);
    let lib = build_library(
        &m,
        Path::new("manifest.json"),
        &res,
        &PostOptions::default(),
    )
    .unwrap();
    assert_eq!(lib.provenance.source, "fe");
    assert_eq!(lib.orientations.len(), 6);
    assert_eq!(lib.force_grid_n[0], 0.0);
    // Common grid top: the smallest final force, that of copper at the smallest radius.
    let f_top = hertz_force_n(
        &Material::copper(),
        radius_m(0),
        N_STEPS as f64 * DEPTH_STEP_M,
    );
    assert!((lib.force_grid_n.last().unwrap() / f_top - 1.0).abs() < 1e-12);
    assert!(lib.provenance.details["extrapolated"]
        .as_array()
        .unwrap()
        .is_empty());
    let (cu, st) = (Material::copper(), Material::steel_16mncr5());
    for (i, o) in lib.orientations.iter().enumerate() {
        assert_eq!(o.h_p_m, h_p_m(i));
        let anti = i ^ 1;
        for (k, &f) in lib.force_grid_n.iter().enumerate() {
            let dz1 = hertz_depth_m(&cu, radius_m(i), f);
            let dz2 = hertz_depth_m(&st, radius_m(anti), f);
            // Linear interpolation between steps: each depth within one step.
            assert!((o.dz1_m[k] - dz1).abs() <= DEPTH_STEP_M, "o{i} k{k}");
            assert!((o.dz2_m[k] - dz2).abs() <= DEPTH_STEP_M, "o{i} k{k}");
            let h = h_p_m(i) - dz1 - dz2;
            assert!((o.h_m[k] - h).abs() <= 2.0 * DEPTH_STEP_M, "o{i} k{k}");
            assert_eq!(o.h_m[k], o.h_p_m - o.dz1_m[k] - o.dz2_m[k]);
            if f > 0.1 * f_top {
                let rel = ((o.h_p_m - o.h_m[k]) / (dz1 + dz2) - 1.0).abs();
                assert!(rel < 2e-3, "o{i} F={f}: relative error {rel}");
            }
        }
        // The pairing is not symmetric: dz2 of orientation i is the steel
        // curve of its antipode, distinguishable from its own radius.
        let k = lib.force_grid_n.len() - 1;
        let f = lib.force_grid_n[k];
        let wrong = hertz_depth_m(&st, radius_m(i), f);
        let right = hertz_depth_m(&st, radius_m(anti), f);
        assert!((o.dz2_m[k] - right).abs() < 0.2 * (wrong - right).abs());
    }
    let jobs = lib.provenance.details["jobs"].as_array().unwrap();
    assert_eq!(jobs.len(), 12);
    // The spurious point is filtered out.
    assert!(jobs
        .iter()
        .all(|j| j["steps_raw"] == N_STEPS + 1 && j["steps_kept"] == N_STEPS));
    assert_eq!(lib.provenance.wall_time_s, 12.0 * 2.5);
}

#[test]
fn missing_results_are_named_and_partial_drops_the_whole_antipodal_pair() {
    let m = manifest();
    let mut res = results(&m);
    res.remove("o03-st");
    let e = build_library(&m, Path::new("m.json"), &res, &PostOptions::default()).unwrap_err();
    assert!(
        matches!(&e, FeError::MissingResults { missing, total: 12, .. } if missing == &["o03-st".to_string()])
    );
    assert!(e.to_string().contains("o03-st") && e.to_string().contains("--partial"));
    let opts = PostOptions {
        partial: true,
        ..PostOptions::default()
    };
    let lib = build_library(&m, Path::new("m.json"), &res, &opts).unwrap();
    // o03-st serves orientation 2 (steel at −r_2 = r_3): both 2 and 3 go.
    let kept: Vec<[f64; 3]> = lib.orientations.iter().map(|o| o.r_body).collect();
    assert_eq!(kept.len(), 4);
    assert!(!kept.contains(&[0.0, 1.0, 0.0]) && !kept.contains(&[0.0, -1.0, 0.0]));
    assert_eq!(
        lib.provenance.details["orientations_left_out"],
        serde_json::json!([2, 3])
    );
}

#[test]
fn grid_to_the_largest_force_marks_every_extended_point() {
    let m = manifest();
    let res = results(&m);
    let opts = PostOptions {
        grid_top: GridTop::Max,
        ..PostOptions::default()
    };
    let lib = build_library(&m, Path::new("m.json"), &res, &opts).unwrap();
    let f_top = hertz_force_n(
        &Material::steel_16mncr5(),
        radius_m(5),
        N_STEPS as f64 * DEPTH_STEP_M,
    );
    assert!((lib.force_grid_n.last().unwrap() / f_top - 1.0).abs() < 1e-12);
    let ext = lib.provenance.details["extrapolated"].as_array().unwrap();
    // Every job but the one reaching f_top is extended at the last grid point.
    let at_top = ext
        .iter()
        .filter(|e| e["force_n"].as_f64() == lib.force_grid_n.last().copied())
        .count();
    assert_eq!(at_top, 2 * 6 - 1);
    for e in ext {
        assert!(e["force_n"].as_f64().unwrap() > e["last_point_force_n"].as_f64().unwrap());
    }
}
