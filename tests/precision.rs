//! `--precision f32`: the same engine code in single precision. It must stay valid where it
//! can hold the scene, independent of the thread count, and refuse a scene it cannot hold.

mod common;
use collide::engine::{EngineKind, RunConfig};
use collide::kernels::resolve::StrategyKind;
use collide::physics::real::Precision;
use common::*;

fn f32_cfg(threads: usize) -> RunConfig {
    RunConfig {
        precision: Precision::F32,
        ..cfg(threads)
    }
}

#[test]
fn f32_validates_on_the_shared_inputs() {
    let mut files = inputs("standard");
    files.extend(inputs("small"));
    files.extend(inputs("correctness"));
    for f in files {
        let s = load(&f);
        for kind in [EngineKind::Pinned, EngineKind::Rayon] {
            run_checked(&s, kind, &f32_cfg(2));
        }
    }
    let d = dense();
    for strategy in [
        StrategyKind::Cell,
        StrategyKind::Supercell,
        StrategyKind::Rows,
        StrategyKind::Components,
        StrategyKind::GraphColor,
    ] {
        let c = RunConfig {
            strategy,
            ..f32_cfg(3)
        };
        run_checked(&d, EngineKind::Pinned, &c);
    }
}

#[test]
fn f32_is_bit_identical_across_thread_counts_and_differs_from_f64() {
    let s = dense();
    let base = run(&s, EngineKind::Pinned, &f32_cfg(1));
    for t in [2, 3, 5, 8] {
        assert_same(
            &base,
            &run(&s, EngineKind::Pinned, &f32_cfg(t)),
            &format!("f32 T = {t}"),
        );
    }
    assert_same(&base, &run(&s, EngineKind::Rayon, &f32_cfg(3)), "f32 rayon");
    // Every value went through f32: it is exactly an f32, and the f64 run differs.
    assert!(
        base.x
            .iter()
            .chain(&base.vx)
            .all(|&v| (v as f32) as f64 == v)
    );
    let f64_run = run(&s, EngineKind::Pinned, &cfg(2));
    assert!(
        (0..s.n()).any(|i| f64_run.vx[i] != base.vx[i]),
        "f32 and f64 runs are identical: the precision flag did nothing"
    );
}

#[test]
fn f32_refuses_a_box_it_cannot_hold_and_warns_on_a_course_scene() {
    let dir = tmpdir("f32");
    let huge = dir.join("huge.in");
    std::fs::write(
        &huge,
        "2\n1000000000\n1\n3\n0 10.5 10.5 1.0 1.0\n1 500000000.25 5.5 -1.0 0.0\n",
    )
    .unwrap();
    let out = dir.join("huge.out");
    let o = collide(&[
        "run",
        huge.to_str().unwrap(),
        "--precision",
        "f32",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("cannot hold"), "{}", stderr(&o));
    assert!(!out.exists());
    // In f64 the same box runs.
    collide_ok(&["run", huge.to_str().unwrap(), "-q"]);
    let std9 = data("standard/10k_density_0.9.in");
    let o = collide_ok(&[
        "run",
        std9.to_str().unwrap(),
        "--precision",
        "f32",
        "--check",
    ]);
    let err = stderr(&o);
    assert!(err.contains("warning: --precision f32"), "{err}");
    assert!(err.contains("approach tolerance raised"), "{err}");
    let o = collide(&[
        "run",
        std9.to_str().unwrap(),
        "--precision",
        "f32",
        "--engine",
        "reference",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}
