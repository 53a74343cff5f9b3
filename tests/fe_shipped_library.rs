//! The shipped curve library is reproducible from the repository:
//! `fe-prepare --builtin example --accuracy draft` (dolfinx) plans its jobs
//! under the hashes its provenance lists, every one of them has its result
//! in `results/cache/`, and post-processing those results (Eq. 1) gives the
//! shipped curves number for number. So `fe-run` on that manifest rebuilds
//! the library without solving a job, and a change that moves a job hash
//! (template, sizing, versions) shows here.

use std::path::Path;
use tribo::curves::CurveLibrary;
use tribo::fe::backend::dolfinx::Dolfinx;
use tribo::fe::levels::AccuracyLevel;
use tribo::fe::post::{build_library, PostOptions};
use tribo::fe::prepare::{prepare, PrepareOptions};
use tribo::fe::run::collect_cached;
use tribo::particle::Particle;

#[test]
fn the_shipped_library_is_the_post_processing_of_its_cached_jobs() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let shipped_path = repo.join("results/example-particle/library.json");
    let shipped = CurveLibrary::load(&shipped_path).unwrap();
    let out = tempfile::tempdir().unwrap();
    let mut opts = PrepareOptions::new(AccuracyLevel::Draft);
    opts.out_dir = out.path().to_path_buf();
    let s = prepare(&Particle::builtin_example(), &Dolfinx::default(), &opts).unwrap();
    let m = &s.manifest;

    let listed: std::collections::BTreeMap<&str, &str> = shipped.provenance.details["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| (l["id"].as_str().unwrap(), l["hash"].as_str().unwrap()))
        .collect();
    assert_eq!(listed.len(), m.jobs.len());
    for j in &m.jobs {
        assert_eq!(
            listed.get(j.id.as_str()).copied(),
            Some(j.hash.as_str()),
            "job {}: fe-prepare plans another hash than the shipped library lists \
             (templates, sizing or solver versions changed: rebuild the library)",
            j.id
        );
    }

    let results = collect_cached(m, &repo.join("results"));
    let missing: Vec<&str> = m
        .jobs
        .iter()
        .filter(|j| !results.contains_key(&j.id))
        .map(|j| j.id.as_str())
        .collect();
    assert!(missing.is_empty(), "not in results/cache: {missing:?}");

    let rebuilt = build_library(m, &s.manifest_path, &results, &PostOptions::default()).unwrap();
    assert_eq!(rebuilt.force_grid_n, shipped.force_grid_n);
    assert_eq!(rebuilt.orientations.len(), shipped.orientations.len());
    for (i, (a, b)) in rebuilt
        .orientations
        .iter()
        .zip(&shipped.orientations)
        .enumerate()
    {
        assert_eq!(
            serde_json::to_value(a).unwrap(),
            serde_json::to_value(b).unwrap(),
            "orientation {i}"
        );
    }
}
