//! Support orientations (SPEC §1.1) against analytic references.

use std::path::Path;
use tribo::particle::shapes::{box_mesh, ellipsoid_mesh};
use tribo::particle::support::{support_orientations_with, CriticalKind, SupportOptions};
use tribo::particle::Particle;

#[test]
fn scratch_ellipsoid() {
    for level in [3, 4, 5, 6] {
        let (v, t) = ellipsoid_mesh([3e-3, 2e-3, 1e-3], level);
        let p = Particle::from_indexed("e", Path::new("e"), v, t).unwrap().0;
        for merge in [0.0, 5.0f64] {
            let opt = SupportOptions { merge_angle_rad: merge.to_radians(), ..Default::default() };
            let t0 = std::time::Instant::now();
            let (s, st) = support_orientations_with(&p, 0, &opt);
            println!("level {level} merge {merge} max {} min {} saddle {} morse {} h {} {} {:?} {:?}", s.n_max, s.n_min, s.n_saddle, s.morse, s.h_min_m, s.h_max_m, st, t0.elapsed());
        }
    }
}
