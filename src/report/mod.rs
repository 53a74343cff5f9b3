//! Reports: plots and tables shared by the stages.

pub mod plot;
pub mod stats;
pub mod doe;
pub mod accuracy;
