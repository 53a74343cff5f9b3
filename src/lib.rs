//! # tribo
//!
//! Hard, non-spherical particles in tribological three-body systems (a lapping
//! tribometer): abrasive grains in the gap between a rotating copper disc
//! (body 1) and a loaded 16MnCr5 specimen (body 2).
//!
//! The pipeline, each stage reading only the previous stage's output type
//! (see `ARCHITECTURE.md` and `docs/model.md`):
//!
//! particle ([`particle`]) → orientation set ([`orient`]) → FE jobs ([`fe`])
//! → curve library ([`curves`]) → trajectory ([`dynamics`]) → topography
//! ([`topography`]). Scenes ([`scene`]) say which effects run; [`report`]
//! draws plots. Units are SI everywhere inside the program.

pub mod curves;
pub mod dynamics;
pub mod fe;
pub mod orient;
pub mod particle;
pub mod ranges;
pub mod report;
pub mod scene;
pub mod slurm;
pub mod toolcheck;
pub mod topography;
pub mod util;
