//! `tribo doe --executor slurm` against a REAL single-node SLURM on
//! localhost (`scripts/slurm-local start`). The design is tiny: two paper
//! scenes (5 particles, analytic library, coarse topography) × 2 seeds over
//! a short travel.
//!
//! The missing-SLURM error needs no cluster and always runs. The cluster
//! tests (well under a minute each):
//! `scripts/slurm-local start && SLURM_CONF=/tmp/tribo-slurm/slurm.conf
//!  cargo test --release --test doe_slurm -- --ignored --test-threads 1`

mod slurm_common;

use slurm_common::{output, require_cluster, squeue};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tribo::scene::{Effect, Scene};
use tribo::slurm::{BatchState, STATE_FILE};

/// Writes the tiny design's two scene files into `dir`; returns the design argument.
fn tiny_design(dir: &Path) -> String {
    let files: Vec<String> = [2, 11]
        .iter()
        .map(|&k| {
            let mut s = Scene::paper_test(k).unwrap();
            s.operating.n_particles = 5;
            s.topography.resolution_m = 50e-6;
            s.effects.remove(Effect::Plots);
            let p = dir.join(format!("t{k}.toml"));
            std::fs::write(&p, s.to_toml_string()).unwrap();
            p.display().to_string()
        })
        .collect();
    files.join(",")
}

fn doe(design: &str, out: &Path, travel: &str, extra: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_tribo"));
    c.args(["doe", design, "--repeats", "2", "--library", "analytic"])
        .args(["--travel", travel, "--out"])
        .arg(out)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

const SLURM: [&str; 3] = ["--executor", "slurm", "--no-progress"];

#[test]
fn doe_on_slurm_without_slurm_is_one_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let design = tiny_design(tmp.path());
    let empty = tmp.path().join("empty-bin");
    std::fs::create_dir_all(&empty).unwrap();
    let out = tmp.path().join("out");
    let mut c = doe(&design, &out, "0.008", &SLURM);
    c.env("PATH", &empty);
    let (code, text) = output(c);
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("SLURM is not installed here: `sbatch` is not on PATH")
            && text.contains("--executor local"),
        "{text}"
    );
    assert!(!text.contains("panicked"), "{text}");
    assert!(
        !out.join("slurm").exists(),
        "nothing submitted, nothing written"
    );
}

/// The report files that do not hold wall times.
fn report(out: &Path) -> Vec<(String, Vec<u8>)> {
    ["report.md", "doe.json", "doe.csv"]
        .iter()
        .map(|f| (f.to_string(), std::fs::read(out.join(f)).unwrap()))
        .collect()
}

fn state(out: &Path) -> BatchState {
    serde_json::from_str(&std::fs::read_to_string(out.join("slurm").join(STATE_FILE)).unwrap())
        .unwrap()
}

fn run_local(design: &str, out: &Path, travel: &str) {
    let (code, text) = output(doe(design, out, travel, &["--jobs", "2"]));
    assert_eq!(code, Some(0), "local: {text}");
}

/// The quick one: the same design through the local executor and through
/// SLURM gives the same report, byte for byte (same seeds, same numbers);
/// a second call finds every record and runs nothing.
#[test]
#[ignore]
fn slurm_quick_doe_report_equals_the_local_one() {
    require_cluster();
    let tmp = tempfile::tempdir_in("/tmp").unwrap();
    let root = tmp.path().canonicalize().unwrap();
    let design = tiny_design(&root);
    let (local, sl) = (root.join("local"), root.join("slurm"));
    run_local(&design, &local, "0.008");
    let (code, text) = output(doe(
        &design,
        &sl,
        "0.008",
        &[&SLURM[..], &["--max-parallel", "2", "--time", "00:10:00"]].concat(),
    ));
    assert_eq!(code, Some(0), "slurm: {text}");
    assert!(
        text.contains("0 runs had a record, 4 ran on SLURM (4 succeeded, 0 failed"),
        "{text}"
    );
    assert_eq!(report(&local), report(&sl));
    let md = std::fs::read_to_string(sl.join("report.md")).unwrap();
    assert!(md.contains("paper-test-02") && md.contains("paper-test-11"));
    for r in ["paper-test-02/seed-1", "paper-test-11/seed-2"] {
        assert!(
            sl.join("runs").join(r).join("topography.json").is_file(),
            "{r}"
        );
    }
    let before = state(&sl);
    let (code, text) = output(doe(&design, &sl, "0.008", &SLURM));
    assert_eq!(code, Some(0), "{text}");
    assert!(
        text.contains("4 runs had a record, 0 ran on SLURM") && text.contains("arrays none"),
        "{text}"
    );
    assert_eq!(state(&sl), before, "nothing submitted again");
    assert_eq!(report(&local), report(&sl));
}

