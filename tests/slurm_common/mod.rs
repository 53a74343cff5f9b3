//! Helpers of the tests against a real SLURM (`scripts/slurm-local start`).

use std::process::Command;

/// Exit code and stdout + stderr of a command.
pub fn output(mut c: Command) -> (Option<i32>, String) {
    let o = c.output().unwrap();
    (
        o.status.code(),
        format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        ),
    )
}

/// Fails the test with what to start when no cluster answers.
pub fn require_cluster() {
    let ok = Command::new("sinfo")
        .args(["-h", "-o", "%T"])
        .output()
        .map(|o| o.status.success() && !o.stdout.is_empty())
        .unwrap_or(false);
    assert!(
        ok,
        "no SLURM cluster answers: run `scripts/slurm-local start` and export SLURM_CONF=/tmp/tribo-slurm/slurm.conf"
    );
}

/// Every queued task: (`<array>_<index>` or a pending range, state code).
pub fn squeue() -> Vec<(String, String)> {
    let o = Command::new("squeue")
        .args(["-h", "-r", "-o", "%i|%t"])
        .output()
        .unwrap();
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| l.split_once('|').map(|(a, b)| (a.to_owned(), b.to_owned())))
        .collect()
}
