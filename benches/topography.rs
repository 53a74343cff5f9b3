//! Topography stamping benchmark (filled in below by the topography stage).
fn main() {}
