//! `collide`: a lock-free, explicit-thread simulator of elastic hard discs in a square box.
//!
//! The pipeline of a step, one module per phase: [`binning`] (move and the atomic counting
//! sort), [`detect`] (overlapping pairs), [`resolve`] (race-free resolution strategies), all
//! run by the [`team`] of pinned workers in [`engine::pinned`]. The physics is in [`model`],
//! the file formats in [`format`], the validator in [`validate`].

#![warn(missing_docs)]

pub mod accuracy;
pub mod binning;
pub mod cli;
pub mod detect;
pub mod engine;
pub mod error;
pub mod experiment;
pub mod format;
pub mod grid;
pub mod model;
pub mod render;
pub mod resolve;
pub mod run;
pub mod scene;
pub mod scenegen;
pub mod stats;
pub mod team;
pub mod validate;
