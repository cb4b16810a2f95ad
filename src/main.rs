//! The `collide` command. All logic lives in the library; see `collide --help`.

fn main() {
    std::process::exit(collide::cli::main());
}
