//! Each crate's files import in layers, with no circle between them: this test reads every
//! `crate::` and `super::` path in a crate's sources (comments and unit-test modules left out),
//! maps each to the file of the module it names, and fails on any cycle among files, naming
//! it. A module and its own submodules (a `mod.rs` and the files beneath it) may use each
//! other: that is one unit, not a circle. The crates are the core (`core/src`), the lab
//! (`lab/src`) and the command line (`src`); the core depends on neither of the others, and
//! takes none of the lab's crates (plotting, the report's encodings, progress bars).

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Every module of the crate whose sources are in `src` (a folder of the workspace, as
/// `a::b`) and its source without comments and unit tests.
fn modules(src: &str) -> BTreeMap<String, String> {
    fn walk(dir: &Path, root: &Path, out: &mut BTreeMap<String, String>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, root, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                let rel = p.strip_prefix(root).unwrap().with_extension("");
                let mut parts: Vec<String> = rel
                    .components()
                    .map(|c| c.as_os_str().to_string_lossy().into_owned())
                    .collect();
                if parts.last().is_some_and(|l| l == "mod") {
                    parts.pop();
                }
                let name = parts.join("::");
                if name == "lib" || name == "main" {
                    continue;
                }
                let text = std::fs::read_to_string(&p).unwrap();
                // Unit tests may reach anywhere; they are not part of the layering.
                let text = match text.find("#[cfg(test)]\nmod tests") {
                    Some(i) => &text[..i],
                    None => &text[..],
                };
                let code: String = text
                    .lines()
                    .map(|l| match l.find("//") {
                        Some(i) => &l[..i],
                        None => l,
                    })
                    .collect::<Vec<_>>()
                    .join("\n");
                out.insert(name, code);
            }
        }
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join(src);
    let mut out = BTreeMap::new();
    walk(&root, &root, &mut out);
    out
}

/// The longest prefix of `path` (`a::b::item`) that is a module.
fn resolve(path: &str, mods: &BTreeMap<String, String>) -> Option<String> {
    let parts: Vec<&str> = path.split("::").collect();
    (1..=parts.len())
        .rev()
        .map(|k| parts[..k].join("::"))
        .find(|m| mods.contains_key(m))
}

