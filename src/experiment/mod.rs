//! Experiments: study definitions (`experiments/*.toml`), the sweep that runs them, the plots
//! drawn from its CSV, the Amdahl / Karp-Flatt fit of measured speed-ups, and the HTML lab
//! report that gathers them.

pub mod fit;
pub mod plot;
pub mod report;
pub mod study;
pub mod sweep;
