//! The `tribo` command line: parse, call one stage, print.

use clap::{Parser, Subcommand};

/// Hard non-spherical particles in tribological three-body systems.
#[derive(Parser)]
#[command(name = "tribo", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {}
}
