//! RUNNER TESTS of the FE pipeline (`tribo::fe::run`): parallelism, time
//! limit, failure isolation, cache and resume, solver environment.
//!
//! The jobs here are small shell scripts that sleep and write a per-step
//! CSV in the backends' format, staged by a test [`run::JobSource`] (the
//! command-line tool only ever runs its solver backends). They test the
//! *runner* (processes, logs, attempts, cache), not any physics; no result
//! of theirs is ever used as an FE curve.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tribo::fe::job::{Control, MeshSpec, StepRecord};
use tribo::fe::manifest::{
    Body, JobCommand, Manifest, ManifestJob, ManifestOrientation, MANIFEST_FORMAT,
};
use tribo::fe::run::{
    self, BatchOptions, CachedResult, CommandsEnded, JobOutcome, RunnerOptions, RESULT_FORMAT,
};

const HEADER: &str = "step,d_mm,F_N,area_mm2,newton_its,cutbacks";

/// A script that writes `n` steps of a fake curve with `sleep_s` between
/// them (the last at the depth limit 0.04 mm and the force target
/// 1600 N), logs start/end times in its attempt folder and appends to
/// `runs.txt` in its job folder.
fn steps_script(n: usize, sleep_s: f64) -> String {
    let mut s = String::from("date +%s.%N > start.txt\necho run >> ../runs.txt\n");
    s.push_str(&format!("echo {HEADER} > steps.csv\n"));
    for k in 1..=n {
        let x = k as f64 / n as f64;
        s.push_str(&format!(
            "sleep {sleep_s}\necho {k},{:.4},{:.1},0.01,4,0 >> steps.csv\n",
            0.04 * x,
            1600.0 * x * x
        ));
    }
    s.push_str("echo $OPENBLAS_NUM_THREADS $OMP_NUM_THREADS $LD_LIBRARY_PATH > env.txt\n");
    s.push_str("date +%s.%N > end.txt\n");
    s
}

fn orientation(r: [f64; 3], antipode: usize) -> ManifestOrientation {
    ManifestOrientation {
        r_body: r,
        alpha: 0.0,
        beta: 0.0,
        h_p_m: 2e-3,
        kind: "max".into(),
        antipode,
    }
}

/// A manifest under `root` whose four jobs run `scripts[k]` with `sh`.
fn script_manifest(root: &Path, scripts: &[String]) -> (Manifest, PathBuf) {
    let mesh = MeshSpec {
        half_width_m: 1e-3,
        depth_m: 1e-3,
        h_fine_m: 1e-5,
        grading: 0.3,
        h_max_m: 1e-4,
        cover_cells: 0,
    };
    let control = Control {
        force_target_n: 100.0 * 16.0,
        depth_max_m: 4e-5,
        n_steps: 4,
        penalty_factor: 10.0,
        newton_rtol: 1e-8,
        max_newton_its: 20,
        max_cutbacks: 4,
        kinematics: Default::default(),
        first_step_m: 0.0,
        max_step_per_depth: 0.0,
        mesh_bands: 0,
    };
    let mdir = root.join("solver_decks/test/draft-script");
    let mut jobs = Vec::new();
    for (k, script) in scripts.iter().enumerate() {
        let (o, body) = (k / 2, Body::ALL[k % 2]);
        let id = format!("o{o:02}-{}", body.tag());
        let dir = mdir.join(&id);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("job.sh"), script).unwrap();
        jobs.push(ManifestJob {
            id: id.clone(),
            orientation: o,
            body,
            material: body.material(),
            hash: tribo::util::sha256_hex(format!("{}{id}{script}", root.display()).as_bytes()),
            dir: PathBuf::from(&id),
            commands: vec![JobCommand {
                program: "sh".into(),
                args: vec!["job.sh".into()],
                env: BTreeMap::new(),
                cwd: None,
            }],
            mesh,
            control,
            heightfield_half_width_m: 1e-3,
            heightfield_n: 8,
        });
    }
    let m = Manifest {
        format: MANIFEST_FORMAT.into(),
        particle_name: "test".into(),
        particle_hash: "0".repeat(64),
        accuracy: "draft".into(),
        solver: "script".into(),
        solver_version: "sh".into(),
        kinematics: Default::default(),
        tribo_version: "test".into(),
        extra_pairs: 0,
        h_min_m: 2e-3,
        h_max_m: 2e-3,
        morse: 2,
        orientations: vec![
            orientation([0.0, 0.0, 1.0], 1),
            orientation([0.0, 0.0, -1.0], 0),
        ],
        jobs,
        results_dir: PathBuf::from("../../../results"),
        prepare_wall_time_s: 0.0,
        support_simplification: None,
    };
    let path = mdir.join("manifest.json");
    m.save(&path).unwrap();
    (m, path)
}

