//! What a run measures and checks: the validator of `MODEL.md`'s rules ([`validate`]), the
//! physical observables ([`observe`]), and accuracy against the model ([`accuracy`]).

pub mod accuracy;
pub mod observe;
pub mod validate;
