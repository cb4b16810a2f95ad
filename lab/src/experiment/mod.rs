//! Experiments: study definitions (`experiments/*.toml`), the sweep that runs them, the plots
//! drawn from its CSV, the Amdahl / Karp-Flatt fit of measured speed-ups, and the HTML lab
//! report that gathers them.

pub mod compare;
pub mod fit;
pub mod plot;
pub mod report;
pub mod study;
pub mod sweep;

use collide::state::config::{EngineCaps, EngineKind};

/// The capabilities of the engine a study or a results row names (by its command-line name).
fn caps(engine: &str) -> Option<EngineCaps> {
    EngineKind::from_name(engine).map(EngineKind::caps)
}

/// Whether the engine named `engine` runs over MPI ranks (started under `mpirun`).
pub fn runs_ranks(engine: &str) -> bool {
    caps(engine).is_some_and(|c| c.ranks)
}

/// Whether the engine named `engine` runs one thread whatever `-t` says (the yardstick).
pub fn one_thread(engine: &str) -> bool {
    caps(engine).is_some_and(|c| !c.threads)
}

/// Whether the engine named `engine` runs the time-stepped model (not the exact engine).
pub fn time_stepped(engine: &str) -> bool {
    caps(engine).is_none_or(|c| c.time_stepped)
}

/// Whether `engine` names the pinned team, the engine the scaling charts follow.
pub fn is_pinned(engine: &str) -> bool {
    engine == EngineKind::Pinned.name()
}

/// Whether the engine named `engine` resolves with a `--strategy` (the reference and exact
/// engines do not, whatever a row's `strategy` field says).
pub fn takes_strategy(engine: &str) -> bool {
    caps(engine).is_none_or(|c| c.strategies)
}

/// A configuration's name in labels and tables: its engine, and its strategy where the engine
/// uses one (older results files name one for the reference engine too).
pub fn engine_label(engine: &str, strategy: &str) -> String {
    if takes_strategy(engine) && !strategy.is_empty() {
        format!("{engine} {strategy}")
    } else {
        engine.to_string()
    }
}