/// The test's job source: copies `job.sh` of the job folder into the
/// attempt folder and runs the job's listed command; reads the script's
/// CSV as the result.
struct Script;

impl run::JobSource for Script {
    fn stage(
        &self,
        job: &ManifestJob,
        job_dir: &Path,
        attempt_dir: &Path,
    ) -> Result<Vec<JobCommand>, String> {
        std::fs::copy(job_dir.join("job.sh"), attempt_dir.join("job.sh"))
            .map_err(|e| e.to_string())?;
        Ok(job.commands.clone())
    }

    fn read(
        &self,
        job: &ManifestJob,
        dir: &Path,
        how: &CommandsEnded,
    ) -> Result<CachedResult, String> {
        read_steps(job, dir, how)
    }
}

/// Reads the script's CSV (the backends' format, mm and N) as the FE result.
fn read_steps(job: &ManifestJob, dir: &Path, how: &CommandsEnded) -> Result<CachedResult, String> {
    if let CommandsEnded::Failed { command, status } = how {
        return Err(format!("`{command}` exited with {status}"));
    }
    let text = std::fs::read_to_string(dir.join("steps.csv")).map_err(|e| e.to_string())?;
    let steps = text
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            StepRecord {
                depth_m: f[1] * 1e-3,
                force_n: f[2],
                area_m2: f[3] * 1e-6,
                newton_its: f[4] as usize,
                cutbacks: f[5] as usize,
            }
        })
        .collect();
    Ok(CachedResult {
        format: RESULT_FORMAT.into(),
        job_id: job.id.clone(),
        hash: job.hash.clone(),
        solver: "script".into(),
        solver_version: "sh".into(),
        steps,
        stop_reason: "force_target".into(),
        dofs: 0,
        solver_wall_s: 0.0,
        solver_cpu_s: 0.0,
        runner_wall_s: 0.0,
        timings: serde_json::Value::Null,
    })
}

fn opts(root: &Path, parallel: usize, limit_s: Option<f64>) -> BatchOptions {
    BatchOptions {
        runner: RunnerOptions {
            parallel,
            time_limit: limit_s.map(Duration::from_secs_f64),
            progress_file: "steps.csv".into(),
            show_progress: false,
            poll: Duration::from_millis(50),
        },
        force: false,
        results_dir: root.join("results"),
    }
}

fn read_f64(p: &Path) -> f64 {
    std::fs::read_to_string(p).unwrap().trim().parse().unwrap()
}

#[test]
fn runner_test_two_jobs_run_at_a_time_and_all_get_cached() {
    let tmp = tempfile::tempdir().unwrap();
    let scripts: Vec<String> = (0..4).map(|_| steps_script(4, 0.15)).collect();
    let (m, path) = script_manifest(tmp.path(), &scripts);
    let t0 = Instant::now();
    let s = run::run_manifest(&m, &path, &opts(tmp.path(), 2, None), &Script).unwrap();
    let wall = t0.elapsed().as_secs_f64();
    assert!(s.failed().is_empty(), "{:?}", s.reports);
    assert_eq!(s.reports.len(), 4);
    // Maximum overlap of the [start, end] intervals is exactly 2.
    let base = Manifest::base_dir(&path);
    let iv: Vec<(f64, f64)> = m
        .jobs
        .iter()
        .map(|j| {
            let d = base.join(&j.dir).join(run::ATTEMPT_DIR);
            (read_f64(&d.join("start.txt")), read_f64(&d.join("end.txt")))
        })
        .collect();
    let max_overlap = iv
        .iter()
        .map(|&(a, _)| iv.iter().filter(|&&(s, e)| s <= a && a < e).count())
        .max()
        .unwrap();
    assert_eq!(max_overlap, 2, "intervals {iv:?}");
    // 4 jobs of ≥ 0.6 s, two at a time: at least 1.2 s (the overlap above
    // shows the parallelism; speed itself is not asserted).
    assert!(wall > 1.2, "wall {wall}");
    let cached = run::collect_cached(&m, &tmp.path().join("results"));
    assert_eq!(cached.len(), 4);
    let r = &cached["o00-cu"];
    assert_eq!(r.steps.len(), 4);
    assert!((r.steps[3].depth_m - 4e-5).abs() < 1e-12 && r.steps[3].force_n == 1600.0);
    assert!(r.runner_wall_s >= 0.6, "runner wall {}", r.runner_wall_s);
    let cache = run::cache_dir(&tmp.path().join("results"), &m.jobs[0].hash);
    for f in ["steps.csv", "result.json", "status.json"] {
        assert!(cache.join(f).is_file(), "{f} missing in the cache");
    }
}

