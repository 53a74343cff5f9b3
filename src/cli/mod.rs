//! Subcommands of the `tribo` binary, one module each.

pub mod accuracy;
pub mod doctor;
pub mod doe;
pub mod fe_prepare;
pub mod fe_run;
pub mod particle;
pub mod run;
pub mod simulate;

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
