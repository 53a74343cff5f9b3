//! Reports: plots and tables shared by the stages.

pub mod plot;
