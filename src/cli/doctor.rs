//! `tribo doctor`: which external tools the FE stage finds, their versions,
//! and the exact install command for what is missing.

use clap::Args;
use tribo::toolcheck::{check_all, install_command_for_missing};

/// Arguments of `tribo doctor`.
#[derive(Args, Debug)]
pub struct DoctorArgs {
    /// Exit with an error when something is missing.
    #[arg(long)]
    pub strict: bool,
}

/// Runs `tribo doctor`.
pub fn run(a: DoctorArgs) -> anyhow::Result<()> {
    let st = check_all();
    for s in &st {
        match &s.location {
            Some(loc) => println!(
                "ok       {:<10} {:<12} {}  ({})",
                s.name,
                s.version.as_deref().unwrap_or("-"),
                loc.display(),
                s.purpose
            ),
            None => println!(
                "MISSING  {:<10} {:<12} package {}  ({})",
                s.name, "-", s.apt_package, s.purpose
            ),
        }
    }
    match install_command_for_missing(&st) {
        None => println!("all tools found"),
        Some(cmd) => {
            println!("install what is missing (as root):\n  {cmd}");
            if a.strict {
                anyhow::bail!("missing tools (see above)");
            }
        }
    }
    println!(
        "solver processes: FF_LOADPATH={} LD_LIBRARY_PATH={} OPENBLAS_NUM_THREADS=1",
        tribo::toolcheck::FREEFEM_PLUGIN_DIR,
        tribo::toolcheck::OPENBLAS_DIR
    );
    Ok(())
}