#[test]
fn runner_test_every_command_gets_single_threaded_openblas() {
    let tmp = tempfile::tempdir().unwrap();
    let scripts: Vec<String> = (0..4).map(|_| steps_script(1, 0.0)).collect();
    let (m, path) = script_manifest(tmp.path(), &scripts);
    run::run_manifest(&m, &path, &opts(tmp.path(), 2, None), &Script).unwrap();
    let env =
        std::fs::read_to_string(Manifest::base_dir(&path).join("o01-st/attempt/env.txt")).unwrap();
    assert_eq!(env.trim(), format!("1 1 {}", run::OPENBLAS_DIR));
}

#[test]
fn runner_test_time_limit_kills_the_job_and_its_children_only() {
    let tmp = tempfile::tempdir().unwrap();
    let hang = "sleep 60 &\necho $! > grandchild.pid\necho step,d_mm,F_N,area_mm2,newton_its,cutbacks > steps.csv\nsleep 60\n".to_string();
    let scripts = vec![
        hang,
        steps_script(2, 0.1),
        steps_script(2, 0.1),
        steps_script(2, 0.1),
    ];
    let (m, path) = script_manifest(tmp.path(), &scripts);
    let t0 = Instant::now();
    let s = run::run_manifest(&m, &path, &opts(tmp.path(), 2, Some(1.0)), &Script).unwrap();
    assert!(t0.elapsed().as_secs_f64() < 8.0);
    let rep = s.reports.iter().find(|r| r.id == "o00-cu").unwrap();
    assert!(
        matches!(rep.outcome, JobOutcome::TimedOut { limit_s, .. } if limit_s == 1.0),
        "{rep:?}"
    );
    assert!(rep.wall_s >= 1.0 && rep.wall_s < 3.0, "{}", rep.wall_s);
    assert_eq!(s.failed(), vec!["o00-cu"]);
    // The background grandchild was in the killed process group.
    let pid: u32 =
        read_f64(&Manifest::base_dir(&path).join("o00-cu/attempt/grandchild.pid")) as u32;
    std::thread::sleep(Duration::from_millis(300));
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let state = stat
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .next();
    assert!(
        stat.is_empty() || state == Some("Z"),
        "grandchild {pid} still alive: {stat}"
    );
    let cached = run::collect_cached(&m, &tmp.path().join("results"));
    assert_eq!(cached.len(), 3, "only the timed-out job lacks a result");
    assert!(!cached.contains_key("o00-cu"));
    let status = std::fs::read_to_string(
        Manifest::base_dir(&path)
            .join("o00-cu")
            .join(run::ATTEMPT_DIR)
            .join(run::RUN_STATUS_FILE),
    )
    .unwrap();
    assert!(status.contains("timed_out"), "{status}");
}

#[test]
fn runner_test_a_failed_job_is_reported_with_its_log_and_costs_the_others_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let fail = "echo 'Newton diverged at step 3' >&2\nexit 3\n".to_string();
    let scripts = vec![
        steps_script(2, 0.05),
        steps_script(2, 0.05),
        fail,
        steps_script(2, 0.05),
    ];
    let (m, path) = script_manifest(tmp.path(), &scripts);
    let s = run::run_manifest(&m, &path, &opts(tmp.path(), 2, None), &Script).unwrap();
    assert_eq!(s.failed(), vec!["o01-cu"]);
    let rep = s.reports.iter().find(|r| r.id == "o01-cu").unwrap();
    match &rep.outcome {
        JobOutcome::Failed { reason, log_tail } => {
            assert!(reason.contains("exit status: 3"), "{reason}");
            assert!(log_tail.contains("Newton diverged at step 3"), "{log_tail}");
        }
        o => panic!("expected a failure, got {o:?}"),
    }
    assert_eq!(
        run::collect_cached(&m, &tmp.path().join("results")).len(),
        3
    );
}

