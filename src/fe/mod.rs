//! FE stage (docs/model.md §1.2, §1.3): prepare indentation jobs, run them with an
//! external solver backend, post-process them with Eq. 1 into a curve library.

pub mod backend;
pub mod bands;
pub mod calculix;
pub mod calculix3d;
pub mod error;
pub mod job;
pub mod levels;
pub mod manifest;
#[cfg(feature = "meshio")]
pub mod meshio;
pub mod post;
pub mod prepare;
pub mod reference;
pub mod run;
pub mod slurm;
pub mod sphere;
