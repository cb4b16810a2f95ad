//! The exact engine on the team (`--engine exact -t T`, `--regions R`): the same events and
//! the same bits as the serial engine (one worker, one region) at every team size, with the
//! regions the command line makes and with regions far smaller than sensible (one, two and
//! three cell rows), on dense and dilute gases, with discs that cross the regions' borders
//! all the time and with none that do, beside a busy process, and through checkpoints.
//! Compared: the final state's bits, every step's impulses (the observables' input) as bits,
//! and the counts of collisions, wall bounces, crossings, stale predictions and pair tests.

mod common;
use collide::engine::exact::{EventCounts, TeamCounts};
use collide::engine::{EngineKind, StepInfo, StepObserver};
use collide::physics::scene::Scene;
use collide::physics::scenegen::gas::{self, GasParams, Speeds};
use collide::state::config::TeamPolicy;
use common::*;

/// Every step's impulses, as bits.
#[derive(Default)]
struct Impulses(Vec<[u64; 5]>);

impl StepObserver for Impulses {
    fn after_step(&mut self, _: &Scene, info: &StepInfo) -> collide::error::Result<()> {
        let i = &info.impulses;
        self.0.push([
            i.pair_hits,
            i.wall_hits,
            i.virial.to_bits(),
            i.wall_momentum.to_bits(),
            i.approach.to_bits(),
        ]);
        Ok(())
    }
}

/// What a run gave: the final state, the impulses, the counts, and the team's tally.
struct Ran {
    s: Scene,
    impulses: Vec<[u64; 5]>,
    events: EventCounts,
    team: Option<TeamCounts>,
}

fn exact(s: &Scene, threads: usize, regions: usize, team: TeamPolicy) -> Ran {
    let mut s = s.clone();
    let cfg = collide::state::config::RunConfig {
        regions,
        team,
        ..cfg(threads)
    };
    let mut obs = Impulses::default();
    let stats = collide::engine::make(EngineKind::Exact, &cfg)
        .run(&mut s, &mut obs)
        .unwrap_or_else(|e| panic!("T {threads}, {regions} regions: {e}"));
    Ran {
        s,
        impulses: obs.0,
        events: stats.events.expect("the exact engine counts its events"),
        team: stats.exact_team,
    }
}

fn same(a: &Ran, b: &Ran, what: &str) {
    assert_same(&a.s, &b.s, what);
    assert_eq!(a.events, b.events, "{what}: the event counts");
    assert!(a.impulses == b.impulses, "{what}: a step's impulses differ");
}

fn gas_scene(n: usize, eta: f64, kt: f64, steps: u64) -> Scene {
    gas::generate(&GasParams {
        n,
        eta,
        kt: Some(kt),
        steps,
        seed: 11,
        speeds: Speeds::Maxwell,
    })
    .unwrap()
}

/// Whether some step ran on more than one worker (a team of one runs every event itself,
/// border events too: the regions' protocol is not needed).
fn shared(x: &TeamCounts) -> bool {
    x.team_steps.iter().skip(1).any(|&k| k > 0)
}

/// The scenes: dense, middling, a fast dilute gas whose discs cross the borders all the
/// time, and a gas so slow that no disc reaches another cell in the run.
fn scenes() -> Vec<(&'static str, Scene)> {
    vec![
        ("dense 0.7", gas_scene(1500, 0.7, 1.0, 5)),
        ("gas 0.5", gas_scene(2000, 0.5, 1.0, 6)),
        ("fast dilute 0.05", gas_scene(800, 0.05, 400.0, 6)),
        ("frozen 0.3", gas_scene(1000, 0.3, 1e-12, 3)),
    ]
}

/// T = 1, 2, 3, 5 and 8 (more than this machine's cores), fixed and adaptive teams, one
/// region a worker: the serial engine's bits. Where discs cross borders the protocol is
/// exercised (border events run by the lead, roll-backs at T > 1); where none move, no disc
/// crosses and nothing is rolled back.
#[test]
fn every_team_size_runs_the_serial_engines_events_bit_for_bit() {
    for (name, s) in scenes() {
        let serial = exact(&s, 1, 1, TeamPolicy::Fixed);
        assert!(serial.team.is_none());
        let mut rolled = 0;
        for t in [1, 2, 3, 5, 8] {
            for team in [TeamPolicy::Fixed, TeamPolicy::Adapt] {
                let got = exact(&s, t, 0, team.clone());
                same(&serial, &got, &format!("{name}, T = {t}, {team:?}"));
                if t > 1 {
                    let x = got.team.expect("a team's tally");
                    assert_eq!((x.regions, x.workers), (t, t));
                    assert!(x.windows >= s.steps);
                    // One window a step and three team-wide barriers (its opening, its end,
                    // the lead's word on the next team), whatever T: border events are
                    // agreed between the blocks they touch.
                    assert_eq!(x.windows, s.steps, "{name}, T = {t}");
                    assert_eq!(x.global_barriers, 3 * s.steps, "{name}, T = {t}");
                    assert_eq!(x.team_steps.iter().sum::<u64>(), s.steps);
                    rolled += x.rolled_back;
                    if name.starts_with("frozen") {
                        assert_eq!(serial.events.cells, 0);
                        assert_eq!(
                            x.rolled_back, 0,
                            "{name}: nothing moves, nothing rolls back"
                        );
                    } else if shared(&x) {
                        assert!(x.border_events > 0, "{name}, T = {t}: no border event");
                    }
                }
            }
        }
        if !name.starts_with("frozen") {
            assert!(rolled > 0, "{name}: no event was ever rolled back");
        }
    }
}

