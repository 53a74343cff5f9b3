//! `tribo fe-run --executor slurm` against a REAL single-node SLURM on
//! localhost (munged, slurmctld, slurmd from Debian), started by
//! `scripts/slurm-local start`, which prints the SLURM_CONF to export.
//! The jobs are the real two-job sphere manifest of `fe_exec_common`
//! (gmsh + FreeFEM, draft level).
//!
//! Not-installed / not-running errors need no cluster and always run. The
//! cluster tests (about 1 and 2 minutes):
//! `scripts/slurm-local start && SLURM_CONF=/tmp/tribo-slurm/slurm.conf
//!  cargo test --release --test fe_slurm -- --ignored --test-threads 1`

mod fe_exec_common;
mod slurm_common;

use slurm_common::{output, require_cluster, squeue};

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tribo::fe::backend::freefem::FreeFem;
use tribo::fe::manifest::Manifest;
use tribo::fe::slurm::{BatchState, BATCH_DIR, STATE_FILE};

fn fe_run(args: &[&str], manifest: &Path, results: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_tribo"));
    c.args(["fe-run", "--no-progress"])
        .args(args)
        .arg("--manifest")
        .arg(manifest)
        .arg("--results")
        .arg(results)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

/// The manifest of the FE tests (no solver needed to load it).
fn script_manifest(root: &Path) -> std::path::PathBuf {
    fe_exec_common::sphere_manifest(root, &FreeFem::default())
}

#[test]
fn slurm_missing_or_not_running_is_one_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let m = script_manifest(tmp.path());
    let results = tmp.path().join("results");
    // Not installed: no sbatch on PATH.
    let empty = tmp.path().join("empty-bin");
    std::fs::create_dir_all(&empty).unwrap();
    let mut c = fe_run(&["--executor", "slurm"], &m, &results);
    c.env("PATH", &empty);
    let (code, text) = output(c);
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("SLURM is not installed here: `sbatch` is not on PATH")
            && text.contains("apt-get install slurm-client"),
        "{text}"
    );
    if tribo::fe::run::find_program("sbatch").is_none() {
        return; // the not-running case needs the client programs
    }
    // Not running: a configuration whose controller nobody serves.
    let conf = tmp.path().join("slurm.conf");
    std::fs::write(
        &conf,
        "ClusterName=none\nSlurmctldHost=localhost(127.0.0.1)\nSlurmctldPort=9\nAuthType=auth/none\nNodeName=localhost CPUs=1 State=UNKNOWN\nPartitionName=p Nodes=localhost Default=YES\n",
    )
    .unwrap();
    let mut c = fe_run(&["--executor", "slurm"], &m, &results);
    c.env("SLURM_CONF", &conf);
    let (code, text) = output(c);
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("SLURM is not running or not reachable")
            && text.contains("scripts/slurm-local start"),
        "{text}"
    );
    assert!(!text.contains("panicked"), "{text}");
}

/// The library's curves, without provenance (which records wall times).
fn curves(lib: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(lib).unwrap()).unwrap();
    v.as_object_mut().unwrap().remove("provenance");
    v
}

fn cached_steps(m: &Manifest, results: &Path) -> Vec<String> {
    m.jobs
        .iter()
        .map(|j| {
            let r = tribo::fe::run::load_cached(results, &j.hash)
                .unwrap_or_else(|| panic!("job {} has no result", j.id));
            serde_json::to_string(&r.steps).unwrap()
        })
        .collect()
}