/// tribo killed (kill -9) right after submitting, then a queued task
/// cancelled with scancel: the next call resubmits the cancelled run only,
/// follows the others without resubmitting them, and writes the same
/// report as the local executor.
#[test]
#[ignore]
fn slurm_doe_killed_tribo_and_scancel_lose_nothing() {
    require_cluster();
    let tmp = tempfile::tempdir_in("/tmp").unwrap();
    let root = tmp.path().canonicalize().unwrap();
    let design = tiny_design(&root);
    let (local, sl) = (root.join("local"), root.join("slurm"));
    run_local(&design, &local, "0.02");
    let args = [&SLURM[..], &["--max-parallel", "1"]].concat();
    let mut child = doe(&design, &sl, "0.02", &args).spawn().unwrap();
    let t0 = Instant::now();
    let array = loop {
        assert!(t0.elapsed().as_secs() < 60, "nothing was submitted");
        let p = sl.join("slurm").join(STATE_FILE);
        if let Some(s) = std::fs::read_to_string(&p)
            .ok()
            .and_then(|t| serde_json::from_str::<BatchState>(&t).ok())
            .and_then(|st| st.submissions.first().cloned())
        {
            break s.array_id;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    child.kill().unwrap();
    child.wait().unwrap();
    // Task 3 waits behind the %1 limit: cancel it before it starts.
    let st = Command::new("scancel")
        .arg(format!("{array}_3"))
        .status()
        .unwrap();
    assert!(st.success());
    let in_q = |i: usize| {
        squeue().iter().any(|(id, _)| {
            id == &format!("{array}_{i}")
                || id.strip_prefix(&format!("{array}_[")).is_some_and(|r| {
                    let r = r.trim_end_matches(']').split('%').next().unwrap_or("");
                    r.split(',').any(|p| match p.split_once('-') {
                        Some((a, b)) => {
                            (a.parse::<usize>().unwrap()..=b.parse().unwrap()).contains(&i)
                        }
                        None => p.parse() == Ok(i),
                    })
                })
        })
    };
    let t1 = Instant::now();
    while in_q(3) {
        assert!(t1.elapsed().as_secs() < 30, "scancel did not take");
        std::thread::sleep(Duration::from_millis(50));
    }
    let record3 = sl.join("slurm/records/paper-test-11/seed-2.toml");
    assert!(!record3.exists(), "task 3 ran before it was cancelled");
    let (code, text) = output(doe(&design, &sl, "0.02", &args));
    assert_eq!(code, Some(0), "{text}");
    assert!(
        text.contains("continuing the SLURM batch of this design"),
        "{text}"
    );
    assert!(text.contains("ended without a verified result"), "{text}");
    let st = state(&sl);
    assert_eq!(st.submits_of(3), 2, "{st:?}");
    for i in 0..3 {
        assert_eq!(st.submits_of(i), 1, "task {i} was submitted again: {st:?}");
    }
    assert!(record3.is_file());
    assert_eq!(report(&local), report(&sl));
}

/// A task that keeps failing on the node (here its set-up lines exit 3
/// for task 1) is submitted `--max-submits` times, then reported with its
/// SLURM log tail; the other runs still make the report, and tribo exits 1.
#[test]
#[ignore]
fn slurm_doe_persistent_failure_is_reported_with_its_log() {
    require_cluster();
    let tmp = tempfile::tempdir_in("/tmp").unwrap();
    let root = tmp.path().canonicalize().unwrap();
    let design = tiny_design(&root);
    let sl: PathBuf = root.join("slurm");
    let setup =
        r#"if [ "$SLURM_ARRAY_TASK_ID" = 1 ]; then echo "node set-up broken" >&2; exit 3; fi"#;
    let (code, text) = output(doe(
        &design,
        &sl,
        "0.008",
        &[
            &SLURM[..],
            &[
                "--max-parallel",
                "2",
                "--max-submits",
                "2",
                "--slurm-setup",
                setup,
            ],
        ]
        .concat(),
    ));
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("FAILED 2 times; giving up"), "{text}");
    assert!(text.contains("1 of 4 runs failed"), "{text}");
    assert_eq!(state(&sl).submits_of(1), 2);
    let md = std::fs::read_to_string(sl.join("report.md")).unwrap();
    assert!(md.contains("node set-up broken"), "{md}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sl.join("doe.json")).unwrap()).unwrap();
    let f = &json["failures"][0];
    assert_eq!(
        (f["scene"].as_str(), f["seed"].as_u64()),
        (Some("paper-test-02"), Some(2))
    );
    assert_eq!(json["runs"].as_array().map(|r| r.len()), Some(3), "{json}");
}
