//! A whole scene end to end: particle → curve library → dynamics →
//! topography → files. Only what the scene's effects call for is computed:
//! without `topography` no grid is allocated and no tracks are stamped;
//! without `plots` no PNG is drawn; without `particle_histories` no
//! per-particle history file is written (the histories are still recorded
//! in memory when `topography` needs them as tracks).
//!
//! Files in the output folder:
//! * `scene.toml`: the resolved scene (every key);
//! * `timeseries.csv`, `summary.json` (dynamics, format of
//!   [`crate::dynamics::output`]); `particles.npy` + `particles.json` with
//!   `particle_histories`; `timeseries.png` with `plots`;
//! * with `topography`: `topography.json` (maximum depth, processed area,
//!   grid), `depth.png` with `plots`, and the depth-map data `depth.npy` +
//!   `depth.vti` when [`RunOptions::depth_map_files`] (default; `tribo doe`
//!   leaves them out unless `--depth-maps`);
//! * `scene-summary.json`: the scene, the effects that ran, the library
//!   (labelled analytic where it is), the headline numbers and every file;
//! * `timings.json`: the wall times of the dynamics, the topography and the
//!   whole run. Every other file is byte-identical for the same scene, seed
//!   and library, whatever the machine's load or thread count.

use super::resolve::{self, ResolveError, ResolvedLibrary};
use super::{Effect, Scene};
use crate::curves::eval::CurveTable;
use crate::dynamics::output::{self, RunProvenance};
use crate::dynamics::{DynamicsError, SimResult};
use crate::report::doe::{DesignFactors, RunRecord, RunSamples};
use crate::report::stats::Summary;
use crate::topography::{DepthMap, TopographyError};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Errors of a scene run (each names the stage).
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// Particle or library resolution.
    #[error(transparent)]
    Resolve(#[from] ResolveError),
    /// The library cannot be turned into an evaluation table.
    #[error("scene {scene}: curve library {label}: {cause}")]
    Table {
        /// Scene name.
        scene: String,
        /// Library label.
        label: String,
        /// The cause.
        cause: crate::curves::CurveError,
    },
    /// The dynamics failed.
    #[error("scene {scene}: dynamics: {cause}")]
    Dynamics {
        /// Scene name.
        scene: String,
        /// The cause.
        cause: DynamicsError,
    },
    /// The topography failed.
    #[error("scene {scene}: topography: {cause}")]
    Topography {
        /// Scene name.
        scene: String,
        /// The cause.
        cause: TopographyError,
    },
    /// An FE command started by `--run-fe` failed.
    #[error("scene {scene}: `{command}` failed: {reason}")]
    FeCommand {
        /// Scene name.
        scene: String,
        /// The command line.
        command: String,
        /// Exit status or spawn error.
        reason: String,
    },
    /// A scene value the run cannot use (a scene built in code and not
    /// validated by [`Scene::validate`]).
    #[error("scene {scene}: {key}: {reason}")]
    Invalid {
        /// Scene name.
        scene: String,
        /// The scene key.
        key: String,
        /// What is wrong.
        reason: String,
    },
    /// Writing a file failed.
    #[error("cannot write {path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        cause: std::io::Error,
    },
}

/// How to run a scene.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Project root: relative paths of the scene (mesh, library) and the FE
    /// folders (`solver_decks/`, `results/`) are relative to it.
    pub root: PathBuf,
    /// When the FE library is missing, run `fe-prepare` and `fe-run` with
    /// this executable (the `tribo` binary) instead of failing.
    pub run_fe_with: Option<PathBuf>,
    /// FE jobs at a time (in the printed or executed `fe-run`).
    pub fe_jobs: usize,
    /// Caller description recorded in the provenance.
    pub command: String,
    /// With `topography`: also write the depth-map data files `depth.npy`
    /// and `depth.vti` (tens of MB at the default resolution). Without,
    /// only `topography.json` (maximum depth, processed area, grid) and,
    /// with `plots`, `depth.png` are written. `tribo run` keeps them,
    /// `tribo doe` leaves them out unless `--depth-maps`.
    pub depth_map_files: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            root: PathBuf::from("."),
            run_fe_with: None,
            fe_jobs: 2,
            command: "tribo".into(),
            depth_map_files: true,
        }
    }
}