/// The paths after `prefix` in `code`: `prefix::a::b` and the groups of `prefix::{a, b::c}`.
fn paths_after(code: &str, prefix: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find(prefix) {
        let before = rest[..i].chars().last();
        rest = &rest[i + prefix.len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        if let Some(group) = rest.strip_prefix('{') {
            let end = group.find("};").or_else(|| group.find('}')).unwrap_or(0);
            out.extend(
                group[..end]
                    .split([',', '\n', ' '])
                    .map(|p| p.trim_matches(|c: char| c == '{' || c == '}' || c.is_whitespace()))
                    .filter(|p| !p.is_empty())
                    .map(|p| p.split("::{").next().unwrap().to_string()),
            );
        } else {
            let end = rest
                .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
                .unwrap_or(rest.len());
            out.push(rest[..end].trim_end_matches(':').to_string());
        }
    }
    out
}

/// The files each file imports from, parents and children left out.
fn edges(mods: &BTreeMap<String, String>) -> BTreeMap<String, BTreeSet<String>> {
    let related = |a: &str, b: &str| {
        a == b || a.starts_with(&format!("{b}::")) || b.starts_with(&format!("{a}::"))
    };
    mods.iter()
        .map(|(m, code)| {
            let parent = m.rsplit_once("::").map_or("", |p| p.0);
            let mut to = BTreeSet::new();
            let supers = paths_after(code, "super::").into_iter().map(|p| {
                if parent.is_empty() {
                    p
                } else {
                    format!("{parent}::{p}")
                }
            });
            for p in paths_after(code, "crate::").into_iter().chain(supers) {
                if let Some(t) = resolve(&p, mods)
                    && !related(m, &t)
                {
                    to.insert(t);
                }
            }
            (m.clone(), to)
        })
        .collect()
}

/// A cycle of `g`, if it has one (depth-first search with colours).
fn cycle(g: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        v: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(v.to_string(), 1);
        path.push(v.to_string());
        for w in &g[v] {
            match state.get(w.as_str()).copied().unwrap_or(0) {
                0 => {
                    if let Some(c) = visit(w, g, state, path) {
                        return Some(c);
                    }
                }
                1 => {
                    let i = path.iter().position(|p| p == w).unwrap();
                    let mut c = path[i..].to_vec();
                    c.push(w.clone());
                    return Some(c);
                }
                _ => {}
            }
        }
        path.pop();
        state.insert(v.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for v in g.keys() {
        if state.get(v.as_str()).copied().unwrap_or(0) == 0
            && let Some(c) = visit(v, g, &mut state, &mut Vec::new())
        {
            return Some(c);
        }
    }
    None
}

/// The crate in `src` has no import circle; it has at least `least` modules.
fn no_circle(src: &str, least: usize) -> BTreeMap<String, BTreeSet<String>> {
    let mods = modules(src);
    assert!(
        mods.len() >= least,
        "{src}: found only {} modules",
        mods.len()
    );
    let g = edges(&mods);
    if let Some(c) = cycle(&g) {
        panic!(
            "{src}: an import circle between files: {} (move what both need beneath both)",
            c.join(" -> ")
        );
    }
    g
}

#[test]
fn no_file_of_a_crate_imports_in_a_circle() {
    let g = no_circle("core/src", 70);
    // The reader sees what it must: the engine uses the model, the step its kernels.
    assert!(
        g["engine::reference"].contains("physics::model"),
        "{:?}",
        g["engine::reference"]
    );
    assert!(
        g["engine::step"].contains("kernels::binning"),
        "{:?}",
        g["engine::step"]
    );
    no_circle("lab/src", 8);
    no_circle("src", 4);
}

/// The core's folders are its layers, in the order its `lib.rs` lists them (`//! - [`a`],
/// [`b`]: ...`): a file of one folder uses only the folders listed before its own.
#[test]
fn the_cores_folders_are_layers_in_the_order_lib_rs_lists() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let lib = std::fs::read_to_string(root.join("core/src/lib.rs")).unwrap();
    let mut order: Vec<String> = Vec::new();
    for line in lib.lines().filter_map(|l| l.strip_prefix("//! - ")) {
        let names = line.split(':').next().unwrap_or("");
        for part in names.split("[`").skip(1) {
            let name = part.split('`').next().unwrap().trim_start_matches("mod@");
            order.push(name.to_string());
        }
    }
    let declared: BTreeSet<String> = lib
        .lines()
        .filter_map(|l| l.strip_prefix("pub mod "))
        .map(|l| l.trim_end_matches(';').to_string())
        .collect();
    assert_eq!(
        order.iter().cloned().collect::<BTreeSet<_>>(),
        declared,
        "lib.rs's list of layers names every public module once"
    );
    let top = |m: &str| m.split("::").next().unwrap().to_string();
    let rank = |m: &str| order.iter().position(|o| *o == top(m));
    for (file, uses) in no_circle("core/src", 70) {
        let Some(mine) = rank(&file) else { continue };
        for used in uses {
            if let Some(theirs) = rank(&used) {
                assert!(
                    theirs <= mine,
                    "core/src {file} uses {used}: the layer {} is listed after {} in lib.rs",
                    top(&used),
                    top(&file)
                );
            }
        }
    }
}

/// The core builds without the lab: none of the lab's crates among its dependencies, and no
/// path into the lab or the command line in its sources.
#[test]
fn the_core_takes_nothing_of_the_lab() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let manifest = std::fs::read_to_string(root.join("core/Cargo.toml")).unwrap();
    let deps = manifest
        .split("[dependencies]")
        .nth(1)
        .and_then(|rest| rest.split("\n[").next())
        .expect("core/Cargo.toml has a [dependencies] table");
    for lab in [
        "plotters",
        "base64",
        "indicatif",
        "csv",
        "toml",
        "collide-lab",
        "ab_glyph",
    ] {
        assert!(
            !deps.lines().any(|l| l.trim_start().starts_with(lab)),
            "the core depends on {lab}, a crate of the lab's"
        );
    }
    for (name, code) in modules("core/src") {
        for lab in ["collide_lab", "plotters::", "include_bytes!(\"../../lab"] {
            assert!(!code.contains(lab), "core/src {name} names {lab}");
        }
    }
}

/// The checker finds a circle where there is one.
#[test]
fn the_checker_sees_a_circle() {
    let mut mods = BTreeMap::new();
    mods.insert("a".to_string(), "use crate::b::X;".to_string());
    mods.insert("b".to_string(), "use crate::{c::Y, d};".to_string());
    mods.insert("c".to_string(), "fn f() { super::a::g() }".to_string());
    mods.insert("d".to_string(), String::new());
    let g = edges(&mods);
    assert_eq!(g["b"], BTreeSet::from(["c".to_string(), "d".to_string()]));
    let c = cycle(&g).expect("a -> b -> c -> a");
    assert_eq!(c.first(), c.last());
    assert_eq!(c.len(), 4);
    mods.insert("c".to_string(), String::new());
    assert_eq!(cycle(&edges(&mods)), None);
}
