//! The `tribo` command line: parse, call one stage, print.

mod cli;

use clap::{Parser, Subcommand};

/// Hard non-spherical particles in tribological three-body systems.
#[derive(Parser)]
#[command(name = "tribo", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Load a particle, find its support orientations, write orientations.json and height-map.png.
    Particle(cli::particle::ParticleArgs),
    /// Check the external FE tools (gmsh, FreeFEM, dolfinx, meshio) and print install commands.
    Doctor(cli::doctor::DoctorArgs),
    /// Prepare FE indentation jobs (height fields, gmsh geometries, solver decks) of a particle.
    FePrepare(cli::fe_prepare::FePrepareArgs),
    /// Run prepared FE jobs (N at a time, cached) and build the curve library.
    FeRun(cli::fe_run::FeRunArgs),
    /// One task of a cluster job array: run one FE job of a manifest (used by `fe-run --executor slurm`).
    #[command(hide = true)]
    FeRunTask(cli::fe_run::FeRunTaskArgs),
    /// Simulate the specimen dynamics on the particles (docs/model.md §2).
    Simulate(cli::simulate::SimulateArgs),
    /// Run a scene file end to end (only the effects it names).
    Run(cli::run::RunArgs),
    /// Run a design of experiments over seeds and write its report.
    Doe(cli::doe::DoeArgs),
    /// One task of a cluster job array: one run of a design (used by `doe --executor slurm`).
    #[command(hide = true)]
    DoeRunTask(cli::doe::DoeRunTaskArgs),
    /// What accuracy costs in time: every knob's error against wall time.
    Accuracy(cli::accuracy::AccuracyArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let r = match cli.command {
        Command::Particle(a) => cli::particle::run(a),
        Command::Doctor(a) => cli::doctor::run(a),
        Command::FePrepare(a) => cli::fe_prepare::run(a),
        Command::FeRun(a) => cli::fe_run::run(a),
        Command::FeRunTask(a) => cli::fe_run::run_task(a),
        Command::Simulate(a) => cli::simulate::run(a),
        Command::Run(a) => cli::run::run(a),
        Command::Doe(a) => cli::doe::run(a),
        Command::DoeRunTask(a) => cli::doe::run_task(a),
        Command::Accuracy(a) => cli::accuracy::run(a),
    };
    match r {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{}", cli::error_report(&e));
            std::process::ExitCode::FAILURE
        }
    }
}