#[test]
fn runner_test_resume_skips_complete_results_only_and_force_recomputes() {
    let tmp = tempfile::tempdir().unwrap();
    let scripts: Vec<String> = (0..4).map(|_| steps_script(2, 0.0)).collect();
    let (m, path) = script_manifest(tmp.path(), &scripts);
    let o = opts(tmp.path(), 2, None);
    let runs = |id: &str| {
        std::fs::read_to_string(Manifest::base_dir(&path).join(id).join("runs.txt"))
            .unwrap()
            .lines()
            .count()
    };
    let s = run::run_manifest(&m, &path, &o, &Script).unwrap();
    assert_eq!(s.reports.len(), 4);
    let s = run::run_manifest(&m, &path, &o, &Script).unwrap();
    assert!(s.reports.is_empty());
    assert_eq!(s.cached.len(), 4);
    // A job killed between writing result.json and status.json is incomplete.
    let cache = run::cache_dir(&tmp.path().join("results"), &m.jobs[1].hash);
    std::fs::remove_file(cache.join("status.json")).unwrap();
    let s = run::run_manifest(&m, &path, &o, &Script).unwrap();
    assert_eq!(s.reports.len(), 1);
    assert_eq!(s.reports[0].id, m.jobs[1].id);
    assert_eq!((runs("o00-cu"), runs("o00-st")), (1, 2));
    let mut of = o.clone();
    of.force = true;
    let s = run::run_manifest(&m, &path, &of, &Script).unwrap();
    assert_eq!(s.reports.len(), 4);
    assert_eq!((runs("o00-cu"), runs("o00-st")), (2, 3));
}

#[test]
fn runner_test_a_missing_solver_is_named_with_its_install_command() {
    let tmp = tempfile::tempdir().unwrap();
    let scripts: Vec<String> = (0..4).map(|_| steps_script(1, 0.0)).collect();
    let (mut m, path) = script_manifest(tmp.path(), &scripts);
    m.jobs[2].commands[0].program = "/nonexistent/bin/gmsh".into();
    let e = run::run_manifest(&m, &path, &opts(tmp.path(), 2, None), &Script).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("/nonexistent/bin/gmsh"), "{msg}");
    assert!(msg.contains("o01-cu"), "{msg}");
    assert!(
        msg.contains("apt-get install -y --no-install-recommends gmsh"),
        "{msg}"
    );
    m.jobs[2].commands[0].program = "FreeFem++-definitely-not-here".into();
    let msg = run::run_manifest(&m, &path, &opts(tmp.path(), 2, None), &Script)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("FreeFem++-definitely-not-here") && msg.contains("on PATH"),
        "{msg}"
    );
}

#[test]
fn runner_test_a_second_batch_on_the_same_manifest_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let scripts: Vec<String> = (0..4).map(|_| steps_script(1, 0.8)).collect();
    let (m, path) = script_manifest(tmp.path(), &scripts);
    let o = opts(tmp.path(), 2, None);
    let started = Manifest::base_dir(&path).join("o00-cu/runs.txt");
    std::thread::scope(|s| {
        let first = s.spawn(|| run::run_manifest(&m, &path, &o, &Script));
        let t0 = Instant::now();
        while !started.exists() {
            assert!(t0.elapsed().as_secs() < 20);
            std::thread::sleep(Duration::from_millis(10));
        }
        let e = run::run_manifest(&m, &path, &o, &Script).unwrap_err();
        assert!(e.to_string().contains("another `tribo fe-run`"), "{e}");
        let s1 = first.join().unwrap().unwrap();
        assert!(s1.failed().is_empty());
    });
    // Released with the first batch: a third call may run (all cached now).
    let s3 = run::run_manifest(&m, &path, &o, &Script).unwrap();
    assert_eq!(s3.cached.len(), 4);
}

