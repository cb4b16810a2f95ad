//! `collide`: a lock-free, explicit-thread simulator of elastic hard discs in a square box:
//! the core library. The command (`collide --help`) is the workspace's root crate,
//! `collide-cli`; the lab around it (sweeps, fits, charts, the report, rendering) is
//! `collide-lab`; the Python module wraps this crate alone.
//!
//! The crate is layered like a step, one folder a layer, each using only those above it in
//! this list:
//! - [`error`], [`interrupt`]: errors as values; SIGINT and SIGTERM;
//! - [`geometry`]: the grid of cells, the reach of a supercell, strips of rows for MPI ranks;
//! - [`physics`]: the collision rules ([`physics::model`]), the float type, the scene as
//!   columns, generated scenes;
//! - [`team`]: the pinned worker team: barrier, pins, shared slices, neighbour progress;
//! - [`state`]: a step's shared state (`state::world`), the settings and what each engine
//!   and strategy can do ([`state::config`]), when a step's passes stop;
//! - [`kernels`]: the phase kernels, move and counting sort (`kernels::binning`),
//!   overlapping pairs (`kernels::detect`), the resolution strategies
//!   ([`kernels::resolve`]);
//! - [`mod@format`]: readers, writers, checkpoints;
//! - [`engine`]: the drivers, the step written once (`engine::step`) and its executors (the
//!   pinned team, rayon, MPI), the serial reference, the exact event-driven engine, and their
//!   per-phase statistics ([`engine::stats`]);
//! - [`measure`]: the validator, the observables, accuracy, the error budget's model;
//! - [`run`], [`options`], [`budget`]: the run driver with its observers; the run's options
//!   as words; the error budget (`--max-error`: a pilot, the fitted error model of
//!   [`measure::budget`], the cheapest setting within it).
//!
//! Two sources are named throughout. "The course" is the parallel-programming course this
//! problem comes from: its model, validity rules and file formats are `MODEL.md`, and its
//! public inputs `data/`, in the `shared/` folder beside the checkout (`../shared/`). "The
//! seed report" is the OpenMP design report the project grew from (grid binning, overlap
//! lists, directional cell and supercell passes, a connected-component variant), in
//! `../shared/seed/`.
//!
//! # A scene built in code, run by an engine, watched step by step, validated
//!
//! ```
//! use collide::engine::{self, EngineKind, RunConfig, StepInfo, StepObserver};
//! use collide::physics::scene::Scene;
//! use collide::measure::validate::Validator;
//!
//! // Two discs of radius 1 in a 20 x 20 box, heading for each other, for 10 steps.
//! let mut scene = Scene::new(20.0, 1.0, 10);
//! scene.push(6.0, 10.0, 1.0, 0.0);
//! scene.push(14.0, 10.0, -1.0, 0.0);
//!
//! // An observer sees the state after every step (in id order) and can check it.
//! struct Watch { validator: Validator, collisions: u64 }
//! impl StepObserver for Watch {
//!     fn after_step(&mut self, s: &Scene, info: &StepInfo) -> collide::error::Result<()> {
//!         self.collisions += info.collisions;
//!         self.validator.check(info.step, s); // MODEL.md's rules, with its tolerances
//!         Ok(())
//!     }
//! }
//! let mut watch = Watch { validator: Validator::new(&scene, 10), collisions: 0 };
//! let cfg = RunConfig { threads: 2, pin: collide::team::Pinning::None, ..RunConfig::default() };
//! engine::make(EngineKind::Pinned, &cfg).run(&mut scene, &mut watch).unwrap();
//!
//! assert_eq!(watch.collisions, 1); // they met once and exchanged velocities
//! assert_eq!(watch.validator.report(), None); // every step valid
//! assert!(scene.vx[0] < 0.0 && scene.vx[1] > 0.0);
//! ```
//!
//! # Generated scenes, the run driver and its observers
//!
//! [`run::simulate`] attaches the trace writer and the validator for you, and the generator
//! ([`physics::scenegen`]) makes the course's kinds of scene:
//!
//! ```
//! use collide::engine::{EngineKind, RunConfig};
//! use collide::physics::scenegen::{generate, GenParams};
//!
//! // 500 discs rushing to a corner, validated at every step by the library's own validator.
//! let mut scene = generate(&GenParams { n: 500, l: 300, r: 5, steps: 20, vmin: 2.0, vmax: 5.0, seed: 7 });
//! let cfg = RunConfig { threads: 3, pin: collide::team::Pinning::None, ..RunConfig::default() };
//! let out = collide::run::simulate(&mut scene, EngineKind::Pinned, &cfg, None, true).unwrap();
//! assert_eq!(out.validation, Some(None)); // checked, and every step valid
//! assert_eq!(out.steps.len(), 20);
//! ```
//!
//! Results are bit-for-bit the same for every engine but the reference (which walks its own
//! serial order) and every thread count; `examples/embed.rs` is a whole program built on this.

#![warn(missing_docs)]

pub mod budget;
pub mod engine;
pub mod error;
pub mod format;
pub mod geometry;
pub mod interrupt;
pub mod kernels;
pub mod measure;
pub mod options;
pub mod physics;
pub mod run;
pub mod state;
pub mod team;
#[cfg(test)]
mod testing;
