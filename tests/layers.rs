//! The crate's files import in layers, with no circle between them: this test reads every
//! `crate::` and `super::` path in `src/` (comments and unit-test modules left out), maps each
//! to the file of the module it names, and fails on any cycle among files, naming it. A module
//! and its own submodules (a `mod.rs` and the files beneath it) may use each other: that is
//! one unit, not a circle.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Every module of `src/` (as `a::b`) and its source without comments and unit tests.
fn modules() -> BTreeMap<String, String> {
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
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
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

#[test]
fn no_file_of_the_crate_imports_in_a_circle() {
    let mods = modules();
    assert!(mods.len() > 40, "found only {} modules", mods.len());
    let g = edges(&mods);
    // The reader sees what it must: the engine uses the model, the CLI the engines.
    assert!(
        g["engine::reference"].contains("model"),
        "{:?}",
        g["engine::reference"]
    );
    assert!(
        g["cli::simulate"].contains("run"),
        "{:?}",
        g["cli::simulate"]
    );
    if let Some(c) = cycle(&g) {
        panic!(
            "an import circle between files: {} (move what both need beneath both)",
            c.join(" -> ")
        );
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
