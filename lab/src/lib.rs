//! `collide-lab`: the lab around the simulator. Studies (`experiments/*.toml`) run as sweeps
//! of `collide run` with warm-ups and repetitions ([`experiment::sweep`]); their results are
//! fitted ([`experiment::fit`]), drawn as charts ([`experiment::plot`]) and gathered into the
//! HTML lab report ([`experiment::report`]); [`render`] draws a run's frames and its GIF.
//! The simulator itself is the core crate, `collide`, which knows nothing of any of this.

#![warn(missing_docs)]

pub mod experiment;
pub mod render;
