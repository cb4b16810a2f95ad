//! Experiments: study definitions (`experiments/*.toml`), the sweep that runs them, the plots
//! drawn from its CSV, and the Amdahl / Karp-Flatt fit of measured speed-ups.

pub mod fit;
pub mod plot;
pub mod study;
pub mod sweep;
