//! Cost of the dynamics model against the number of particles: the paper's
//! test 1 (v_T = 0.12 m/s, F_g = 300 N, the default disc, sector and
//! specimen) on the example particle with the shipped FE library (paper
//! interpolation) for n_p = 10, 100, 1 000, 10 000, grown in one of two
//! physical ways (docs/validation/scaling.md):
//!
//! * `SCALING=similarity` (default): the machine stays and the grain length
//!   scale is `s = (30 / n_p)^{1/2}`, so the particles' projected area
//!   n_p·s² (the area fraction of the sector the grains cover) stays that
//!   of test 1 (n_p = 30, s = 1), and by the similarity law of
//!   docs/model.md §5.2 the load per grain (F_g / n_p) and the grain's force
//!   capacity at a given relative interference (∝ s²) shrink together: the
//!   same contact regime, with gaps ∝ s. The initial gap is 3.9 mm·s.
//! * `SCALING=machine`: the grain stays (s = 1) and the whole machine is
//!   `L = (n_p / 30)^{1/2}` times larger in plan
//!   (`SimConfig::scaled_in_plan`): disc axis and reference radius,
//!   specimen length and width, chamfer extent in plan (its rise of
//!   0.69 mm, a gap length, is kept by a flatter angle), sector radii; v_T
//!   under the specimen centre is kept (ω_L ∝ 1/L), F_g = 10 N·n_p (the
//!   load per grain of test 1) and so the mass m2 = F_g/g ∝ L² (the same
//!   mass per footprint area). Particles per footprint area, load per
//!   grain, a grain's contact travel and the specimen's vertical natural
//!   time scale are test 1's; the initial gap is 3.9 mm.
//!
//! Every grain has the size s·d_ref (a ±0.1 % table distribution,
//! `[particle.size]`).
//!
//! Printed per n_p: CPU time, steps (accepted, rejected, ended at an
//! event; right-hand sides per accepted step), flips (`in_step`: applied
//! inside a step; `spells`: a flip and its flip back both kept inside
//! one step), positional events (`pos_in`: entries and
//! exits inside a step, `transit` of them with the particle evaluated
//! across the event), the mean number of particles
//! under or held at the footprint n_fp (per accepted step) and of the
//! particles evaluated per right-hand side n_eval, the cost per
//! simulated second and per particle at the footprint (all over the whole
//! run), mean h0 / s and mean F_N / F_g (after the first `SETTLE` m of
//! travel) with the standard deviation of h0 / s, and at the end the fitted exponents
//! of cost ∝ n_p^a and cost ∝ n_fp^b and of the factors of the cost per
//! footprint particle (steps per simulated second, right-hand sides per
//! step, evaluated particles per footprint particle, CPU per evaluation).
//!
//! Environment: `SCALING=similarity` (or `machine`),
//! `NPS=10,100,1000,10000` (particle counts), `TRAVEL=0.5` (disc travel
//! under the specimen centre, m), `SETTLE=0` (travel left out of the
//! means, m), `RTOL=1e-5`, `EVENTS=in_step` (or `exact`: every contact
//! flip and re-entry ends a step; `integrator.event_steps`),
//! `METHOD=ros2` (or `ros34pw2`; `integrator.method`).
//! Run: `cargo bench --bench scaling`.

use std::time::Instant;
use tribo::curves::eval::CurveTable;
use tribo::curves::CurveLibrary;
use tribo::dynamics::{simulate_mixture, EventSteps, Method, ParticleKind, SimConfig};
use tribo::particle::size::SizeDistribution;

/// On-CPU time of the calling thread, s (Linux schedstat; NaN elsewhere).
fn thread_cpu_time_s() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

fn env_list(key: &str, default: &str) -> Vec<f64> {
    std::env::var(key)
        .unwrap_or_else(|_| default.into())
        .split(',')
        .map(|x| {
            x.trim()
                .parse()
                .unwrap_or_else(|_| panic!("{key}: numbers"))
        })
        .collect()
}

