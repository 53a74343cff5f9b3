//! Hard cases of the FE stage (issue: "hard cases finish with monotone
//! curves and no failed step"): the copper jobs of the built-in example
//! particle pressed vertex-down, edge-down and face-down (a flat punch with
//! an edge singularity), at the draft level, through the real pipeline
//! (`tribo fe-prepare`, `tribo fe-run`, gmsh + FreeFEM). About 1–2 min.

use std::path::Path;
use std::process::Command;
use tribo::fe::manifest::{Body, Manifest, ManifestJob};

/// Points of the job's height field within `tol_mm` of first contact: few
/// for a vertex, a line for an edge lying flat, an area for a face.
fn points_within(job_dir: &Path, tol_mm: f64) -> usize {
    let text = std::fs::read_to_string(job_dir.join("heightfield.txt")).unwrap();
    let mut it = text.split_whitespace();
    let nx: usize = it.next().unwrap().parse().unwrap();
    let ny: usize = it.next().unwrap().parse().unwrap();
    let values: Vec<f64> = it.skip(4).map(|v| v.parse().unwrap()).collect();
    assert_eq!(values.len(), nx * ny, "height field size in {job_dir:?}");
    values.iter().filter(|&&h| h.abs() < tol_mm).count()
}

fn tribo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tribo"))
}

#[test]
fn example_vertex_edge_and_face_down_finish_monotone_without_failed_steps() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path();
    let st = tribo()
        .args([
            "fe-prepare",
            "--builtin",
            "example",
            "--accuracy",
            "draft",
            "--out",
        ])
        .arg(out)
        .status()
        .unwrap();
    assert!(st.success(), "fe-prepare failed");
    let mpath = out.join("solver_decks/example/draft-freefem/manifest.json");
    let mut m = Manifest::load(&mpath).unwrap();
    let base = Manifest::base_dir(&mpath);

    // (job, points at 1 nm, 1 µm, 10 µm of first contact)
    let copper: Vec<(&ManifestJob, [usize; 3])> = m
        .jobs
        .iter()
        .filter(|j| j.body == Body::Copper)
        .map(|j| {
            let d = base.join(&j.dir);
            (j, [1e-6, 1e-3, 1e-2].map(|t| points_within(&d, t)))
        })
        .collect();
    let kind = |j: &ManifestJob| m.orientations[j.orientation].kind.clone();
    // face-down: the most points exactly at first contact (a flat face)
    let face = copper.iter().max_by_key(|(_, n)| n[0]).unwrap();
    // vertex-down: a maximum whose lower surface is a sharp vertex
    let vertex = copper
        .iter()
        .find(|(j, n)| n[2] == 1 && kind(j) == "max")
        .expect("a vertex-down copper job");
    // edge-down: a saddle touching along a line (many points within 1 µm, not a face)
    let edge = copper
        .iter()
        .filter(|(j, n)| n[0] <= 2 && kind(j) == "saddle")
        .max_by_key(|(_, n)| n[1])
        .expect("an edge-down copper job");
    assert!(face.1[0] > 20, "face-down job touches {:?} points", face.1);
    assert!(edge.1[1] >= 5, "edge-down job touches {:?} points", edge.1);
    let chosen: Vec<(String, &str)> = vec![
        (vertex.0.id.clone(), "vertex-down"),
        (edge.0.id.clone(), "edge-down"),
        (face.0.id.clone(), "face-down"),
    ];
    m.jobs.retain(|j| chosen.iter().any(|(id, _)| *id == j.id));
    assert_eq!(m.jobs.len(), 3);
    m.save(&mpath).unwrap();

    let results = out.join("results");
    let o = tribo()
        .args([
            "fe-run",
            "--jobs",
            "2",
            "--no-post",
            "--no-progress",
            "--manifest",
        ])
        .arg(&mpath)
        .arg("--results")
        .arg(&results)
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&o.stderr).into_owned() + &String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "fe-run failed:\n{log}");

    for job in &m.jobs {
        let what = chosen.iter().find(|(id, _)| *id == job.id).unwrap().1;
        let r: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(results.join("cache").join(&job.hash).join("result.json"))
                .unwrap_or_else(|e| {
                    panic!("{what} job {} has no cached result: {e}\n{log}", job.id)
                }),
        )
        .unwrap();
        let steps = r["steps"].as_array().unwrap();
        assert!(steps.len() >= 4, "{what}: only {} steps", steps.len());
        let f: Vec<f64> = steps
            .iter()
            .map(|s| s["force_n"].as_f64().unwrap())
            .collect();
        let d: Vec<f64> = steps
            .iter()
            .map(|s| s["depth_m"].as_f64().unwrap())
            .collect();
        let cutbacks: u64 = steps.iter().map(|s| s["cutbacks"].as_u64().unwrap()).sum();
        println!(
            "{what} ({}): {} steps, F_end = {:.0} N at d = {:.3} mm, cutbacks {cutbacks}, stop {}",
            job.id,
            steps.len(),
            f.last().unwrap(),
            d.last().unwrap() * 1e3,
            r["stop_reason"]
        );
        assert!(
            f.windows(2).all(|w| w[1] > w[0]),
            "{what}: force not monotone: {f:?}"
        );
        assert!(
            d.windows(2).all(|w| w[1] > w[0]),
            "{what}: depth not monotone"
        );
        assert_eq!(cutbacks, 0, "{what}: {cutbacks} step cut-backs");
        assert!(
            *f.last().unwrap() >= job.control.force_target_n,
            "{what}: stopped at {} N below the {} N target",
            f.last().unwrap(),
            job.control.force_target_n
        );
    }
}
