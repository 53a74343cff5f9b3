//! Hard cases of the FE stage, and the two backends cross-validated on them:
//! the jobs of the built-in example particle pressed vertex-down,
//! edge-down and face-down (a flat punch with an edge singularity), at the
//! draft level, into copper and steel, through the real pipeline (`tribo fe-prepare`, `tribo
//! fe-run`) with gmsh + FreeFEM and with gmsh + meshio + dolfinx. Each must
//! finish with a monotone curve, no cut-back, at the force target; the two
//! independent decks must give the same curve (same gmsh mesh), to
//! `FORCE_TARGET_N`. The quick test runs the six cases on dolfinx and
//! cross-checks FreeFEM on the face-down pair, the cheapest (FreeFEM costs
//! about three times the CPU of dolfinx); the ignored tests run all six on
//! both.

use std::path::{Path, PathBuf};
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

/// Force target of the hard cases, N: the small-force end where the
/// dynamics lives and where a sharp vertex is hardest to resolve; it keeps
/// the six job pairs to a few CPU-min at the draft level.
const FORCE_TARGET_N: f64 = 100.0;

fn tribo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tribo"))
}

/// Prepares the example particle's jobs at `level` for `solver` under `out`.
fn prepare(out: &Path, solver: &str, level: &str) -> (PathBuf, Manifest) {
    let st = tribo()
        .args(["fe-prepare", "--builtin", "example", "--accuracy", level])
        .args(["--force-target", &FORCE_TARGET_N.to_string()])
        .args(["--solver", solver, "--out"])
        .arg(out)
        .status()
        .unwrap();
    assert!(st.success(), "fe-prepare --solver {solver} failed");
    let mpath = out.join(format!(
        "solver_decks/example/{level}-{solver}/manifest.json"
    ));
    let m = Manifest::load(&mpath).unwrap();
    (mpath, m)
}

/// Picks the vertex-, edge- and face-down jobs (ids), copper and steel.
fn hard_jobs(mpath: &Path, m: &Manifest) -> Vec<(String, &'static str)> {
    let base = Manifest::base_dir(mpath);
    // (job, points within 1 nm, 1 µm, 10 µm of first contact)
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
    // vertex-down: the maximum whose lower surface is sharpest (fewest
    // points within 10 µm of first contact)
    let vertex = copper
        .iter()
        .filter(|(j, _)| kind(j) == "max")
        .min_by_key(|(_, n)| n[2])
        .expect("a vertex-down copper job");
    // edge-down: a saddle touching along a line (many points within 1 µm, not a face)
    let edge = copper
        .iter()
        .filter(|(j, n)| n[0] <= 2 && kind(j) == "saddle")
        .max_by_key(|(_, n)| n[1])
        .expect("an edge-down copper job");
    assert!(face.1[0] > 20, "face-down job touches {:?} points", face.1);
    assert!(edge.1[1] >= 5, "edge-down job touches {:?} points", edge.1);
    assert!(
        vertex.1[2] < edge.1[2] && vertex.1[2] < face.1[2],
        "vertex {:?} is not sharper than edge {:?} and face {:?}",
        vertex.1,
        edge.1,
        face.1
    );
    // The same faces pressed into steel (same orientation, same height field).
    let steel = |id: &str| id.replace("-cu", "-st");
    vec![
        (vertex.0.id.clone(), "vertex-down copper"),
        (edge.0.id.clone(), "edge-down copper"),
        (face.0.id.clone(), "face-down copper"),
        (steel(&vertex.0.id), "vertex-down steel"),
        (steel(&edge.0.id), "edge-down steel"),
        (steel(&face.0.id), "face-down steel"),
    ]
}

/// Runs only the `chosen` jobs of the manifest; returns (label, depths m, forces N).
fn run_chosen(
    mpath: &Path,
    mut m: Manifest,
    chosen: &[(String, &'static str)],
    results: &Path,
) -> Vec<(&'static str, Vec<f64>, Vec<f64>)> {
    m.jobs.retain(|j| chosen.iter().any(|(id, _)| *id == j.id));
    assert_eq!(m.jobs.len(), chosen.len());
    m.save(mpath).unwrap();
    let o = tribo()
        .args([
            "fe-run",
            "--jobs",
            "2",
            "--no-post",
            "--no-progress",
            "--manifest",
        ])
        .arg(mpath)
        .arg("--results")
        .arg(results)
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&o.stderr).into_owned() + &String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "fe-run failed:\n{log}");
    let mut curves = Vec::new();
    for (id, what) in chosen {
        let job = m.jobs.iter().find(|j| j.id == *id).unwrap();
        let path = results.join("cache").join(&job.hash).join("result.json");
        let text = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("{what} job {id}: no cached result {path:?}: {e}\n{log}"));
        let r: serde_json::Value = serde_json::from_str(&text).unwrap();
        let steps = r["steps"].as_array().unwrap();
        let f: Vec<f64> = steps
            .iter()
            .map(|s| s["force_n"].as_f64().unwrap())
            .collect();
        let d: Vec<f64> = steps
            .iter()
            .map(|s| s["depth_m"].as_f64().unwrap())
            .collect();
        let cutbacks: u64 = steps.iter().map(|s| s["cutbacks"].as_u64().unwrap()).sum();
        // The first, tiny steps of a vertex may touch no contact quadrature
        // point yet (F = 0 exactly); the curve starts at the first force.
        let first = f.iter().position(|&x| x > 0.0).unwrap_or(f.len());
        assert!(
            f[..first].iter().all(|&x| x == 0.0),
            "{what}: negative force"
        );
        let (d, f) = (d[first..].to_vec(), f[first..].to_vec());
        println!(
            "{} {what} ({id}): {} steps, F_end = {:.0} N at d = {:.3} mm, cutbacks {cutbacks}, stop {}",
            m.solver,
            steps.len(),
            f.last().unwrap(),
            d.last().unwrap() * 1e3,
            r["stop_reason"]
        );
        assert!(steps.len() >= 4, "{what}: only {} steps", steps.len());
        assert!(
            f.windows(2).all(|w| w[1] > w[0]),
            "{what}: force not monotone: {f:?}"
        );
        assert!(
            d.windows(2).all(|w| w[1] > w[0]),
            "{what}: depth not monotone"
        );
        // No cut-back at draft level (CI). At standard level dolfinx still
        // cuts steps on the steel vertex while a single contact quadrature
        // point carries the load (F < 30 N; recorded in README), FreeFEM does not.
        if m.accuracy == "draft" || m.solver == "freefem" {
            assert_eq!(cutbacks, 0, "{what}: {cutbacks} step cut-backs");
        } else {
            assert!(cutbacks <= 12, "{what}: {cutbacks} step cut-backs");
        }
        assert!(
            *f.last().unwrap() >= job.control.force_target_n,
            "{what}: stopped at {} N below the {} N target",
            f.last().unwrap(),
            job.control.force_target_n
        );
        curves.push((*what, d, f));
    }
    curves
}