/// Everything a scene run produced.
#[derive(Debug)]
pub struct SceneRun {
    /// The scene as run.
    pub scene: Scene,
    /// Label of the curve library (says `analytic (NOT FE)` where it is).
    pub library_label: String,
    /// Whether the library is analytic (not FE).
    pub library_analytic: bool,
    /// How h*(F) was interpolated over orientation (docs/model.md §1.4 / §5.1).
    pub interpolation: crate::curves::eval::InterpolationMode,
    /// The dynamics result.
    pub sim: SimResult,
    /// The depth map (None without the `topography` effect).
    pub depth: Option<DepthMap>,
    /// Stamping wall time, s (0 without topography).
    pub topography_wall_time_s: f64,
    /// Names of the effects that ran.
    pub effects_ran: Vec<String>,
    /// Every file written.
    pub files: Vec<PathBuf>,
    /// Wall time of the whole run, s.
    pub wall_time_s: f64,
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> PipelineError + '_ {
    move |cause| PipelineError::Io {
        path: path.to_owned(),
        cause,
    }
}

/// Resolves the library; with `opts.run_fe_with` a missing FE library is
/// computed first by running the printed commands (cached jobs are reused
/// by `fe-run`), and a sphere's missing FE job pair is run in this process
/// through the cached runner ([`super::sphere_fe`]).
pub fn resolve_library(
    scene: &Scene,
    particle: &crate::particle::Particle,
    opts: &RunOptions,
) -> Result<ResolvedLibrary, PipelineError> {
    if let resolve::LibraryChoice::SphereFe(_) =
        resolve::library_choice(scene, particle, &opts.root)?
    {
        let run_jobs = opts.run_fe_with.is_some().then_some(opts.fe_jobs);
        return Ok(super::sphere_fe::library(
            scene, particle, &opts.root, run_jobs,
        )?);
    }
    match resolve::library(scene, particle, &opts.root, opts.fe_jobs) {
        Err(ResolveError::FeMissing { commands, .. }) if opts.run_fe_with.is_some() => {
            let exe = opts.run_fe_with.as_deref().unwrap_or(Path::new("tribo"));
            // The run's root is the project root by the caller's choice.
            let mut prepare = commands.prepare.clone();
            prepare.push("--force".into());
            for args in [&prepare, &commands.run] {
                let line = format!("tribo {}", args.join(" "));
                eprintln!("running {line}");
                let status = std::process::Command::new(exe)
                    .args(args)
                    .current_dir(&opts.root)
                    .status()
                    .map_err(|e| PipelineError::FeCommand {
                        scene: scene.name.clone(),
                        command: line.clone(),
                        reason: e.to_string(),
                    })?;
                if !status.success() {
                    return Err(PipelineError::FeCommand {
                        scene: scene.name.clone(),
                        command: line,
                        reason: status.to_string(),
                    });
                }
            }
            Ok(resolve::library(scene, particle, &opts.root, opts.fe_jobs)?)
        }
        other => Ok(other?),
    }
}

/// The curve table of `scene` in its interpolation mode
/// ([`Scene::interpolation_mode`]); the exact-height mode takes the
/// particle's hull and checks that the library belongs to it.
pub fn curve_table(
    scene: &Scene,
    particle: &crate::particle::Particle,
    lib: &ResolvedLibrary,
) -> Result<CurveTable, PipelineError> {
    use crate::curves::eval::InterpolationMode;
    let table_err = |cause| PipelineError::Table {
        scene: scene.name.clone(),
        label: lib.label.clone(),
        cause,
    };
    let mode = scene.interpolation_mode();
    let hull = match mode {
        InterpolationMode::Paper => None,
        InterpolationMode::ExactHeight => Some(particle.convex_support().map_err(|e| {
            table_err(crate::curves::CurveError::Invalid {
                origin: lib.label.clone(),
                reason: format!("the exact_height interpolation needs the particle's hull: {e}"),
            })
        })?),
    };
    CurveTable::with_mode(&lib.library, &lib.label, mode, hull).map_err(table_err)
}

