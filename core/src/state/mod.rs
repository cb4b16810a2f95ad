//! A step's shared state and the run's settings: the world every phase works on
//! (`world`), its cells and supercells ([`layout`]) and the team's loop-control words
//! (`control`), the settings and what each engine and strategy can do ([`config`]), where a run starts
//! and where checkpoints go ([`start`]), and
//! when a step's passes stop ([`governor`]).

pub mod config;
pub(crate) mod control;
pub mod governor;
pub mod layout;
pub mod start;
pub(crate) mod world;
