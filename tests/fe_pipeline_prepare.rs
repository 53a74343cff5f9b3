//! `tribo::fe::prepare` on the example particle with the FreeFEM backend
//! (files only: the backend runs FreeFEM and gmsh just for their version
//! banners, no job is solved).

use std::path::Path;
use tribo::fe::backend::freefem::FreeFem;
use tribo::fe::job::HeightField;
use tribo::fe::levels::AccuracyLevel;
use tribo::fe::manifest::{Body, Manifest};
use tribo::fe::prepare::{prepare, PrepareOptions, MAX_DEPTH_PER_HEIGHT};
use tribo::particle::Particle;

fn example() -> Particle {
    let (v, t) = tribo::particle::example::generate_example_mesh();
    Particle::from_indexed("example", Path::new("example"), v, t)
        .unwrap()
        .0
}

fn opts(out: &Path, level: AccuracyLevel) -> PrepareOptions {
    let mut o = PrepareOptions::new(level);
    o.out_dir = out.to_path_buf();
    o
}

#[test]
fn example_jobs_cover_every_orientation_and_body_with_stable_hashes() {
    let p = example();
    let ff = FreeFem::default();
    let a = tempfile::tempdir().unwrap();
    let t0 = std::time::Instant::now();
    let s = prepare(&p, &ff, &opts(a.path(), AccuracyLevel::Draft)).unwrap();
    println!(
        "fe-prepare example draft: {} orientations, {} jobs, {:.2} s",
        s.manifest.orientations.len(),
        s.manifest.jobs.len(),
        t0.elapsed().as_secs_f64()
    );
    let m = &s.manifest;
    assert_eq!(
        s.manifest_path,
        a.path()
            .join("solver_decks/example/draft-freefem/manifest.json")
    );
    let loaded = Manifest::load(&s.manifest_path).unwrap();
    let ids = |m: &Manifest| -> Vec<(String, String)> {
        m.jobs
            .iter()
            .map(|j| (j.id.clone(), j.hash.clone()))
            .collect()
    };
    assert_eq!(ids(&loaded), ids(m));
    assert_eq!(loaded.content_hash(), m.content_hash());
    assert_eq!(m.jobs.len(), 2 * m.orientations.len());
    assert!(m.orientations.len() >= 6 && m.orientations.len().is_multiple_of(2));
    assert_eq!(m.morse, 2);
    for (i, o) in m.orientations.iter().enumerate() {
        let b = &m.orientations[o.antipode];
        for k in 0..3 {
            assert!((o.r_body[k] + b.r_body[k]).abs() < 1e-9, "antipode of {i}");
        }
        assert!((o.h_p_m - b.h_p_m).abs() < 1e-12);
        for body in Body::ALL {
            let j = m.job(i, body).expect("every orientation × body has a job");
            assert!(j.control.depth_max_m > 0.0);
            assert!(j.control.depth_max_m <= MAX_DEPTH_PER_HEIGHT * o.h_p_m + 1e-15);
            assert_eq!(j.heightfield_n % 2, 1, "origin is a grid node");
            let dir = Manifest::base_dir(&s.manifest_path).join(&j.dir);
            for f in ["indent.edp", "block.geo", "heightfield.txt", "job.json"] {
                assert!(dir.join(f).is_file(), "{}/{f}", j.id);
            }
            assert_eq!(j.commands.len(), 2);
            assert_eq!(j.commands[0].program, "gmsh");
            assert_eq!(j.commands[1].program, "FreeFem++");
        }
    }
    // Steel is harder than copper: smaller contact, smaller block.
    let (cu, st) = (
        m.job(0, Body::Copper).unwrap(),
        m.job(0, Body::Steel).unwrap(),
    );
    assert!(st.mesh.half_width_m < cu.mesh.half_width_m);
    // The first contact point is the lowest point of the height field.
    let hf = tribo::particle::lower_surface_height_field(
        &p,
        &nalgebra::Vector3::from(m.orientations[0].r_body),
        cu.heightfield_half_width_m,
        cu.heightfield_n,
    );
    let c = hf.height_m[(hf.ny / 2) * hf.nx + hf.nx / 2];
    assert!(c.abs() < 1e-12, "centre height {c}");
    assert!(hf
        .height_m
        .iter()
        .all(|&h| (0.0..=HeightField::MISS_M).contains(&h)));

    // Distinct jobs, distinct hashes (the example has no symmetry).
    let mut hashes: Vec<&str> = m.jobs.iter().map(|j| j.hash.as_str()).collect();
    hashes.sort();
    hashes.dedup();
    assert_eq!(hashes.len(), m.jobs.len());

    // Same inputs into another folder: the same hashes (paths are not hashed).
    let b = tempfile::tempdir().unwrap();
    let s2 = prepare(&p, &ff, &opts(b.path(), AccuracyLevel::Draft)).unwrap();
    let h1: Vec<&str> = m.jobs.iter().map(|j| j.hash.as_str()).collect();
    let h2: Vec<&str> = s2.manifest.jobs.iter().map(|j| j.hash.as_str()).collect();
    assert_eq!(h1, h2);
    assert_eq!(m.content_hash(), s2.manifest.content_hash());

    // Another accuracy level changes every hash.
    let s3 = prepare(&p, &ff, &opts(b.path(), AccuracyLevel::Standard)).unwrap();
    assert!(s3
        .manifest
        .jobs
        .iter()
        .all(|j| !h1.contains(&j.hash.as_str())));
    assert_ne!(m.content_hash(), s3.manifest.content_hash());

    // One extra orientation pair adds two orientations and four jobs, and
    // leaves the hashes of the jobs of the critical orientations alone.
    let mut o4 = opts(b.path(), AccuracyLevel::Draft);
    o4.extra_pairs = 1;
    let s4 = prepare(&p, &ff, &o4).unwrap();
    assert_eq!(s4.manifest.jobs.len(), m.jobs.len() + 4);
    let h4: Vec<&str> = s4.manifest.jobs.iter().map(|j| j.hash.as_str()).collect();
    assert_eq!(h4.iter().filter(|h| h1.contains(h)).count(), m.jobs.len());
}

