//! `tribo accuracy [--out DIR]`: what accuracy costs in time — for every
//! knob (FE level, support orientations, integrator rtol, topography
//! resolution) the error against the finest setting and the wall time, as
//! a Markdown table (printed and written) and a plot. With
//! `--fe-orientations N` (default 0: skipped) the support-orientation knob
//! also gets a row against direct FE runs at N seeded random non-support
//! orientations (`fe-orientations.json` holds the per-orientation errors of
//! every `--fe-library`, on shared test orientations);
//! `--fe-only` skips the other knobs. `--sample-sizes` measures statistical
//! sample particles (docs/model.md §5.5) on a many-particle scene.

use anyhow::Context;
use clap::Args;
use std::path::{Path, PathBuf};
use std::time::Instant;
use tribo::report::accuracy::{
    fe_ladder_rows, fe_orientation_row, many_particle_scene, orientation_rows, rtol_rows,
    rtol_trajectory_rows, run_sample_size, sample_size_rows, simplification_note, topography_rows,
    write_accuracy, FeOrientationOptions, RunStats, TopoStats,
};
use tribo::scene::pipeline::{resolve_library, RunOptions};
use tribo::scene::{resolve, Effect, Scene};

/// Measure every accuracy knob against wall time.
#[derive(Args, Debug)]
pub struct AccuracyArgs {
    /// Output folder (accuracy.md, accuracy.json, accuracy.png).
    #[arg(long, default_value = "out/accuracy")]
    pub out: PathBuf,
    /// Replace tribo's earlier results in the output folder (other files
    /// there are kept); without it a folder that holds anything is refused.
    #[arg(long)]
    pub force: bool,

    /// Fixed scene of the rtol and topography knobs (default: the paper's
    /// test 2, n_p = 10, with --travel).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Disc travel of the fixed scene, m.
    #[arg(long, default_value_t = 0.05)]
    pub travel: f64,
    /// Travel of the short-horizon trajectory comparison of the rtol knob, m.
    #[arg(long, default_value_t = 0.005)]
    pub horizon: f64,
    /// rtol ladder (comma-separated); the smallest is the reference.
    #[arg(long, default_value = "1e-3,1e-4,1e-5,1e-6,1e-7")]
    pub rtols: String,
    /// Topography grid spacings, m (comma-separated); the smallest is the reference.
    #[arg(long, default_value = "80e-6,40e-6,20e-6,10e-6")]
    pub resolutions: String,
    /// Extra orientation pairs to compare (comma-separated).
    #[arg(long, default_value = "0,1,2,4,8,16")]
    pub extra: String,
    /// Random test orientations of the orientation knob.
    #[arg(long, default_value_t = 300)]
    pub test_orientations: usize,
    /// Project root (results/ladder-*.json, libraries).
    #[arg(long, default_value = ".")]
    pub root: PathBuf,
    /// Random non-support test orientations checked against direct FE runs
    /// (the library's solver and level; one job at a time, cached in the
    /// library's results folder). 0 skips the FE check.
    #[arg(long, default_value_t = 0)]
    pub fe_orientations: usize,
    /// FE library of the FE check (default: the scene's library). Give it
    /// several times to compare libraries of the same particle (e.g. two
    /// orientation budgets) on the same test orientations, which then keep
    /// --fe-min-angle-deg from the supports of every library.
    #[arg(long, value_name = "LIBRARY")]
    pub fe_library: Vec<PathBuf>,
    /// Seed of the FE check's test orientations.
    #[arg(long, default_value_t = 11)]
    pub fe_seed: u64,
    /// Smallest angle between an FE test orientation and any support orientation, degrees.
    #[arg(long, default_value_t = 5.0)]
    pub fe_min_angle_deg: f64,
    /// Force band of the FE check's band errors, N ("LOW,HIGH"): h*(F)
    /// against the direct FE h(F) at the library's grid forces in it (the
    /// forces the scene's particles carry).
    #[arg(long, default_value = "1,300", value_name = "LOW,HIGH")]
    pub fe_force_band: String,
    /// Run only the FE check (skip the other knobs).
    #[arg(long)]
    pub fe_only: bool,
    /// Sample sizes k of the statistical-sample-particle knob
    /// (comma-separated; k = 1, the exact model, is the reference and is
    /// added when missing). Empty: the knob is skipped.
    #[arg(long, default_value = "1,2,5,10")]
    pub sample_sizes: String,
    /// Run only the sample-size knob (skip the others).
    #[arg(long)]
    pub sample_only: bool,
    /// Particles n_p of the sample-size knob's scene (test 1's geometry,
    /// grains scaled by (30/n_p)^(1/2) so that they cover test 1's area).
    #[arg(long, default_value_t = 300)]
    pub sample_particles: usize,
    /// Disc travel of the sample-size knob's scene, m.
    #[arg(long, default_value_t = 0.1)]
    pub sample_travel: f64,
    /// Topography grid spacing of the sample-size knob, m (0: no topography).
    #[arg(long, default_value_t = 20e-6)]
    pub sample_resolution: f64,
    /// Seed of the sample-size knob's scene (default: the fixed scene's).
    /// `--sample-sizes 1 --sample-seed 2` gives the seed-to-seed scatter
    /// that the errors of k > 1 are to be read against.
    #[arg(long)]
    pub sample_seed: Option<u64>,
}

