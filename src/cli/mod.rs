//! Subcommands of the `tribo` binary, one module each.

pub mod accuracy;
pub mod doctor;
pub mod doe;
pub mod fe_prepare;
pub mod fe_run;
pub mod particle;
pub mod run;
pub mod simulate;

/// Where the work runs.
#[derive(Copy, Clone, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExecutorArg {
    /// On this machine, --jobs at a time.
    Local,
    /// As one SLURM job array (sbatch), followed with squeue.
    Slurm,
}

/// The executor and its SLURM settings (`fe-run`, `doe`; docs/cluster.md).
#[derive(clap::Args, Debug)]
pub struct ExecutorArgs {
    /// Where the work runs: here, or one SLURM array task per job or run
    /// (docs/cluster.md).
    #[arg(long, value_enum, default_value = "local")]
    pub executor: ExecutorArg,
    /// SLURM partition (default: the cluster's default partition).
    #[arg(long, value_name = "P")]
    pub partition: Option<String>,
    /// SLURM account to charge.
    #[arg(long, value_name = "A")]
    pub account: Option<String>,
    /// SLURM wall time of one task (e.g. 00:30:00; default: fe-run from the
    /// accuracy level and kinematics, doe 02:00:00; docs/cluster.md).
    #[arg(long, value_name = "T")]
    pub time: Option<String>,
    /// Memory of one SLURM task, MB (default: fe-run from the accuracy level
    /// and kinematics, doe 2000; docs/cluster.md).
    #[arg(long, value_name = "MB")]
    pub mem_per_job: Option<u64>,
    /// SLURM tasks running at the same time.
    #[arg(long, value_name = "N", default_value_t = 32)]
    pub max_parallel: usize,
    /// Submissions of one SLURM task in all before it counts as failed.
    #[arg(long, value_name = "N", default_value_t = 3)]
    pub max_submits: usize,
    /// Shell lines each SLURM task runs first (e.g. "module load freefem gmsh").
    #[arg(long, value_name = "LINES")]
    pub slurm_setup: Option<String>,
}

impl ExecutorArgs {
    /// Whether the work goes to SLURM.
    pub fn is_slurm(&self) -> bool {
        self.executor == ExecutorArg::Slurm
    }

    /// The SLURM options; `time` and `mem_mb` are the caller's defaults.
    pub fn slurm_options(
        &self,
        time: String,
        mem_mb: u64,
        show_progress: bool,
    ) -> anyhow::Result<tribo::slurm::SlurmOptions> {
        if self.max_parallel == 0 {
            anyhow::bail!(
                "--max-parallel 0: at least one task must run at a time (allowed: 1 or more)"
            );
        }
        if self.max_submits == 0 {
            anyhow::bail!(
                "--max-submits 0: every task needs at least one submission (allowed: 1 or more)"
            );
        }
        Ok(tribo::slurm::SlurmOptions {
            partition: self.partition.clone(),
            account: self.account.clone(),
            time: Some(self.time.clone().unwrap_or(time)),
            mem_mb: self.mem_per_job.unwrap_or(mem_mb),
            max_parallel: self.max_parallel,
            max_submits: self.max_submits,
            setup: self.slurm_setup.clone(),
            poll: std::time::Duration::from_secs(2),
            show_progress,
        })
    }
}

/// Length unit of a particle mesh file, the same `--units` flag for every
/// command that reads a mesh.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum LengthUnit {
    /// Metres.
    #[default]
    M,
    /// Millimetres.
    Mm,
    /// Micrometres.
    #[value(alias = "µm")]
    Um,
}

impl LengthUnit {
    /// Metres per file unit.
    pub fn metres(self) -> f64 {
        match self {
            LengthUnit::M => 1.0,
            LengthUnit::Mm => 1e-3,
            LengthUnit::Um => 1e-6,
        }
    }
}

/// Prints every sanity flag of a run to stderr ("warning: …", one line
/// each, prefixed by `label`); with `strict` a run with flags is an error
/// that repeats each flag's message.
pub fn report_sanity(label: &str, messages: &[String], strict: bool) -> anyhow::Result<()> {
    for m in messages {
        eprintln!("warning: {label}: {m}");
    }
    if strict && !messages.is_empty() {
        let mut text = format!(
            "--strict: {label} raised {} sanity flag(s) (recorded in summary.json → sanity):",
            messages.len()
        );
        for m in messages {
            text.push_str("\n  - ");
            text.push_str(m);
        }
        anyhow::bail!(text);
    }
    Ok(())
}

/// The text printed for a failed command: "Error: " and the message, then
/// each cause that adds something (library errors already embed their
/// cause's text, which would otherwise be printed twice).
pub fn error_report(e: &anyhow::Error) -> String {
    let mut out = format!("Error: {e}");
    let mut shown = e.to_string();
    let mut causes = Vec::new();
    for c in e.chain().skip(1) {
        let t = c.to_string();
        if !shown.contains(&t) {
            causes.push(t.clone());
            shown.push_str(&t);
        }
    }
    if !causes.is_empty() {
        out.push_str("\n\nCaused by:");
        for c in causes {
            out.push_str("\n    ");
            out.push_str(&c);
        }
    }
    out
}