fn cache_bytes(results: &Path, hash: &str) -> Vec<u8> {
    std::fs::read(run::cache_dir(results, hash).join("result.json")).unwrap()
}

/// A crashing attempt after a good one: outputs of the earlier attempt
/// lying in the job folder are never read, the job is reported failed and
/// the good cache entry stays byte for byte.
#[test]
fn runner_test_a_crash_after_a_good_run_keeps_the_good_entry() {
    let tmp = tempfile::tempdir().unwrap();
    let scripts: Vec<String> = (0..4).map(|_| steps_script(4, 0.0)).collect();
    let (m, path) = script_manifest(tmp.path(), &scripts);
    let results = tmp.path().join("results");
    let s = run::run_manifest(&m, &path, &opts(tmp.path(), 2, None), &Script).unwrap();
    assert!(s.failed().is_empty());
    let good = cache_bytes(&results, &m.jobs[0].hash);
    let base = Manifest::base_dir(&path);
    // The solver now writes one step, then dies; the earlier attempt's
    // complete outputs are copied next to it, where a careless reader
    // would find them.
    let attempt = base.join("o00-cu").join(run::ATTEMPT_DIR);
    for f in ["steps.csv", "start.txt"] {
        std::fs::copy(attempt.join(f), base.join("o00-cu").join(f)).unwrap();
    }
    std::fs::write(
        base.join("o00-cu/job.sh"),
        format!("cp ../steps.csv . 2>/dev/null; echo {HEADER} > steps.csv\necho 1,0.001,3.0,0.01,4,0 >> steps.csv\nkill -9 $$\n"),
    )
    .unwrap();
    let mut o = opts(tmp.path(), 2, None);
    o.force = true;
    let s = run::run_manifest(&m, &path, &o, &Script).unwrap();
    assert_eq!(s.failed(), vec!["o00-cu"]);
    match &s.reports.iter().find(|r| r.id == "o00-cu").unwrap().outcome {
        JobOutcome::Failed { reason, .. } => assert!(reason.contains("exited with"), "{reason}"),
        o => panic!("{o:?}"),
    }
    assert_eq!(cache_bytes(&results, &m.jobs[0].hash), good);
    let states = run::verify_cache(&m, &results);
    assert!(
        states.iter().all(|(_, st)| *st == run::EntryState::Good),
        "{states:?}"
    );
}

/// An attempt that exits 0 but stops short of its stated criterion is
/// rejected by the step checks; the cached result is kept.
#[test]
fn runner_test_a_short_curve_claiming_the_force_target_is_rejected() {
    let tmp = tempfile::tempdir().unwrap();
    let scripts: Vec<String> = (0..4).map(|_| steps_script(4, 0.0)).collect();
    let (m, path) = script_manifest(tmp.path(), &scripts);
    let results = tmp.path().join("results");
    run::run_manifest(&m, &path, &opts(tmp.path(), 2, None), &Script).unwrap();
    let good = cache_bytes(&results, &m.jobs[1].hash);
    let base = Manifest::base_dir(&path);
    std::fs::write(
        base.join("o00-st/job.sh"),
        format!("echo {HEADER} > steps.csv\necho 1,0.001,38.0,0.01,4,0 >> steps.csv\n"),
    )
    .unwrap();
    let mut o = opts(tmp.path(), 1, None);
    o.force = true;
    let s = run::run_manifest(&m, &path, &o, &Script).unwrap();
    assert_eq!(s.failed(), vec!["o00-st"]);
    match &s.reports.iter().find(|r| r.id == "o00-st").unwrap().outcome {
        JobOutcome::Failed { reason, .. } => {
            assert!(
                reason.contains("result rejected") && reason.contains("below the target 1600 N"),
                "{reason}"
            )
        }
        o => panic!("{o:?}"),
    }
    assert_eq!(cache_bytes(&results, &m.jobs[1].hash), good);
}

fn result_with(job: &ManifestJob, forces: &[f64]) -> CachedResult {
    CachedResult {
        format: RESULT_FORMAT.into(),
        job_id: job.id.clone(),
        hash: job.hash.clone(),
        solver: "script".into(),
        solver_version: "sh".into(),
        steps: forces
            .iter()
            .enumerate()
            .map(|(k, &f)| StepRecord {
                depth_m: 1e-5 * (k + 1) as f64,
                force_n: f,
                area_m2: 1e-8,
                newton_its: 3,
                cutbacks: 0,
            })
            .collect(),
        stop_reason: "force_target".into(),
        dofs: 1,
        solver_wall_s: 0.0,
        solver_cpu_s: 0.0,
        runner_wall_s: 0.0,
        timings: serde_json::Value::Null,
    }
}