fn list<T: std::str::FromStr>(s: &str, what: &str) -> anyhow::Result<Vec<T>> {
    s.split(',')
        .map(|x| {
            x.trim()
                .parse::<T>()
                .map_err(|_| anyhow::anyhow!("--{what}: cannot parse {x:?}"))
        })
        .collect()
}

/// Runs `tribo accuracy`.
pub fn run(args: AccuracyArgs) -> anyhow::Result<()> {
    let rtols: Vec<f64> = list(&args.rtols, "rtols")?;
    let resolutions: Vec<f64> = list(&args.resolutions, "resolutions")?;
    let extra: Vec<usize> = list(&args.extra, "extra")?;
    let force_band_n: [f64; 2] = match list::<f64>(&args.fe_force_band, "fe-force-band")?[..] {
        [lo, hi] if lo >= 0.0 && lo < hi && hi.is_finite() => [lo, hi],
        _ => anyhow::bail!(
            "--fe-force-band {:?}: give LOW,HIGH in N with 0 ≤ LOW < HIGH (e.g. 1,300)",
            args.fe_force_band
        ),
    };
    let mut sample_sizes: Vec<usize> = if args.sample_sizes.trim().is_empty() {
        Vec::new()
    } else {
        list(&args.sample_sizes, "sample-sizes")?
    };
    if let Some(bad) = sample_sizes
        .iter()
        .find(|&&k| k == 0 || k > args.sample_particles)
    {
        anyhow::bail!(
            "--sample-sizes: k = {bad} is outside 1 … --sample-particles = {} (the members per \
             sample particle; 1 is the exact model)",
            args.sample_particles
        );
    }
    if !sample_sizes.is_empty() && !sample_sizes.contains(&1) {
        sample_sizes.push(1);
    }
    sample_sizes.sort_unstable();
    sample_sizes.dedup();
    let mut scene = match &args.scene {
        Some(p) => Scene::load(p)?,
        None => Scene::paper_test(2).context("built-in paper test 2")?,
    };
    scene.operating.travel_m = args.travel;
    if scene.operating.settle_travel_m >= args.travel {
        scene.operating.settle_travel_m = 0.0;
    }
    scene.validate("accuracy scene")?;
    if !scene.particles.is_empty() || scene.has_kinds_or_sizes() {
        anyhow::bail!(
            "scene {}: `tribo accuracy` measures one particle at its own size; the scene lists \
             [[particles]] or [particle.size]: give a scene with one [particle] and no size distribution",
            scene.name
        );
    }
    let out_dir = tribo::util::claim_out_dir(&args.out, args.force, "--out")?;
    let opts = RunOptions {
        root: args.root.clone(),
        ..RunOptions::default()
    };
    let mut notes = Vec::new();

    // FE level: only what the FE ladder files say.
    let mut rows = fe_ladder_rows(&args.root.join("results"));

    // Support orientations (analytic contact model).
    let (particle, _) = resolve::particle(&scene, Path::new("."))?;
    let lib = match resolve_library(&scene, &particle, &opts) {
        Ok(l) => l,
        Err(e) => {
            notes.push(format!(
                "The scene's curve library is not available ({e}); the rtol and topography knobs use the ANALYTIC library instead."
            ));
            resolve::analytic_library(&scene, &particle)?
        }
    };
    // FE jobs behind the library: the provenance's job list (a sphere's
    // library has 14 directions but 2 jobs), else 2 per orientation.
    let n_jobs = lib.library.provenance.details["jobs"]
        .as_array()
        .map_or(2 * lib.library.orientations.len(), Vec::len)
        .max(1);
    let per_job = (!lib.analytic && lib.library.provenance.wall_time_s > 0.0).then(|| {
        (
            lib.library.provenance.wall_time_s / n_jobs as f64,
            format!("per-job time of {}", lib.label),
        )
    });
    // Support orientations against direct FE runs.
    if args.fe_orientations > 0 {
        let fe_libs: Vec<(tribo::curves::CurveLibrary, String)> = if args.fe_library.is_empty() {
            if lib.analytic {
                anyhow::bail!(
                    "--fe-orientations needs an FE library: the scene's library is analytic ({}); pass --fe-library results/example-particle/library.json",
                    lib.label
                );
            }
            vec![(lib.library.clone(), lib.label.clone())]
        } else {
            args.fe_library
                .iter()
                .map(|p| {
                    let l = tribo::curves::CurveLibrary::load(p)
                        .with_context(|| format!("--fe-library {}", p.display()))?;
                    Ok((l, p.display().to_string()))
                })
                .collect::<anyhow::Result<_>>()?
        };
        // With several libraries the test orientations avoid all their
        // supports, so one set of direct FE pairs serves every library.
        let all_supports: Vec<nalgebra::Vector3<f64>> = fe_libs
            .iter()
            .flat_map(|(l, _)| {
                l.orientations
                    .iter()
                    .map(|o| nalgebra::Vector3::from(o.r_body))
            })
            .collect();
        let fe_opts = FeOrientationOptions {
            n_test: args.fe_orientations,
            seed: args.fe_seed,
            min_angle_rad: args.fe_min_angle_deg.to_radians(),
            avoid_r_body: if fe_libs.len() > 1 {
                all_supports
            } else {
                Vec::new()
            },
            force_band_n,
            root: args.root.clone(),
            runner: tribo::fe::run::RunnerOptions {
                parallel: 1,
                progress_file: tribo::fe::backend::STEPS_FILE.into(),
                poll: std::time::Duration::from_millis(500),
                ..Default::default()
            },
        };
        let mut records = Vec::with_capacity(fe_libs.len());
        for (fe_lib, fe_label) in &fe_libs {
            println!(
                "support orientations (FE): {} direct FE pairs against {fe_label} …",
                args.fe_orientations
            );
            if let Some(n) = simplification_note(fe_lib) {
                println!("  {n}");
            }
            let modes = fe_orientation_row(&particle, fe_lib, fe_label, &fe_opts)?;
            for m in &modes {
                println!("  interpolation {}:", m.interpolation);
                for (k, t) in m.tests.iter().enumerate() {
                    println!(
                        "  t{k:02} r=({:+.3},{:+.3},{:+.3}) {:.1}° from a support: max|h*−h|/h_p = {:.2e}, mean over F {:.2e} (|h*(0)−h_p|/h_p = {:.2e}, deformation {:.2e} of Δz(F_top)), max rel. force error {:.2e} (F ≤ {:.0} N, {} forces); {}–{} N: max {:.2e}, mean {:.2e} ({} forces), solver {:.0} s",
                        t.r_body[0],
                        t.r_body[1],
                        t.r_body[2],
                        t.nearest_support_rad.to_degrees(),
                        t.error.gap_error_per_hp,
                        t.error.gap_error_mean_per_hp,
                        t.error.h0_error_per_hp,
                        t.error.depth_error_rel,
                        t.error.force_error_rel,
                        t.error.f_top_n,
                        t.error.n_forces,
                        t.error.band_n[0],
                        t.error.band_n[1],
                        t.error.band_gap_error_per_hp,
                        t.error.band_gap_error_mean_per_hp,
                        t.error.band_n_forces,
                        t.solver_wall_s
                    );
                }
            }
            records.push(serde_json::json!({
                "library": fe_label,
                "orientations": fe_lib.orientations.len(),
                "support_simplification": fe_lib.provenance.details.get("support_simplification"),
                "modes": modes,
            }));
            rows.extend(modes.into_iter().map(|m| m.row));
        }
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("cannot create {}", args.out.display()))?;
        let p = args.out.join("fe-orientations.json");
        tribo::util::atomic_write_json(
            &p,
            &serde_json::json!({ "format": "tribo-accuracy-fe-orientations/3", "libraries": records }),
        )
        .with_context(|| format!("cannot write {}", p.display()))?;
        if args.fe_only {
            let table_md = write_accuracy(
                &args.out,
                &rows,
                &format!(
                    "Generated by `{}` (FE orientation check only).",
                    std::env::args().collect::<Vec<_>>().join(" ")
                ),
            )?;
            out_dir.finish()?;
            println!("\n{table_md}");
            println!(
                "wrote {}/accuracy.md, accuracy.json, accuracy.png, fe-orientations.json",
                args.out.display()
            );
            return Ok(());
        }
    }
    if !args.sample_only {
        println!("support orientations: {} settings …", extra.len());
        rows.extend(orientation_rows(
            &particle,
            &scene.materials,
            &scene.effects,
            &extra,
            args.test_orientations,
            7,
            per_job,
        )?);
    }
    // Integrator tolerance.
    let table = tribo::scene::pipeline::curve_table(&scene, &particle, &lib)?;
    let describe = format!(
        "scene {} (n_p = {}, v_T = {} m/s, F_g = {} N, travel {} m, seed {}), library {}, {} interpolation",
        scene.name,
        scene.operating.n_particles,
        scene.operating.v_t_m_per_s,
        scene.operating.f_g_n,
        scene.operating.travel_m,
        scene.seed,
        lib.label,
        table.mode()
    );
    if !args.sample_only {
        let mut runs = Vec::new();
        for &rtol in &rtols {
            let mut s = scene.clone();
            s.integrator.rtol = rtol;
            s.effects.remove(Effect::Topography);
            s.effects.remove(Effect::ParticleHistories);
            let cfg = s.sim_config();
            let r = tribo::dynamics::simulate(&cfg, &table)
                .with_context(|| format!("dynamics at rtol {rtol:e}"))?;
            let st = RunStats::of(&r);
            println!(
            "rtol {rtol:.0e}: mean F_N {:.4} N, std {:.4} N, mean h0 {:.6} mm, {} steps, {:.2} s",
            st.fn_mean_n,
            st.fn_std_n,
            st.h0_mean_m * 1e3,
            st.steps,
            st.wall_time_s
        );
            runs.push((rtol, st));
        }
        rows.extend(rtol_rows(&runs, &describe));

        // Integrator tolerance on the trajectory over a short horizon.
        let mut short = scene.clone();
        short.operating.travel_m = args.horizon;
        short.operating.settle_travel_m = 0.0;
        short.effects.remove(Effect::Topography);
        short.effects.remove(Effect::ParticleHistories);
        let mut traj = Vec::new();
        for &rtol in &rtols {
            let mut s = short.clone();
            s.integrator.rtol = rtol;
            let r = tribo::dynamics::simulate(&s.sim_config(), &table)
                .with_context(|| format!("dynamics (short horizon) at rtol {rtol:e}"))?;
            traj.push((
                rtol,
                r.timeseries.h0_m.clone(),
                r.wall_time_s,
                r.counters.steps_accepted,
            ));
        }
        rows.extend(rtol_trajectory_rows(
            &traj,
            &format!("{} over the first {} m of travel", scene.name, args.horizon),
        ));

        // Topography resolution on the tracks of one run.
        let mut s = scene.clone();
        s.effects.insert(Effect::Topography);
        let cfg = s.sim_config();
        let r =
            tribo::dynamics::simulate(&cfg, &table).context("dynamics for the topography knob")?;
        let tracks = tribo::dynamics::output::tracks(&r);
        let mut topo = Vec::new();
        for &res in &resolutions {
            let mut t = s.clone();
            t.topography.resolution_m = res;
            let tc = t.topography_config();
            let t0 = Instant::now();
            let map = tribo::topography::stamp_tracks(&tc, &particle.vertices_body_m, &tracks)
                .with_context(|| format!("topography at {res:e} m"))?;
            let wall = t0.elapsed().as_secs_f64();
            println!(
                "topography {:.1} µm: processed {:.4} %, max depth {:.3} µm, {:.2} s",
                res * 1e6,
                map.processed_fraction() * 100.0,
                map.max_depth_m() * 1e6,
                wall
            );
            topo.push(TopoStats {
                resolution_m: map.dx_m.min(map.dy_m),
                processed_fraction: map.processed_fraction(),
                max_depth_m: map.max_depth_m(),
                wall_time_s: wall,
                n_points: map.nx * map.ny,
            });
        }
        rows.extend(topography_rows(&topo, &describe));
    }

    // Sample size (statistical sample particles) on a many-particle scene.
    if !sample_sizes.is_empty() {
        let mut base = scene.sim_config();
        if let Some(seed) = args.sample_seed {
            base.seed = seed;
        }
        base.travel_m = args.sample_travel;
        base.settle_travel_m = scene
            .operating
            .settle_travel_m
            .min(0.5 * args.sample_travel);
        let (cfg, table_s, s) = many_particle_scene(
            &base,
            args.sample_particles,
            &lib.library,
            &lib.label,
            table.mode(),
            &particle.vertices_body_m,
        )?;
        let hull_s: Vec<nalgebra::Point3<f64>> = particle
            .vertices_body_m
            .iter()
            .map(|p| nalgebra::Point3::from(p.coords * s))
            .collect();
        let mut ts = scene.clone();
        ts.topography.resolution_m = args.sample_resolution;
        let tc = ts.topography_config();
        let topo = (args.sample_resolution > 0.0).then_some((&tc, hull_s.as_slice()));
        let mut runs = Vec::new();
        for &k in &sample_sizes {
            let st = run_sample_size(&cfg, k, &table_s, topo)?;
            println!(
                "sample size {k} ({} bodies): mean h0 {:.5} mm, std h0 {:.3} µm, mean F_N/F_g {:.4}, std F_N/F_g {:.4}, processed {}, max depth {}, Sa {}, {:.2} s CPU + {:.2} s topography, {} steps ({} rejected, {} ended at an event), {} flips ({} inside a step), {} body force evaluations ({} grains looked into)",
                st.bodies,
                st.h0_mean_m * 1e3,
                st.h0_std_m * 1e6,
                st.fn_mean_over_fg,
                st.fn_std_over_fg,
                st.processed_fraction.map_or("n/a".into(), |a| format!("{:.3} %", a * 100.0)),
                st.max_depth_m.map_or("n/a".into(), |d| format!("{:.3} µm", d * 1e6)),
                st.sa_m.map_or("n/a".into(), |d| format!("{:.4} µm", d * 1e6)),
                st.cpu_time_s,
                st.topography_time_s,
                st.steps,
                st.steps_rejected,
                st.steps_to_events,
                st.flips,
                st.flips_in_step,
                st.force_evaluations,
                st.grain_force_evaluations
            );
            runs.push(st);
        }
        rows.extend(sample_size_rows(
            &runs,
            &format!(
                "n_p = {} grains scaled by s = {s:.4} (test 1 geometry, F_g = {} N, v_T = {} m/s, travel {} m, seed {}), library {} scaled, {} interpolation, grid {:.0} µm",
                cfg.n_particles,
                cfg.f_g_n,
                cfg.v_t_m_per_s,
                cfg.travel_m,
                cfg.seed,
                lib.label,
                table.mode(),
                args.sample_resolution * 1e6
            ),
        ));
    }

    let preamble = format!(
        "Generated by `{}`. Errors are relative to the finest setting of each knob (the orientation knob: to a direct evaluation of the same contact model at orientations that are not support points). Wall times are on this machine.\n\n{}",
        std::env::args().collect::<Vec<_>>().join(" "),
        notes.join("\n\n")
    );
    let table_md = write_accuracy(&args.out, &rows, &preamble)?;
    out_dir.finish()?;
    println!("\n{table_md}");
    println!(
        "wrote {}/accuracy.md, accuracy.json, accuracy.png",
        args.out.display()
    );
    Ok(())
}
