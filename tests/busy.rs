//! Beside programs that keep every core busy, the pinned team gives up the cores they take
//! (`--team adapt`, the default) and still computes the bits of a fixed team.

mod common;
use collide::engine::{EngineKind, RunConfig};
use collide::state::config::TeamPolicy;
use common::*;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};

#[test]
fn the_team_shrinks_beside_busy_threads_and_keeps_its_bits() {
    let mut s = dense();
    s.steps = 150;
    let fixed = RunConfig {
        team: TeamPolicy::Fixed,
        ..cfg(2)
    };
    let base = run(&s, EngineKind::Pinned, &fixed);
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    // The team sees other programs through its threads' run-queue waits; without them, or
    // with a team that does not fit the machine, it never adapts, and there is nothing to
    // check beyond the bits above. Said on stderr (`--nocapture`), not passed in silence.
    let schedstat = std::path::Path::new("/proc/thread-self/schedstat").exists();
    if cores < 2 || !schedstat {
        eprintln!(
            "busy: skipped the adaptation check: {}",
            if cores < 2 {
                format!("{cores} core(s), and a team of 2 adapts only where it fits")
            } else {
                "/proc/thread-self/schedstat is missing, so run-queue waits cannot be read".into()
            }
        );
        return;
    }
    let stop = AtomicBool::new(false);
    let (got, out) = std::thread::scope(|sc| {
        // One spinning thread per core: every worker of the team waits on a run queue.
        for _ in 0..cores {
            sc.spawn(|| {
                while !stop.load(Relaxed) {
                    std::hint::spin_loop();
                }
            });
        }
        let mut got = s.clone();
        let adapt = RunConfig {
            team: TeamPolicy::Adapt,
            ..cfg(2)
        };
        let out = collide::run::simulate(&mut got, EngineKind::Pinned, &adapt, None, false);
        stop.store(true, Relaxed);
        (got, out.expect("the run beside busy threads"))
    });
    assert_same(&base, &got, "beside busy threads");
    let ts = &out.stats.team_steps;
    assert_eq!(ts.iter().sum::<u64>(), 150, "{ts:?}");
    assert!(
        ts[0] > 0,
        "the team never shrank beside {cores} busy threads: {ts:?}"
    );
}

/// Ends a spinning child process when dropped, even when an assertion fails first.
struct Spinner(std::process::Child);

impl Drop for Spinner {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Teams of more workers than cores, beside another program that keeps a core busy: T = 3, 5
/// and 7 (odd sizes, past the cores of a 2-core machine) must give the bytes of a lone
/// worker, end well inside a generous time (a lockstep team of 6 took 300-400x its time alone
/// here before the team was capped at the free cores), and never run a step with more
/// workers than the machine has cores.
#[test]
fn teams_larger_than_the_free_cores_keep_their_bits_and_end_beside_a_busy_process() {
    let dir = tmpdir("busy-odd");
    let input = dir.join("dense.in");
    let input = input.to_str().unwrap();
    collide_ok(&[
        "gen", "--n", "4000", "--l", "2830", "--r", "24", "--steps", "60", "--vmin", "2", "--vmax",
        "5", "--seed", "3", "--out", input,
    ]);
    let base = dir.join("base.out");
    collide_ok(&[
        "run",
        input,
        "-t",
        "1",
        "-q",
        "--out",
        base.to_str().unwrap(),
    ]);
    let want = std::fs::read(&base).unwrap();
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    let _busy = Spinner(
        std::process::Command::new("sh")
            .args(["-c", "while :; do :; done"])
            .spawn()
            .expect("starting a busy process"),
    );
    for t in [3, 5, 7] {
        let out = dir.join(format!("t{t}.out"));
        let json = dir.join(format!("t{t}.json"));
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_collide"))
            .args(["run", input, "-q", "-t", &t.to_string(), "--out"])
            .arg(&out)
            .arg("--stats-json")
            .arg(&json)
            .spawn()
            .unwrap();
        let st = wait_within(
            &mut child,
            120,
            &format!("T = {t} beside a busy process did not end within 120 s"),
        );
        assert!(st.success(), "T = {t}: {st:?}");
        assert!(
            std::fs::read(&out).unwrap() == want,
            "T = {t} beside a busy process: the final state differs from one worker's"
        );
        let doc: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let ts: Vec<u64> = doc["summary"]["team_steps"]
            .as_array()
            .expect("team_steps in the statistics")
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        assert_eq!(ts.len(), t, "{ts:?}");
        assert_eq!(ts.iter().sum::<u64>(), 60, "T = {t}: {ts:?}");
        let most = ts.iter().rposition(|&n| n > 0).unwrap() + 1;
        assert!(
            most <= cores.max(1),
            "T = {t}: a step ran with {most} workers on {cores} cores: {ts:?}"
        );
    }
}