#[test]
fn runner_test_steps_are_checked_and_a_worse_result_never_replaces_a_better_one() {
    let tmp = tempfile::tempdir().unwrap();
    let (m, _) = script_manifest(tmp.path(), &[steps_script(1, 0.0)]);
    let j = &m.jobs[0];
    let c = &j.control;
    let good = result_with(j, &[400.0, 900.0, 1600.0]);
    assert!(run::verify_result(&good, c).is_ok());
    let e = run::verify_result(&result_with(j, &[400.0, 38.0, 1600.0]), c).unwrap_err();
    assert!(e.contains("not monotone"), "{e}");
    let mut d = good.clone();
    d.steps[2].depth_m = d.steps[1].depth_m;
    assert!(run::verify_result(&d, c)
        .unwrap_err()
        .contains("does not increase"));
    let mut u = good.clone();
    u.stop_reason = "complete".into();
    assert!(run::verify_result(&u, c).unwrap_err().contains("none of"));
    assert!(run::verify_result(&result_with(j, &[]), c).is_err());

    let results = tmp.path().join("results");
    assert!(matches!(
        run::store_cached_checked(&results, &good, None).unwrap(),
        run::Stored::New(_)
    ));
    let worse = result_with(j, &[400.0, 900.0]);
    match run::store_cached_checked(&results, &worse, None).unwrap() {
        run::Stored::KeptExisting { reason, .. } => {
            assert!(reason.contains("1600.0 N"), "{reason}")
        }
        o => panic!("{o:?}"),
    }
    assert_eq!(run::load_cached(&results, &j.hash).unwrap(), good);
    // No staging or moved-aside folder is left behind.
    let left: Vec<_> = std::fs::read_dir(results.join("cache"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert_eq!(left.len(), 1, "{left:?}");
}

#[test]
fn runner_test_verify_reports_bad_and_missing_entries() {
    let tmp = tempfile::tempdir().unwrap();
    let scripts: Vec<String> = (0..4).map(|_| steps_script(4, 0.0)).collect();
    let (m, path) = script_manifest(tmp.path(), &scripts);
    let results = tmp.path().join("results");
    run::run_manifest(&m, &path, &opts(tmp.path(), 2, None), &Script).unwrap();
    // o00-cu: a one-step curve marked complete; o00-st: unfinished; o01-cu: gone.
    let rp = run::cache_dir(&results, &m.jobs[0].hash).join("result.json");
    let mut r: CachedResult = serde_json::from_str(&std::fs::read_to_string(&rp).unwrap()).unwrap();
    r.steps.truncate(1);
    std::fs::write(&rp, serde_json::to_string(&r).unwrap()).unwrap();
    std::fs::remove_file(run::cache_dir(&results, &m.jobs[1].hash).join("status.json")).unwrap();
    run::remove_cached(&results, &m.jobs[2].hash).unwrap();
    let st: BTreeMap<String, run::EntryState> =
        run::verify_cache(&m, &results).into_iter().collect();
    match &st["o00-cu"] {
        run::EntryState::Bad { reason } => assert!(reason.contains("below the target"), "{reason}"),
        o => panic!("{o:?}"),
    }
    assert!(
        matches!(&st["o00-st"], run::EntryState::Bad { reason } if reason.contains("unfinished"))
    );
    assert_eq!(st["o01-cu"], run::EntryState::Missing);
    assert_eq!(st["o01-st"], run::EntryState::Good);
}

#[test]
fn runner_test_manifest_paths_leaving_the_tree_are_rejected() {
    let tmp = tempfile::tempdir().unwrap();
    let (m, path) = script_manifest(tmp.path(), &[steps_script(1, 0.0), steps_script(1, 0.0)]);
    for (dir, results) in [
        ("../../../../outside", "../../../results"),
        ("/tmp/abs-job", "../../../results"),
        ("o00-cu/../../x", "../../../results"),
        ("o00-cu", "/etc"),
        ("o00-cu", "../../../../results"),
    ] {
        let mut bad = m.clone();
        bad.jobs[0].dir = PathBuf::from(dir);
        bad.results_dir = PathBuf::from(results);
        bad.save(&path).unwrap();
        let e = Manifest::load(&path).unwrap_err().to_string();
        assert!(
            e.contains("leaves the prepared tree"),
            "{dir} {results}: {e}"
        );
    }
}

#[test]
fn runner_test_a_stale_lock_of_a_dead_process_is_reported_and_removed_on_a_clean_end() {
    let tmp = tempfile::tempdir().unwrap();
    let lock = tmp.path().join(run::LOCK_FILE);
    // A pid above the kernel's pid_max never exists.
    std::fs::write(&lock, "pid 2147483000").unwrap();
    let l = run::BatchLock::acquire(tmp.path()).unwrap();
    assert_eq!(l.stale_pid, Some(2147483000));
    assert!(!run::process_alive(2147483000));
    assert!(run::process_alive(std::process::id() as i32));
    drop(l);
    assert!(!lock.exists(), "a clean end removes the lock file");
    let l = run::BatchLock::acquire(tmp.path()).unwrap();
    assert_eq!(l.stale_pid, None);
}

#[test]
fn cli_test_time_limits_outside_the_range_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, path) = script_manifest(tmp.path(), &[steps_script(1, 0.0), steps_script(1, 0.0)]);
    for t in ["-1", "nan", "1e30", "0", "inf"] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_tribo"))
            .args(["fe-run", "--no-progress", "--time-limit", t, "--manifest"])
            .arg(&path)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{t}: {err}");
        assert!(err.contains("allowed range 1 … 2592000 s"), "{t}: {err}");
        assert!(!err.contains("panicked"), "{t}: {err}");
    }
}

