//! The physics and the scene: the collision rules every engine and the validator call
//! ([`model`]), the engine's float type ([`real`]), the scene as columns ([`scene`]), and
//! generated scenes: presets, rushes, hard-disc gases ([`scenegen`]).

pub mod model;
pub mod real;
pub mod scene;
pub mod scenegen;
