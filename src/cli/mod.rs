//! Subcommands of the `tribo` binary, one module each.

pub mod fe_prepare;
pub mod fe_run;
pub mod simulate;
pub mod accuracy;
pub mod doe;
pub mod run;
pub mod particle;
pub mod doctor;
