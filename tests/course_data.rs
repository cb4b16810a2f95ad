//! The course's inputs that the tests read live in `tests/data/`, so a clone anywhere passes
//! its tests. Where the course's own folder sits beside the checkout (`../shared/data`, as on
//! the project's machines and in its CI), the copy must be byte for byte what the course
//! publishes, with no file missing on either side.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Every file under `root`, by its path relative to `root`.
fn files(root: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut todo = vec![root.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else if p.extension().is_some_and(|x| x == "in") {
                let rel = p.strip_prefix(root).unwrap().to_path_buf();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

#[test]
fn the_copy_is_the_course_s_inputs() {
    let ours = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let mine = files(&ours);
    // Every recipe the tests name is there: 3 hand-made scenes, 7 small, 3 standard.
    for (dir, n) in [("correctness", 3), ("small", 7), ("standard", 3)] {
        let k = mine.keys().filter(|p| p.starts_with(dir)).count();
        assert_eq!(k, n, "tests/data/{dir} holds {k} inputs, not {n}");
    }
    let course = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data");
    if !course.is_dir() {
        eprintln!(
            "the course's folder {} is not beside this checkout: the copy in tests/data is used as it is",
            course.display()
        );
        return;
    }
    let theirs = files(&course);
    let (a, b): (Vec<_>, Vec<_>) = (mine.keys().collect(), theirs.keys().collect());
    assert_eq!(a, b, "tests/data and ../shared/data hold different files");
    for (p, bytes) in &theirs {
        assert!(
            mine[p] == *bytes,
            "tests/data/{} differs from the course's ../shared/data/{}",
            p.display(),
            p.display()
        );
    }
}
