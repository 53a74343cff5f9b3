//! `tribo simulate`: the dynamics model (docs/model.md §2) on a curve library.

use anyhow::{bail, Context};
use clap::Args;
use std::path::{Path, PathBuf};
use tribo::curves::{analytic, eval::CurveTable, CurveLibrary};
use tribo::dynamics::{output, simulate, SimConfig};

/// Default library shipped with the project.
const DEFAULT_LIBRARY: &str = "results/example-particle/library.json";

/// Arguments of `tribo simulate`.
#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// Number of particles n_p [default: 30].
    #[arg(long = "np")]
    pub n_particles: Option<usize>,
    /// Disc velocity under the specimen centre v_T, m/s [default: 0.12].
    #[arg(long = "vt")]
    pub v_t_m_per_s: Option<f64>,
    /// Dead-weight load F_g, N [default: 300].
    #[arg(long = "fg")]
    pub f_g_n: Option<f64>,
    /// Disc travel under the specimen centre s, m; simulated time = s / v_T
    /// [default: 0.5].
    #[arg(long = "travel")]
    pub travel_m: Option<f64>,
    /// Random seed of the initial and re-entry particle states [default: 1].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Relative integrator tolerance; the absolute tolerances are rtol times
    /// 1 mm (z2), 0.3 m/s (ż2), m2·0.3 m/s (∫F_N dt) and 1 rad (rolling
    /// angles) [default: 1e-5].
    #[arg(long)]
    pub rtol: Option<f64>,
    /// Spacing of the output times, s [default: 2e-4].
    #[arg(long = "output-dt")]
    pub output_dt_s: Option<f64>,
    /// Travel excluded from the statistics and the topography at the start
    /// (settling), m [default: 0].
    #[arg(long = "settle")]
    pub settle_travel_m: Option<f64>,
    /// Curve library (JSON) [default: results/example-particle/library.json,
    /// the shipped FE library of the built-in example particle].
    #[arg(long)]
    pub library: Option<PathBuf>,
    /// Use an ANALYTIC library instead of FE results: `ellipsoid` (semi-axes
    /// 1.06, 1.6, 2.45 mm, the example particle's extreme widths) or the path
    /// of a particle mesh (STL/OBJ; its support orientations, Hertz + plastic
    /// cap; coordinates in `--units`). Written to OUT/analytic-library.json
    /// and labelled in the summary.
    #[arg(long = "analytic-library", conflicts_with = "library")]
    pub analytic_library: Option<String>,
    /// Length unit of the mesh file of `--analytic-library`.
    #[arg(long, value_enum, default_value = "m")]
    pub units: super::LengthUnit,
    /// Dynamics parameters as a JSON object, in the form of the `config`
    /// object of a run's summary.json (SI, unit in every key name); a
    /// missing field takes its default (docs/model.md §2); the other
    /// options override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Switch effects off (comma separated): load_unload_weighting, rolling,
    /// chamfers, inlet_restraint, reentry_redraw, initial_overlap_redraw,
    /// particle_histories [default: all on].
    #[arg(long = "disable", value_delimiter = ',')]
    pub disable: Vec<String>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace tribo's earlier results in the output folder (other files
    /// there are kept); without it a folder that holds anything is refused.
    #[arg(long)]
    pub force: bool,
    /// Exit non-zero when the run raises a physical sanity flag (no
    /// contact, extrapolation beyond the library, footprint outside the
    /// sector; summary.json → sanity). Without it the flags are warnings.
    #[arg(long)]
    pub strict: bool,
}

fn apply_disable(cfg: &mut SimConfig, names: &[String]) -> anyhow::Result<()> {
    for n in names {
        let e = &mut cfg.effects;
        match n.trim() {
            "load_unload_weighting" => e.load_unload_weighting = false,
            "rolling" => e.rolling = false,
            "chamfers" => e.chamfers = false,
            "inlet_restraint" => e.inlet_restraint = false,
            "reentry_redraw" => e.reentry_redraw = false,
            "initial_overlap_redraw" => e.initial_overlap_redraw = false,
            "particle_histories" => e.particle_histories = false,
            "" => {}
            other => bail!(
                "--disable {other:?}: unknown effect (known: load_unload_weighting, rolling, \
                 chamfers, inlet_restraint, reentry_redraw, initial_overlap_redraw, \
                 particle_histories)"
            ),
        }
    }
    Ok(())
}

