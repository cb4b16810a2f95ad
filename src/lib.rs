//! `collide`: a lock-free, explicit-thread simulator of elastic hard discs in a square box.
//!
//! The pipeline of a step, one module per phase: [`binning`] (move and the atomic counting
//! sort), [`detect`] (overlapping pairs), [`resolve`] (race-free resolution strategies), all
//! run by the [`team`] of pinned workers in [`engine::pinned`]. The physics is in [`model`],
//! the file formats in [`format`], the validator in [`validate`].
//!
//! ```
//! use collide::engine::{EngineKind, RunConfig};
//! use collide::scenegen::{generate, GenParams};
//!
//! // 500 discs rushing to a corner, validated at every step by the library's own validator.
//! let mut scene = generate(&GenParams { n: 500, l: 300, r: 5, steps: 20, vmin: 2.0, vmax: 5.0, seed: 7 });
//! let cfg = RunConfig { threads: 3, pin: collide::team::Pinning::None, ..RunConfig::default() };
//! let out = collide::run::simulate(&mut scene, EngineKind::Pinned, &cfg, None, true).unwrap();
//! assert_eq!(out.validation, Some(None)); // checked, and every step valid
//! assert_eq!(out.steps.len(), 20);
//! ```

#![warn(missing_docs)]

pub mod accuracy;
pub mod binning;
pub mod cli;
pub mod config;
pub mod decompose;
pub mod detect;
pub mod engine;
pub mod error;
pub mod experiment;
pub mod format;
pub mod governor;
pub mod grid;
pub mod model;
pub mod real;
pub mod render;
pub mod resolve;
pub mod run;
pub mod scene;
pub mod scenegen;
pub mod stats;
pub mod team;
pub mod validate;
pub mod world;
