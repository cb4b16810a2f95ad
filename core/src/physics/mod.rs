//! The physics and the scene: the collision rules every engine and the validator call
//! ([`model`]), the engine's float type ([`real`]), the scene as columns ([`scene`]), and
//! generated scenes: presets, rushes, hard-disc gases ([`scenegen`]); sums kept exactly, in
//! any order ([`sum`]), and the per-disc sums of the observables made of them ([`moments`]).

pub mod model;
pub mod moments;
pub mod real;
pub mod scene;
pub mod scenegen;
pub mod sum;
