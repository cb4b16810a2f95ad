//! The validator catches planted faults: a validator that cannot fail is worthless.

mod common;
use collide::engine::{EngineKind, StepInfo, StepObserver};
use collide::error::Result;
use collide::measure::validate::{Rule, check_ids, check_step};
use collide::physics::scene::Scene;
use common::*;

/// A valid pair of consecutive states from a real run of a small scene.
fn states() -> (Scene, Scene) {
    struct Keep(Vec<Scene>);
    impl StepObserver for Keep {
        fn after_step(&mut self, s: &Scene, _: &StepInfo) -> Result<()> {
            self.0.push(s.clone());
            Ok(())
        }
    }
    let mut s = load(&data("small/random30.in"));
    s.steps = 6;
    let mut k = Keep(Vec::new());
    collide::engine::make(EngineKind::Reference, &cfg(1))
        .run(&mut s, &mut k)
        .unwrap();
    (k.0[4].clone(), k.0[5].clone())
}

fn rules(before: &Scene, now: &Scene) -> Vec<Rule> {
    check_step(6, before, now).iter().map(|v| v.rule).collect()
}

#[test]
fn unchanged_run_is_valid() {
    let (a, b) = states();
    assert_eq!(rules(&a, &b), vec![]);
}

#[test]
fn catches_a_changed_velocity() {
    let (a, mut b) = states();
    b.vx[17] += 0.01;
    let r = rules(&a, &b);
    assert!(r.contains(&Rule::Energy), "{r:?}");
}

#[test]
fn catches_a_moved_disc() {
    let (a, mut b) = states();
    // Beyond both tolerances: 0.5 absolute, and relative to y (< 200) at least 2.5e-3.
    b.y[3] += 0.5;
    let v = check_step(6, &a, &b);
    assert!(
        v.iter()
            .any(|v| v.rule == Rule::Position && v.ids == vec![3]),
        "{v:?}"
    );
}

#[test]
fn catches_an_unresolved_collision() {
    let (a, mut b) = states();
    // Put disc 1 just right of disc 0 and send them at each other: an overlapping pair moving
    // closer. (The position rule fires for disc 1 too; the pair rule must fire on its own.)
    let (x, y) = (b.x[0], b.y[0]);
    b.x[1] = x + 1.5 * b.r;
    b.y[1] = y;
    b.vx[0] = 0.3;
    b.vx[1] = -0.3;
    let v = check_step(6, &a, &b);
    assert!(
        v.iter()
            .any(|v| v.rule == Rule::Pair && v.ids == vec![0, 1]),
        "{v:?}"
    );
}

#[test]
fn catches_a_wall_collision_and_momentum_change() {
    let (a, mut b) = states();
    b.x[5] = -1.0;
    b.vx[5] = -0.2;
    let r = rules(&a, &b);
    assert!(r.contains(&Rule::Wall), "{r:?}");
    let (a, mut b) = states();
    // Turn a free disc around: energy unchanged, momentum not.
    let i = (0..b.n())
        .find(|&i| {
            b.x[i] > 20.0
                && b.x[i] < b.l - 20.0
                && b.y[i] > 20.0
                && b.y[i] < b.l - 20.0
                && b.vx[i].abs() > 0.1
        })
        .unwrap();
    b.vx[i] = -b.vx[i];
    let r = rules(&a, &b);
    assert!(r.contains(&Rule::Momentum), "{r:?}");
}

#[test]
fn catches_a_missing_or_repeated_id() {
    let mut counts = vec![1u32; 10];
    counts[4] = 0;
    counts[7] = 2;
    let v = check_ids(3, &counts);
    assert_eq!(v.len(), 2);
    assert_eq!((v[0].ids.clone(), v[1].ids.clone()), (vec![4], vec![7]));
}

#[test]
fn check_command_reports_planted_faults_in_a_trace() {
    let dir = tmpdir("faults");
    let input = data("correctness/cradle.in");
    let trace = dir.join("good.trace");
    collide_ok(&[
        "run",
        input.to_str().unwrap(),
        "--trace",
        trace.to_str().unwrap(),
        "-q",
    ]);
    let good = std::fs::read_to_string(&trace).unwrap();
    let lines: Vec<&str> = good.lines().collect();
    // Step 500, disc 2: line index (500 - 1) * 4 + 2.
    let at = 499 * 4 + 2;
    let edit = |f: &dyn Fn(&str) -> Option<String>| {
        let mut out = String::new();
        for (k, l) in lines.iter().enumerate() {
            if k == at {
                if let Some(x) = f(l) {
                    out.push_str(&x);
                    out.push('\n');
                }
            } else {
                out.push_str(l);
                out.push('\n');
            }
        }
        out
    };
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "moved",
            edit(&|l| Some(l.replacen(" 5.", " 6.", 1))),
            "Position",
        ),
        ("missing", edit(&|_| None), "Ids"),
        ("duplicated", edit(&|l| Some(format!("{l}\n{l}"))), "Ids"),
    ];
    for (name, text, rule) in cases {
        let p = dir.join(format!("{name}.trace"));
        std::fs::write(&p, text).unwrap();
        let o = collide(&["check", input.to_str().unwrap(), p.to_str().unwrap()]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(4), "{name}: {err}");
        assert!(
            err.contains(rule) && err.contains("step 500"),
            "{name}: {err}"
        );
    }
}
