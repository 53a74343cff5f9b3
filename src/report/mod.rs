//! Reports: plots and tables shared by the stages.

pub mod accuracy;
pub mod doe;
pub mod plot;
pub mod stats;