/// Least-squares slope of ln y against ln x.
fn log_slope(x: &[f64], y: &[f64]) -> f64 {
    let lx: Vec<f64> = x.iter().map(|v| v.ln()).collect();
    let ly: Vec<f64> = y.iter().map(|v| v.ln()).collect();
    let n = lx.len() as f64;
    let (mx, my) = (lx.iter().sum::<f64>() / n, ly.iter().sum::<f64>() / n);
    let sxy: f64 = lx.iter().zip(&ly).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = lx.iter().map(|a| (a - mx).powi(2)).sum();
    sxy / sxx
}

fn main() {
    let nps = env_list("NPS", "10,100,1000,10000");
    let travel = env_list("TRAVEL", "0.5")[0];
    let settle = env_list("SETTLE", "0")[0];
    let rtol = env_list("RTOL", "1e-5")[0];
    let events = match std::env::var("EVENTS").as_deref() {
        Ok("exact") => EventSteps::Exact,
        Ok("in_step") | Err(_) => EventSteps::InStep,
        Ok(other) => panic!("EVENTS: in_step or exact, not {other}"),
    };
    let method = match std::env::var("METHOD").as_deref() {
        Ok("ros34pw2") => Method::Ros34pw2,
        Ok("ros2") | Err(_) => Method::Ros2,
        Ok(other) => panic!("METHOD: ros2 or ros34pw2, not {other}"),
    };
    let machine = match std::env::var("SCALING").as_deref() {
        Ok("machine") => true,
        Ok("similarity") | Err(_) => false,
        Ok(other) => panic!("SCALING: similarity or machine, not {other}"),
    };
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("results/example-particle/library.json");
    let lib = CurveLibrary::load(&path).expect("shipped library");
    let table = CurveTable::new(&lib, "shipped library").expect("table");
    // Sizes in units of the table particle's size (reference 1 mm).
    let d_ref = 1e-3;
    let scaling = if machine {
        "machine L = (n_p/30)^(1/2) times test 1's in plan, F_g = 10 N·n_p, grain s = 1"
    } else {
        "test 1 geometry, F_g = 300 N, grain scale s = (30/n_p)^(1/2) (constant covered area)"
    };
    println!(
        "{scaling}; v_T = 0.12 m/s, travel {travel} m, rtol {rtol:.0e}, events {}, method {}, \
         shipped FE library",
        events.name(),
        method.name()
    );
    println!(
        "{:>6} {:>7} {:>7} {:>9} {:>9} {:>9} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9} {:>8} {:>8} {:>8} {:>8} {:>11} {:>12} {:>9} {:>8} {:>8}",
        "n_p",
        "s",
        "L",
        "cpu_s",
        "wall_s",
        "steps",
        "rejected",
        "to_event",
        "rhs/step",
        "flips",
        "in_step",
        "spells",
        "pos_evts",
        "pos_in",
        "transit",
        "n_fp",
        "n_eval",
        "cpu_s/sim_s",
        "us/(fp·sim_s)",
        "h0/s_mm",
        "sd/s_um",
        "mean/Fg"
    );
    let (mut xs, mut fps, mut costs) = (Vec::new(), Vec::new(), Vec::new());
    // Factors of the cost per footprint particle: steps per simulated
    // second, rhs per step, evaluated per footprint particle, CPU per
    // (rhs · evaluated particle).
    let mut factors: [Vec<f64>; 4] = Default::default();
    for &np in &nps {
        let n = np as usize;
        let (s, l) = if machine {
            (1.0, (np / 30.0).sqrt())
        } else {
            ((30.0 / np).sqrt(), 1.0)
        };
        let d = s * d_ref;
        let kind = ParticleKind {
            name: "grain".into(),
            table: &table,
            size: SizeDistribution::Table {
                sizes_m: vec![0.999 * d, 1.001 * d],
                cumulative: vec![0.0, 1.0],
            },
            reference_size_m: d_ref,
            fraction: 1.0,
        };
        let test1 = SimConfig {
            n_particles: if machine { 30 } else { n },
            travel_m: travel,
            settle_travel_m: settle,
            rtol,
            h0_initial_m: 3.9e-3 * s,
            event_steps: events,
            method,
            ..Default::default()
        };
        let mut cfg = if machine {
            test1.scaled_in_plan(l)
        } else {
            test1
        };
        assert_eq!(cfg.n_particles, n, "NPS: whole particle counts");
        cfg.effects.particle_histories = false;
        let (t0, cpu0) = (Instant::now(), thread_cpu_time_s());
        let r = simulate_mixture(&cfg, &[kind], &[]).expect("simulate");
        let (wall, cpu) = (t0.elapsed().as_secs_f64(), thread_cpu_time_s() - cpu0);
        let c = &r.counters;
        let ts = &r.timeseries;
        let i0 = r.stats_start_index;
        let m = (ts.fn_n.len() - i0) as f64;
        let t_sim = cfg.duration_s();
        let n_fp = c.footprint_particle_steps as f64 / c.steps_accepted as f64;
        let n_eval = c.particle_force_evaluations as f64 / c.rhs_evaluations as f64;
        let per_sim = cpu / t_sim;
        let h0_mean = ts.h0_m[i0..].iter().sum::<f64>() / m;
        println!(
            "{:>6} {:>7.4} {:>7.3} {:>9.3} {:>9.3} {:>9} {:>8} {:>8} {:>8.2} {:>8} {:>8} {:>8} {:>9} {:>8} {:>8} {:>8.1} {:>8.1} {:>11.4} {:>12.2} {:>9.4} {:>8.1} {:>8.4}",
            n,
            s,
            l,
            cpu,
            wall,
            c.steps_accepted,
            c.steps_rejected,
            c.steps_to_events,
            c.rhs_evaluations as f64 / c.steps_accepted as f64,
            c.contact_onsets + c.contact_releases,
            c.flips_in_step,
            c.spells_in_step,
            c.footprint_entries + c.footprint_exits + c.reentries + c.inlet_holds,
            c.positional_in_step,
            c.positional_transits,
            n_fp,
            n_eval,
            per_sim,
            per_sim / n_fp * 1e6,
            h0_mean / s * 1e3,
            (ts.h0_m[i0..].iter().map(|h| (h - h0_mean).powi(2)).sum::<f64>() / m).sqrt() / s * 1e6,
            ts.fn_n[i0..].iter().sum::<f64>() / m / cfg.f_g_n
        );
        xs.push(np);
        fps.push(n_fp);
        costs.push(per_sim);
        factors[0].push(c.steps_accepted as f64 / t_sim);
        factors[1].push(c.rhs_evaluations as f64 / c.steps_accepted as f64);
        factors[2].push(n_eval / n_fp);
        factors[3].push(cpu / c.particle_force_evaluations as f64);
    }
    if xs.len() >= 2 {
        println!(
            "exponents: CPU per simulated second ∝ n_p^{:.3}, ∝ n_fp^{:.3} (n_fp: particles at the footprint)",
            log_slope(&xs, &costs),
            log_slope(&fps, &costs)
        );
        let per_fp: Vec<f64> = costs.iter().zip(&fps).map(|(c, f)| c / f).collect();
        println!(
            "CPU per (footprint particle · simulated second) ∝ n_p^{:.3}",
            log_slope(&xs, &per_fp)
        );
        println!(
            "  its factors ∝ n_p^a: steps per simulated second {:.3}, rhs per step {:.3}, \
             evaluated per footprint particle {:.3}, CPU per particle evaluation {:.3}",
            log_slope(&xs, &factors[0]),
            log_slope(&xs, &factors[1]),
            log_slope(&xs, &factors[2]),
            log_slope(&xs, &factors[3])
        );
        for w in 1..xs.len() {
            println!(
                "  {} → {}: local exponent in n_p {:.3}",
                xs[w - 1],
                xs[w],
                (costs[w] / costs[w - 1]).ln() / (xs[w] / xs[w - 1]).ln()
            );
        }
    }
}