/// Force at depth `x` by linear interpolation of a monotone curve (None outside it).
fn force_at(d: &[f64], f: &[f64], x: f64) -> Option<f64> {
    let i = d.windows(2).position(|w| w[0] <= x && x <= w[1])?;
    let t = (x - d[i]) / (d[i + 1] - d[i]);
    Some(f[i] + t * (f[i + 1] - f[i]))
}

/// Runs the six hard cases on dolfinx at `level`, and those of them whose
/// label starts with one of `freefem_cases` on FreeFEM too; returns (label,
/// worst relative force difference between the backends) per case run on
/// both. The job results go to a fresh folder, or to `$TRIBO_FE_RESULTS`
/// if set (e.g. the project's `results`, so that jobs cached by a library
/// batch of the same level are reused and the new ones kept).
fn cross_validate(level: &str, freefem_cases: &[&str]) -> Vec<(&'static str, f64)> {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path();
    let results = std::env::var_os("TRIBO_FE_RESULTS")
        .map(PathBuf::from)
        .unwrap_or_else(|| out.join("results"));
    let (dx_path, dx) = prepare(out, "dolfinx", level);
    let chosen = hard_jobs(&dx_path, &dx);
    let dx_curves = run_chosen(&dx_path, dx, &chosen, &results);
    let ff_chosen: Vec<_> = chosen
        .iter()
        .filter(|(_, what)| freefem_cases.iter().any(|c| what.starts_with(c)))
        .cloned()
        .collect();
    assert!(
        !ff_chosen.is_empty(),
        "no FreeFEM case among {freefem_cases:?}"
    );
    let (ff_path, ff) = prepare(out, "freefem", level);
    let ff_curves = run_chosen(&ff_path, ff, &ff_chosen, &results);
    let mut worst_by_case = Vec::new();
    for (what, d_ff, f_ff) in &ff_curves {
        let (_, d_dx, f_dx) = dx_curves.iter().find(|c| c.0 == *what).unwrap();
        // Compare at the FreeFEM steps that the dolfinx curve spans.
        let mut worst: f64 = 0.0;
        let mut compared = 0;
        for (&x, &fa) in d_ff.iter().zip(f_ff) {
            if let Some(fb) = force_at(d_dx, f_dx, x) {
                worst = worst.max((fb - fa).abs() / fa);
                compared += 1;
            }
        }
        println!("{level} {what}: FreeFEM vs dolfinx, worst relative force difference {worst:.2e} over {compared} depths");
        assert!(
            compared >= 3,
            "{what}: curves overlap at only {compared} depths"
        );
        worst_by_case.push((*what, worst));
    }
    worst_by_case
}

/// The two decks see the same mesh and the same (P1) indenter, so they
/// must agree far closer than the 2 % asserted here: a wrong tangent, return
/// map or gap in either shows up as a difference of percents.
fn assert_backends_agree(level: &str, freefem_cases: &[&str]) {
    for (what, worst) in cross_validate(level, freefem_cases) {
        assert!(
            worst < 0.02,
            "{level} {what}: backends differ by {:.1} %",
            100.0 * worst
        );
    }
}

/// Every case on both backends, at `level`.
const ALL_CASES: [&str; 3] = ["vertex", "edge", "face"];

#[test]
fn example_vertex_edge_and_face_down_finish_monotone_and_freefem_agrees_face_down() {
    assert_backends_agree("draft", &["face"]);
}

/// All six cases on both backends, at draft and at standard:
/// `cargo test --release --test fe_hard_cases -- --ignored --nocapture`
/// (with `TRIBO_FE_RESULTS=DIR` the results are kept in DIR for a rerun).
#[test]
#[ignore]
fn example_hard_cases_backends_agree_at_draft_level() {
    assert_backends_agree("draft", &ALL_CASES);
}

/// See [`example_hard_cases_backends_agree_at_draft_level`].
#[test]
#[ignore]
fn example_hard_cases_backends_agree_at_standard_level() {
    assert_backends_agree("standard", &ALL_CASES);
}