/// Disk full on the cache: a tiny tmpfs holds the results; once it is
/// full, storing fails, the job is reported failed and the entry stored
/// before stays complete and correct. Needs root (mount):
/// `cargo test --release --test fe_pipeline_runner -- --ignored disk_full`
#[test]
#[ignore]
fn runner_test_disk_full_on_the_cache_stores_nothing_wrong() {
    let tmp = tempfile::tempdir().unwrap();
    let results = tmp.path().join("results");
    std::fs::create_dir_all(&results).unwrap();
    let st = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=256k", "tmpfs"])
        .arg(&results)
        .status()
        .unwrap();
    assert!(st.success(), "mount of a tmpfs failed (needs root)");
    struct Umount(PathBuf);
    impl Drop for Umount {
        fn drop(&mut self) {
            let _ = std::process::Command::new("umount").arg(&self.0).status();
        }
    }
    let _u = Umount(results.clone());
    let scripts: Vec<String> = (0..4).map(|_| steps_script(4, 0.0)).collect();
    let (m, path) = script_manifest(tmp.path(), &scripts);
    let s = run::run_manifest(&m, &path, &opts(tmp.path(), 1, None), &Script).unwrap();
    assert!(s.failed().is_empty());
    let good = cache_bytes(&results, &m.jobs[0].hash);
    // Fill the file system to the last byte.
    let filler = results.join("filler");
    let mut f = std::fs::File::create(&filler).unwrap();
    let block = vec![7u8; 4096];
    while std::io::Write::write_all(&mut f, &block).is_ok() {}
    let _ = std::io::Write::write_all(&mut f, &[7u8]);
    drop(f);
    let mut o = opts(tmp.path(), 1, None);
    o.force = true;
    let s = run::run_manifest(&m, &path, &o, &Script).unwrap();
    assert_eq!(s.failed().len(), 4, "{:?}", s.reports);
    for r in &s.reports {
        match &r.outcome {
            JobOutcome::Failed { reason, .. } => {
                assert!(reason.contains("cannot store"), "{reason}")
            }
            o => panic!("{o:?}"),
        }
    }
    assert_eq!(cache_bytes(&results, &m.jobs[0].hash), good);
    let states = run::verify_cache(&m, &results);
    assert!(
        states.iter().all(|(_, st)| *st == run::EntryState::Good),
        "{states:?}"
    );
    let left: Vec<_> = std::fs::read_dir(results.join("cache"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(left.is_empty(), "staging folders left: {left:?}");
}
