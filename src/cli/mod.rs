//! Subcommands of the `tribo` binary, one module each.

pub mod accuracy;
pub mod doctor;
pub mod doe;
pub mod fe_prepare;
pub mod fe_run;
pub mod particle;
pub mod run;
pub mod simulate;
