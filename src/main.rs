//! The `collide` command: the core's runs (`collide run`, `gen`, `check`, the course's form)
//! and the lab's subcommands (`sweep`, `plot`, `chart`, `render`, `report`); see
//! `collide --help`.

mod cli;

fn main() {
    std::process::exit(cli::main());
}
