//! `notes/options.md` is the command line's own help, word for word: clap's long help of
//! `collide run` and `collide gen` is the one source of truth for what every option means,
//! and this test fails when the page and the binary disagree. `make options-doc` (this test
//! with `COLLIDE_BLESS=1`) writes the page anew.

use std::path::Path;

fn help(args: &[&str]) -> String {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_collide"))
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{args:?} failed");
    String::from_utf8(o.stdout).unwrap()
}

fn page() -> String {
    let mut page = String::from(
        "# Options of `collide run` and `collide gen`\n\n\
         This page is `collide run --help` and `collide gen --help` word for word (`-h` gives \
         the one-line summary of each option). The command line is the one source of truth: \
         `tests/options_doc.rs` fails when this page and the binary disagree, and `make \
         options-doc` writes it anew. Written by `make options-doc`; do not edit by hand.\n",
    );
    for cmd in ["run", "gen"] {
        page.push_str(&format!(
            "\n## collide {cmd}\n\n```text\n{}```\n",
            help(&[cmd, "--help"])
        ));
    }
    page
}

#[test]
fn the_options_page_is_the_command_lines_help() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("notes/options.md");
    let want = page();
    if std::env::var_os("COLLIDE_BLESS").is_some() {
        std::fs::write(&path, &want).unwrap();
    }
    let have = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        have == want,
        "notes/options.md differs from `collide run --help` and `collide gen --help`: run `make options-doc`"
    );
    // The options that carry most of the page's weight are really there.
    for opt in [
        "--engine",
        "--trace",
        "--team",
        "--rows",
        "--checkpoint",
        "--observe",
    ] {
        assert!(have.contains(opt), "{opt} missing from notes/options.md");
    }
}