/// One particle kind of a scene, resolved (docs/model.md §5.3): the
/// kind's one-kind scene ([`Scene::kind_scene`]), particle, library,
/// table and size distribution.
pub struct KindRun {
    /// Kind name (`particle` without `[[particles]]`).
    pub name: String,
    /// The kind as a one-kind scene.
    pub scene: Scene,
    /// Its particle (at its own size).
    pub particle: crate::particle::Particle,
    /// Its library.
    pub library: ResolvedLibrary,
    /// Its curve table in the scene's interpolation mode.
    pub table: CurveTable,
    /// Its size distribution.
    pub size: crate::particle::size::SizeDistribution,
    /// Equivalent-volume diameter of its particle, m.
    pub reference_size_m: f64,
    /// Number fraction.
    pub fraction: f64,
}

/// Resolves every kind of `scene` (one without `[[particles]]`): size
/// distribution (checked first, before any FE run), particle, library
/// (running FE as [`resolve_library`] does) and table.
pub fn resolve_kinds(scene: &Scene, opts: &RunOptions) -> Result<Vec<KindRun>, PipelineError> {
    let mut sizes = Vec::with_capacity(scene.n_kinds());
    for i in 0..scene.n_kinds() {
        let ks = scene.kind_scene(i);
        let prefix = if scene.particles.is_empty() {
            "particle.size".to_string()
        } else {
            format!("particles[{i}].size")
        };
        sizes.push(match &ks.particle.size {
            None => crate::particle::size::SizeDistribution::Single,
            Some(sz) => sz
                .distribution(&prefix)
                .map_err(|e| PipelineError::Invalid {
                    scene: scene.name.clone(),
                    key: prefix.clone(),
                    reason: e.to_string(),
                })?,
        });
    }
    let mut out = Vec::with_capacity(scene.n_kinds());
    for (i, size) in sizes.into_iter().enumerate() {
        let ks = scene.kind_scene(i);
        let name = scene.kind_name(i);
        let (particle, warnings) = resolve::particle(&ks, &opts.root)?;
        for w in &warnings {
            eprintln!("warning: scene {}: particle {name}: {w}", scene.name);
        }
        let library = resolve_library(&ks, &particle, opts)?;
        let table = curve_table(&ks, &particle, &library)?;
        // A sphere's library is that of the exact sphere (h_p = 2R), not of
        // its tessellated hull: its size is 2R.
        let reference_size_m = match (ks.particle.kind, ks.particle.radius_m) {
            (super::ParticleKind::Sphere, Some(r)) => 2.0 * r,
            _ => crate::particle::size::equivalent_volume_diameter_m(particle.volume_m3()),
        };
        out.push(KindRun {
            name,
            fraction: scene.particles.get(i).map_or(1.0, |k| k.fraction),
            scene: ks,
            particle,
            library,
            table,
            size,
            reference_size_m,
        });
    }
    Ok(out)
}

/// The depth map of a run with kinds or sizes: the particle-history
/// samples after `t_settle_s` grouped by (kind, grain scale), each group
/// stamped with its kind's hull scaled by s onto one map (docs/model.md §3,
/// §5.2). A grain's scale is fixed between two re-entries, so a group
/// holds whole passes through the footprint.
pub fn stamp_kinds(
    cfg: &crate::topography::TopographyConfig,
    kinds: &[KindRun],
    sim: &SimResult,
    t_settle_s: f64,
) -> Result<DepthMap, TopographyError> {
    use crate::topography::{ParticleHull, TrackSample};
    let mut groups: std::collections::BTreeMap<(usize, u64), Vec<TrackSample>> =
        std::collections::BTreeMap::new();
    for s in sim.histories.iter().filter(|s| s.t_s >= t_settle_s) {
        groups
            .entry((s.kind, s.scale.to_bits()))
            .or_default()
            .push(TrackSample {
                t_s: s.t_s,
                particle: s.particle,
                centre_world_m: [s.x_m, s.y_m],
                rot_body_to_world: s.rot_body_to_world,
                dz2_m: s.dz2_m,
            });
    }
    let mut map = DepthMap::new(cfg)?;
    for ((kind, scale_bits), mut samples) in groups {
        if samples.iter().all(|s| s.dz2_m == 0.0) {
            continue;
        }
        samples.sort_by(|a, b| a.particle.cmp(&b.particle).then(a.t_s.total_cmp(&b.t_s)));
        let scale = f64::from_bits(scale_bits);
        let vertices: Vec<nalgebra::Point3<f64>> = kinds[kind]
            .particle
            .vertices_body_m
            .iter()
            .map(|v| nalgebra::Point3::from(v.coords * scale))
            .collect();
        let hull = ParticleHull::from_body_vertices(&vertices)?;
        map.stamp(&hull, &samples)?;
    }
    Ok(map)
}