#[test]
fn a_backend_pointed_at_a_missing_solver_names_it_and_its_install_command() {
    let ff = FreeFem {
        freefem_program: "/nonexistent/FreeFem++".into(),
        ..FreeFem::default()
    };
    let a = tempfile::tempdir().unwrap();
    let e = prepare(&example(), &ff, &opts(a.path(), AccuracyLevel::Draft)).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("/nonexistent/FreeFem++"), "{msg}");
    assert!(msg.contains("apt-get install"), "{msg}");
    assert!(msg.contains("freefem++"), "{msg}");
    assert!(!a.path().join("solver_decks").exists(), "nothing written");
}

#[test]
fn an_inconsistent_orientation_set_is_refused_before_any_job_folder_is_written() {
    use tribo::fe::prepare::{check_orientation_set, prepare_with_set};
    use tribo::particle::support::OrientationSet;
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let load = |p: &Path| -> OrientationSet {
        serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
    };
    let good = dir.join("good/orientations-6.json");
    assert_eq!(
        check_orientation_set(&load(&good), "good").unwrap(),
        [1, 0, 3, 2, 5, 4]
    );
    for (file, problem) in [
        (
            "missing-antipode.json",
            "orientation 4 r = [0.0, 0.0, 1.0] has no antipode",
        ),
        (
            "mismatched-pair.json",
            "orientation 2 (h_p = 3.2e-3 m) and its antipode 3 (h_p = 3e-3 m) differ in height",
        ),
        (
            "mismatched-kind.json",
            "orientation 4 (Max) and its antipode 5 (Saddle) differ in kind",
        ),
        (
            "duplicate-orientation.json",
            "orientations 4 and 6 are the same direction",
        ),
    ] {
        let path = dir.join("bad/orientations").join(file);
        let set = load(&path);
        let origin = path.display().to_string();
        let msg = check_orientation_set(&set, &origin)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains(&origin) && msg.contains(problem),
            "{file}: {msg}"
        );
        // fe-prepare with this set writes nothing (the check comes before
        // the solver banner and the height fields).
        let out = tempfile::tempdir().unwrap();
        let e = prepare_with_set(
            &example(),
            &set,
            &FreeFem::default(),
            &opts(out.path(), AccuracyLevel::Draft),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains(problem) && e.contains("no job folder was written"),
            "{e}"
        );
        assert_eq!(
            std::fs::read_dir(out.path()).unwrap().count(),
            0,
            "{file}: wrote files"
        );
    }
}