/// The quick one: the same manifest through the local executor and
/// through SLURM gives the same library, bit for bit.
#[test]
#[ignore]
fn slurm_quick_library_equals_the_local_one_bit_for_bit() {
    require_cluster();
    let tmp = tempfile::tempdir_in("/tmp").unwrap();
    let root = tmp.path().canonicalize().unwrap();
    let m_local = script_manifest(&root.join("local"));
    let m_slurm = script_manifest(&root.join("slurm"));
    let (rl, rs) = (root.join("local/results"), root.join("slurm/results"));
    let (code, text) = output(fe_run(&["--jobs", "2"], &m_local, &rl));
    assert_eq!(code, Some(0), "local: {text}");
    let (code, text) = output(fe_run(
        &[
            "--executor",
            "slurm",
            "--max-parallel",
            "2",
            "--time",
            "00:10:00",
        ],
        &m_slurm,
        &rs,
    ));
    assert_eq!(code, Some(0), "slurm: {text}");
    assert!(
        text.contains("0 cached, 2 ran on SLURM (2 succeeded, 0 failed"),
        "{text}"
    );
    let lib = "sphere/draft-freefem/library.json";
    assert_eq!(curves(&rl.join(lib)), curves(&rs.join(lib)));
    let m = Manifest::load(&m_slurm).unwrap();
    assert_eq!(cached_steps(&m, &rl), cached_steps(&m, &rs));
    // A second call finds everything cached and submits nothing.
    let (code, text) = output(fe_run(&["--executor", "slurm"], &m_slurm, &rs));
    assert_eq!(code, Some(0), "{text}");
    assert!(
        text.contains("arrays none") || text.contains("ran on SLURM (0 succeeded"),
        "{text}"
    );
}

/// tribo killed (kill -9) while its tasks run, then a running task
/// cancelled with scancel: the next call resubmits the cancelled task
/// only, follows the one still in flight without resubmitting it, and
/// ends with every result and the library.
#[test]
#[ignore]
fn slurm_scancel_and_a_killed_tribo_lose_nothing() {
    require_cluster();
    let tmp = tempfile::tempdir_in("/tmp").unwrap();
    let root = tmp.path().canonicalize().unwrap();
    let mpath = script_manifest(&root);
    let results = root.join("results");
    let state_path = Manifest::base_dir(&mpath).join(BATCH_DIR).join(STATE_FILE);
    let args = [
        "--executor",
        "slurm",
        "--max-parallel",
        "1",
        "--max-submits",
        "3",
    ];
    let mut child = fe_run(&args, &mpath, &results).spawn().unwrap();
    let t0 = Instant::now();
    let array = loop {
        assert!(t0.elapsed().as_secs() < 120, "no task started");
        if let Ok(t) = std::fs::read_to_string(&state_path) {
            if let Ok(st) = serde_json::from_str::<BatchState>(&t) {
                if let Some(s) = st.submissions.first() {
                    let running = squeue()
                        .iter()
                        .any(|(id, stt)| id == &format!("{}_0", s.array_id) && stt == "R");
                    if running {
                        break s.array_id.clone();
                    }
                }
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    child.kill().unwrap();
    child.wait().unwrap();
    std::thread::sleep(Duration::from_secs(2));
    // Task 1 still waits behind the %1 limit; cancel the running task 0.
    let st = Command::new("scancel")
        .arg(format!("{array}_0"))
        .status()
        .unwrap();
    assert!(st.success());
    let t1 = Instant::now();
    while squeue().iter().any(|(id, _)| id == &format!("{array}_0")) {
        assert!(t1.elapsed().as_secs() < 60, "scancel did not take");
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(
        squeue()
            .iter()
            .any(|(id, _)| id.starts_with(&format!("{array}_"))),
        "task 1 should still be queued"
    );
    let (code, text) = output(fe_run(&args, &mpath, &results));
    assert_eq!(code, Some(0), "{text}");
    assert!(
        text.contains("found 1 tasks of this batch still in the SLURM queue"),
        "{text}"
    );
    assert!(text.contains("ended without a verified result"), "{text}");
    let st: BatchState =
        serde_json::from_str(&std::fs::read_to_string(&state_path).unwrap()).unwrap();
    assert_eq!(st.tasks.len(), 2);
    assert_eq!(st.submits_of(0), 2, "{st:?}");
    assert_eq!(
        st.submits_of(1),
        1,
        "the task in flight was submitted again: {st:?}"
    );
    let m = Manifest::load(&mpath).unwrap();
    assert_eq!(cached_steps(&m, &results).len(), m.jobs.len());
    assert!(results.join("sphere/draft-freefem/library.json").is_file());
    let states = tribo::fe::run::verify_cache(&m, &results);
    assert!(states
        .iter()
        .all(|(_, s)| *s == tribo::fe::run::EntryState::Good));
}