fn analytic_library(
    spec: &str,
    units: super::LengthUnit,
    out: &Path,
) -> anyhow::Result<(CurveLibrary, PathBuf)> {
    let grid = analytic::default_force_grid_n();
    let lib = if spec == "ellipsoid" {
        analytic::ellipsoid_library(1.06e-3, 1.6e-3, 2.45e-3, &grid)?
    } else {
        let path = Path::new(spec);
        let (p, warnings) = tribo::particle::Particle::load_scaled(path, units.metres())
            .with_context(|| {
                format!("--analytic-library {spec}: not `ellipsoid` and not a readable mesh")
            })?;
        for w in warnings {
            eprintln!("warning: {w}");
        }
        let set = tribo::particle::support::support_orientations(&p, 0);
        let supports: Vec<_> = set
            .orientations
            .iter()
            .map(|o| {
                let kind = serde_json::to_value(o.kind)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_owned))
                    .unwrap_or_else(|| "extra".into());
                (o.r_body, kind, o.h_p_m)
            })
            .collect();
        analytic::mesh_library(&p.vertices_body_m, &supports, &grid, &p.name, &p.hash)?
    };
    let path = out.join("analytic-library.json");
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    lib.save(&path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok((lib, path))
}

/// Runs `tribo simulate`.
pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    let mut cfg = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read --config {}", p.display()))?;
            serde_json::from_str::<SimConfig>(&text).with_context(|| {
                format!(
                    "--config {}: not a valid dynamics configuration (the form of the \
                     `config` object in a run's summary.json)",
                    p.display()
                )
            })?
        }
        None => SimConfig::default(),
    };
    if let Some(v) = args.n_particles {
        cfg.n_particles = v;
    }
    if let Some(v) = args.v_t_m_per_s {
        cfg.v_t_m_per_s = v;
    }
    if let Some(v) = args.f_g_n {
        cfg.f_g_n = v;
    }
    if let Some(v) = args.travel_m {
        cfg.travel_m = v;
    }
    if let Some(v) = args.seed {
        cfg.seed = v;
    }
    if let Some(v) = args.rtol {
        cfg.rtol = v;
    }
    if let Some(v) = args.output_dt_s {
        cfg.output_dt_s = v;
    }
    if let Some(v) = args.settle_travel_m {
        cfg.settle_travel_m = v;
    }
    apply_disable(&mut cfg, &args.disable)?;
    cfg.validate()?;
    let out_dir = tribo::util::claim_out_dir(&args.out, args.force, "--out")?;

    let (lib, lib_path) = if let Some(spec) = &args.analytic_library {
        analytic_library(spec, args.units, &args.out)?
    } else {
        let path = match &args.library {
            Some(p) => p.clone(),
            None => {
                let p = PathBuf::from(DEFAULT_LIBRARY);
                if !p.exists() {
                    bail!(
                        "no curve library: {DEFAULT_LIBRARY} does not exist; pass --library FILE \
                         (from `tribo fe-run`) or --analytic-library ellipsoid for an analytic \
                         stand-in"
                    );
                }
                p
            }
        };
        (CurveLibrary::load(&path)?, path)
    };
    let bytes =
        std::fs::read(&lib_path).with_context(|| format!("cannot read {}", lib_path.display()))?;
    let table = CurveTable::new(&lib, &lib_path.display().to_string())?;
    if lib.provenance.source != "fe" {
        eprintln!(
            "note: the curve library is {:?}, not FE results: {}",
            lib.provenance.source, lib.provenance.description
        );
    }
    let result = simulate(&cfg, &table)?;
    let prov = output::RunProvenance {
        library: lib_path.display().to_string(),
        library_sha256: tribo::util::sha256_hex(&bytes),
        library_source: lib.provenance.source.clone(),
        library_description: lib.provenance.description.clone(),
        interpolation: table.mode(),
        seed: cfg.seed,
        tribo_version: env!("CARGO_PKG_VERSION").into(),
        command: std::env::args().collect::<Vec<_>>().join(" "),
    };
    let s = output::write_outputs(&result, &args.out, prov)?;
    out_dir.finish()?;
    let c = &s.counters;
    println!(
        "simulated {:.4} s ({} particles, v_T = {} m/s, F_g = {} N) in {:.3} s wall",
        cfg.duration_s(),
        cfg.n_particles,
        cfg.v_t_m_per_s,
        cfg.f_g_n,
        s.wall_time_s
    );
    println!(
        "mean F_N / F_g = {:.5} (samples), {:.6} (quadrature); momentum check error {:.2e}",
        s.mean_fn_over_fg_samples, s.mean_fn_over_fg_quadrature, s.momentum_check.relative_error
    );
    println!(
        "h0: mean {:.4} mm, std {:.4} mm; dh0/dt: mean {:.3e} m/s, std {:.3e} m/s",
        s.h0_m.mean * 1e3,
        s.h0_m.std * 1e3,
        s.h0dot_m_per_s.mean,
        s.h0dot_m_per_s.std
    );
    println!(
        "steps {} (+{} rejected), contact events {} onsets / {} releases, re-entries {}, \
         extrapolated evaluations {}",
        c.steps_accepted,
        c.steps_rejected,
        c.contact_onsets,
        c.contact_releases,
        c.reentries,
        c.extrapolated_evaluations
    );
    println!("outputs in {}", args.out.display());
    super::report_sanity("simulate", &s.sanity.messages(), args.strict)
}