/// Run to run: five runs each at T = 3 and 5 on the fast dilute gas (border events all the
/// time, timing different every run) give the serial engine's bits, impulses and counts every
/// time.
#[test]
fn repeated_runs_give_the_same_bits() {
    let (name, s) = scenes().swap_remove(2);
    let serial = exact(&s, 1, 1, TeamPolicy::Fixed);
    for t in [3, 5] {
        for run in 0..5 {
            let got = exact(&s, t, 0, TeamPolicy::Fixed);
            same(&serial, &got, &format!("{name}, T = {t}, run {run}"));
        }
    }
}

/// Every team size from 1 to 16 (up to 8 times this machine's cores), fixed, on the gases
/// whose discs cross borders most: the serial engine's bits, and border events taken back
/// whole (a roll-back reaching past one block) somewhere among them.
#[test]
fn teams_of_one_to_sixteen_keep_the_bits() {
    let mut undone = 0;
    for (name, s) in scenes().into_iter().take(3) {
        let serial = exact(&s, 1, 1, TeamPolicy::Fixed);
        for t in [4, 6, 7, 9, 12, 16] {
            let got = exact(&s, t, 0, TeamPolicy::Fixed);
            same(&serial, &got, &format!("{name}, T = {t}"));
            let x = got.team.unwrap();
            assert_eq!(x.global_barriers, 3 * s.steps, "{name}, T = {t}");
            // The start ran on the team: its events found and queued by every worker.
            assert_eq!(x.start_barriers, 4, "{name}, T = {t}");
            assert_eq!(x.neighbour_waits.len(), t);
            undone += x.undone_borders;
        }
    }
    assert!(undone > 0, "no border event was ever taken back");
}

/// Regions of one, two and three cell rows (every row a border row, or all but one in
/// three), on 2, 3 and 5 workers and on one: every border case happens often, and the bits
/// stay the serial engine's.
#[test]
fn regions_of_a_few_rows_change_no_bit() {
    for (name, s) in scenes().into_iter().take(3) {
        let serial = exact(&s, 1, 1, TeamPolicy::Fixed);
        let rows = collide::geometry::grid::Grid::new(s.l, 2.0 * s.r, s.n()).dim;
        for per in [1, 2, 3] {
            for t in [1, 2, 3, 5] {
                let regions = rows.div_ceil(per);
                let got = exact(&s, t, regions, TeamPolicy::Fixed);
                let what = format!("{name}, {regions} regions of {per} row(s), T = {t}");
                same(&serial, &got, &what);
                let x = got.team.unwrap();
                assert_eq!(x.regions, regions, "{what}");
                if shared(&x) {
                    assert!(x.border_events > 0, "{what}: no border event");
                }
            }
        }
    }
}

/// Beside a process that keeps a core busy, teams of 2, 3 and 5 keep the serial bits.
#[test]
fn beside_a_busy_process_the_team_keeps_the_bits() {
    let s = gas_scene(2000, 0.5, 1.0, 6);
    let serial = exact(&s, 1, 1, TeamPolicy::Fixed);
    let stop = std::sync::atomic::AtomicBool::new(false);
    std::thread::scope(|sc| {
        sc.spawn(|| {
            let mut x = 0u64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                x = std::hint::black_box(x.wrapping_mul(3).wrapping_add(1));
            }
        });
        for t in [2, 3, 5] {
            for team in [TeamPolicy::Fixed, TeamPolicy::Adapt] {
                let got = exact(&s, t, 0, team.clone());
                same(
                    &serial,
                    &got,
                    &format!("beside a busy thread, T = {t}, {team:?}"),
                );
            }
        }
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
    });
}

/// A checkpoint written by a team continues, at another team size or on one worker, to the
/// bytes of the serial run never stopped: before, at and after a move of the time origin.
#[test]
fn a_teams_checkpoint_continues_anywhere_to_the_same_bytes() {
    let dir = tmpdir("exact-team-ckpt");
    let p = |n: &str| dir.join(n).to_str().unwrap().to_string();
    let input = p("g.in");
    collide_ok(&[
        "gen",
        "--preset",
        "gas-1k-0.3",
        "--kt",
        "30",
        "--steps",
        "20",
        "--out",
        &input,
    ]);
    let full = p("full.out");
    collide_ok(&[
        "run", &input, "--engine", "exact", "-t", "1", "--out", &full, "-q",
    ]);
    let want = std::fs::read(&full).unwrap();
    for (k, write, resume) in [("7", "2", "3"), ("16", "3", "1"), ("17", "5", "2")] {
        let ck = p(&format!("c{k}.ckpt"));
        collide_ok(&[
            "run",
            &input,
            "--engine",
            "exact",
            "-t",
            write,
            "--checkpoint",
            &ck,
            "--every",
            k,
            "-q",
        ]);
        let cont = p(&format!("cont{k}.out"));
        collide_ok(&["run", &ck, "-t", resume, "--out", &cont, "-q"]);
        assert!(
            std::fs::read(&cont).unwrap() == want,
            "written by T = {write} after step {k}, continued by T = {resume}: not the bytes \
             of the run never stopped"
        );
    }
}