/// Runs `scene` and writes its files into `out_dir` (module docs).
pub fn run_scene(
    scene: &Scene,
    out_dir: &Path,
    opts: &RunOptions,
) -> Result<SceneRun, PipelineError> {
    let wall = Instant::now();
    let name = scene.name.clone();
    let fx = &scene.effects;
    std::fs::create_dir_all(out_dir).map_err(io_err(out_dir))?;
    let mut files = Vec::new();
    let p = out_dir.join("scene.toml");
    crate::util::atomic_write(&p, scene.to_toml_string().as_bytes()).map_err(io_err(&p))?;
    files.push(p);

    let kinds = resolve_kinds(scene, opts)?;
    let particle = &kinds[0].particle;
    let lib = &kinds[0].library;
    let table = &kinds[0].table;
    let cfg = scene.sim_config();
    let sim_kinds: Vec<crate::dynamics::ParticleKind> = kinds
        .iter()
        .map(|k| crate::dynamics::ParticleKind {
            name: k.name.clone(),
            table: &k.table,
            size: k.size.clone(),
            reference_size_m: k.reference_size_m,
            fraction: k.fraction,
        })
        .collect();
    let sim = crate::dynamics::simulate_mixture(&cfg, &sim_kinds, &[]).map_err(|cause| {
        PipelineError::Dynamics {
            scene: name.clone(),
            cause,
        }
    })?;

    let lib_bytes: Vec<u8> = kinds
        .iter()
        .flat_map(|k| match &k.library.path {
            Some(p) => std::fs::read(p).unwrap_or_default(),
            None => serde_json::to_vec(&k.library.library).unwrap_or_default(),
        })
        .collect();
    let joined = |f: &dyn Fn(&KindRun) -> String| -> String {
        if kinds.len() == 1 {
            f(&kinds[0])
        } else {
            kinds
                .iter()
                .map(|k| format!("{}: {}", k.name, f(k)))
                .collect::<Vec<_>>()
                .join("; ")
        }
    };
    let provenance = RunProvenance {
        library: joined(&|k| k.library.label.clone()),
        library_sha256: crate::util::sha256_hex(&lib_bytes),
        library_source: joined(&|k| k.library.library.provenance.source.clone()),
        library_description: joined(&|k| k.library.library.provenance.description.clone()),
        interpolation: table.mode(),
        seed: scene.seed,
        tribo_version: env!("CARGO_PKG_VERSION").into(),
        command: opts.command.clone(),
    };
    let selected = output::OutputFiles {
        histories: fx.contains(Effect::ParticleHistories),
        plots: fx.contains(Effect::Plots),
    };
    let (dyn_summary, written) =
        output::write_selected_outputs(&sim, out_dir, provenance, selected).map_err(|cause| {
            PipelineError::Dynamics {
                scene: name.clone(),
                cause,
            }
        })?;
    files.extend(written);

    let mut depth = None;
    let mut topo_wall = 0.0;
    if fx.contains(Effect::Topography) {
        let t0 = Instant::now();
        let t_settle = scene.operating.settle_travel_m / scene.operating.v_t_m_per_s;
        let tracks: Vec<_> = output::tracks(&sim)
            .into_iter()
            .filter(|s| s.t_s >= t_settle)
            .collect();
        let topo_err = |cause| PipelineError::Topography {
            scene: name.clone(),
            cause,
        };
        let map = if sim.mixture.is_none() {
            crate::topography::stamp_tracks(
                &scene.topography_config(),
                &particle.vertices_body_m,
                &tracks,
            )
            .map_err(topo_err)?
        } else {
            stamp_kinds(&scene.topography_config(), &kinds, &sim, t_settle).map_err(topo_err)?
        };
        topo_wall = t0.elapsed().as_secs_f64();
        type Writer = fn(&DepthMap, &Path) -> Result<(), TopographyError>;
        let mut writers: Vec<(&str, Writer)> = Vec::with_capacity(3);
        if opts.depth_map_files {
            writers.push(("depth.npy", DepthMap::write_npy));
            writers.push(("depth.vti", DepthMap::write_vti));
        }
        writers.push(("topography.json", DepthMap::write_summary_json));
        for (file, w) in writers {
            let p = out_dir.join(file);
            w(&map, &p).map_err(topo_err)?;
            files.push(p);
        }
        if fx.contains(Effect::Plots) {
            let p = out_dir.join("depth.png");
            let written = map
                .write_png(&p, &format!("{name}: imprint depth"))
                .map_err(topo_err)?;
            files.extend(written);
        }
        depth = Some(map);
    }

    let effects_ran = fx.names();
    // Each effect is either run or not run; how topography got its tracks
    // without `particle_histories` is a note, not a second entry.
    let mut notes: Vec<String> = Vec::new();
    if fx.contains(Effect::Topography) && !fx.contains(Effect::ParticleHistories) {
        notes.push(
            "topography stamped the particle tracks recorded in memory; \
             particle_histories not written (no particles.npy)"
                .into(),
        );
    }
    let wall_time_s = wall.elapsed().as_secs_f64();
    let p = out_dir.join(output::TIMINGS_FILE);
    let timings = serde_json::json!({
        "format": "tribo-timings/1",
        "dynamics_wall_time_s": dyn_summary.wall_time_s,
        "topography_wall_time_s": depth.is_some().then_some(topo_wall),
        "scene_wall_time_s": wall_time_s,
    });
    crate::util::atomic_write_json(&p, &timings).map_err(io_err(&p))?;
    let p = out_dir.join("scene-summary.json");
    files.push(p.clone());
    let run = SceneRun {
        scene: scene.clone(),
        library_label: joined(&|k| k.library.label.clone()),
        library_analytic: kinds.iter().any(|k| k.library.analytic),
        interpolation: table.mode(),
        sim,
        depth,
        topography_wall_time_s: topo_wall,
        effects_ran,
        files,
        wall_time_s,
    };
    let not_run: Vec<&str> = Effect::ALL
        .iter()
        .filter(|e| !fx.contains(**e))
        .map(|e| e.name())
        .collect();
    let summary = serde_json::json!({
        "format": "tribo-scene-run/1",
        "scene": scene.to_json(),
        "effects_ran": run.effects_ran,
        "effects_not_run": not_run,
        "notes": notes,
        "library": {
            "label": run.library_label,
            "analytic": run.library_analytic,
            "interpolation": run.interpolation,
            "source": lib.library.provenance.source,
            "description": lib.library.provenance.description,
            "particle": particle.name,
            "particle_hash": particle.hash,
            "fe_orientations": fe_orientations(lib),
            "support_simplification": support_simplification(&kinds[0].scene),
        },
        "dynamics": {
            "mean_fn_n": dyn_summary.fn_n.mean,
            "mean_fn_over_fg_samples": dyn_summary.mean_fn_over_fg_samples,
            "mean_fn_over_fg_quadrature": dyn_summary.mean_fn_over_fg_quadrature,
            "mean_h0_m": dyn_summary.h0_m.mean,
            "mean_h0dot_m_per_s": dyn_summary.h0dot_m_per_s.mean,
            "momentum_check_window": dyn_summary.momentum_check_window,
            "sample_size": run.sim.config.sample_size,
            "moving_bodies": run.sim.config.n_bodies(),
            "steps_accepted": dyn_summary.counters.steps_accepted,
            "event_steps": scene.integrator.event_steps,
            "flips_in_step": dyn_summary.counters.flips_in_step,
            "body_flips_in_step": dyn_summary.counters.body_flips_in_step,
            "positional_in_step": dyn_summary.counters.positional_in_step,
            "positional_transits": dyn_summary.counters.positional_transits,
            "extrapolated_evaluations": dyn_summary.counters.extrapolated_evaluations,
            "inlet_hold_load": scene.inlet_hold_load,
            "held_force_share": dyn_summary.counters.held_force_share,
            "sanity": dyn_summary.sanity,
        },
        "topography": run.depth.as_ref().map(|m| serde_json::json!({
            "max_depth_m": m.max_depth_m(),
            "processed_fraction": m.processed_fraction(),
            "nx": m.nx, "ny": m.ny, "dx_m": m.dx_m, "dy_m": m.dy_m,
        })),
        "files": run.files.iter().map(|f| f.file_name().unwrap_or_default().to_string_lossy().into_owned()).collect::<Vec<_>>(),
    });
    let mut summary = summary;
    if run.sim.mixture.is_some() {
        summary["kinds"] = serde_json::json!(kinds
            .iter()
            .map(|k| serde_json::json!({
                "name": k.name,
                "fraction": k.fraction,
                "particle": k.particle.name,
                "particle_hash": k.particle.hash,
                "reference_size_m": k.reference_size_m,
                "size": k.scene.particle.size,
                "library": k.library.label,
                "analytic": k.library.analytic,
                "interpolation": k.table.mode(),
                "support_simplification": support_simplification(&k.scene),
            }))
            .collect::<Vec<_>>());
        summary["dynamics"]["kinds"] = serde_json::json!(dyn_summary.kinds);
    }
    crate::util::atomic_write_json(&p, &summary).map_err(io_err(&p))?;
    Ok(run)
}

