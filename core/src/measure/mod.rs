//! What a run measures and checks: the validator of `MODEL.md`'s rules ([`validate`]), the
//! physical observables ([`observe`]), accuracy against the model ([`accuracy`]), and the
//! error budget's model and record ([`budget`]).

pub mod accuracy;
pub mod budget;
pub mod observe;
pub mod validate;