/// The support-orientation simplification a one-kind scene plans its FE
/// jobs (and builds an analytic library) with: `[particle] persistence`
/// and `max_pairs`, defaults filled in.
pub fn support_simplification(scene: &Scene) -> serde_json::Value {
    let p = &scene.particle;
    serde_json::json!({
        "persistence": p.support_options().persistence.to_string(),
        "max_pairs": p.max_pairs(),
        "set_by_scene": p.sets_simplification(),
    })
}

/// FE orientations behind a library: `provenance.details.fe_orientations`
/// where the library states it (a sphere's: 1), else the number of
/// orientations of an FE library; None for an analytic one.
pub fn fe_orientations(lib: &ResolvedLibrary) -> Option<u64> {
    let p = &lib.library.provenance;
    if p.source != "fe" {
        return None;
    }
    p.details
        .get("fe_orientations")
        .and_then(|v| v.as_u64())
        .or(Some(lib.library.orientations.len() as u64))
}

impl SceneRun {
    /// The DOE record and plot samples of this run; `run_dir` is the run's
    /// folder relative to the DOE folder.
    pub fn doe_record(&self, run_dir: &str) -> (RunRecord, RunSamples) {
        let ts = &self.sim.timeseries;
        let i0 = self.sim.stats_start_index.min(ts.t_s.len());
        let nan = Summary::EMPTY;
        let fn_n = Summary::of(&ts.fn_n[i0..]).unwrap_or(nan);
        let h0 = Summary::of(&ts.h0_m[i0..]).unwrap_or(nan);
        let h0dot = Summary::of(&ts.h0dot_m_per_s[i0..]).unwrap_or(nan);
        let o = &self.scene.operating;
        let rec = RunRecord {
            scene: self.scene.name.clone(),
            seed: self.scene.seed,
            factors: DesignFactors {
                n_particles: o.n_particles,
                v_t_m_per_s: o.v_t_m_per_s,
                f_g_n: o.f_g_n,
            },
            fn_n,
            h0_m: h0,
            h0dot_m_per_s: h0dot,
            mean_fn_over_fg: fn_n.mean / o.f_g_n,
            momentum_relative_error: self.sim.momentum_window.relative_error,
            max_depth_m: self.depth.as_ref().map(|d| d.max_depth_m()),
            processed_fraction: self.depth.as_ref().map(|d| d.processed_fraction()),
            steps_accepted: self.sim.counters.steps_accepted,
            extrapolated_evaluations: self.sim.counters.extrapolated_evaluations,
            wall_time_s: self.wall_time_s,
            library: self.library_label.clone(),
            interpolation: self.interpolation.as_str().to_owned(),
            run_dir: run_dir.to_owned(),
            sanity_flags: crate::dynamics::output::sanity(&self.sim).messages(),
            kinds: crate::report::doe::KindRecord::from_summaries(
                crate::dynamics::output::kind_summaries(&self.sim).as_deref(),
            ),
        };
        let samples = RunSamples {
            fn_n: RunSamples::thin(&ts.fn_n[i0..]),
            h0_m: RunSamples::thin(&ts.h0_m[i0..]),
            h0dot_m_per_s: RunSamples::thin(&ts.h0dot_m_per_s[i0..]),
        };
        (rec, samples)
    }
}
