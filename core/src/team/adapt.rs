//! A team that shrinks while another program takes one of its cores, and grows back when the
//! core is free again.
//!
//! A lockstep team is only as fast as its slowest worker: a worker whose core the scheduler
//! shares with a CPU-bound process runs half the time, in slices of milliseconds, and every
//! barrier and neighbour wait of the step waits out the other half. On 2 cores beside one busy
//! process the team of 2 took 1.7x as long as a team of 1 (`notes/design.md`, "A busy
//! neighbour"). No schedule of the work can hide that: a dense step has about a thousand sync
//! points, so the late worker holds up almost all of them.
//!
//! So the team changes its size instead. Each worker reads how long it waited on a run queue
//! during the step (`/proc/thread-self/schedstat`, the kernel's exact count, not a guess from
//! timings); a worker that lost more than a quarter of a measuring window to other programs
//! marks its core as taken, and the next step runs with one worker fewer. The workers left out
//! sleep on a futex, so their cores go to the other program and the scheduler can move it off
//! the cores that are still working. While the team is short, the lead reads the number of
//! runnable tasks (`/proc/loadavg`): once the cores would fit the whole team again for a few
//! windows in a row, the sleepers are woken and rejoin. A grow that the next window contradicts
//! doubles the evidence the next grow needs.
//!
//! A step never runs more workers than the machine has cores, however large the team: a
//! lockstep team larger than its cores only waits for workers the scheduler has parked. Beside
//! one busy process on 2 cores a team of 3 took 8-9x as long as one of 2, and a team of 6 on a
//! jammed scene 300-400x its time alone (`notes/design.md`, "More threads than cores"). So the
//! workers past the cores sleep from the first step, and past the free cores once another
//! program takes some; `--team fixed` keeps the lockstep team of every size, for measuring it.
//!
//! The size changes between steps only, and every step computes the same bits whatever its team
//! size (every schedule is thread-count independent), so results never depend on it.

use crossbeam::utils::CachePadded;
use std::sync::atomic::Ordering::{Acquire, Release};
use std::sync::atomic::{AtomicU32, AtomicU64};

/// The time over which run-queue waits are weighed before a decision, in nanoseconds: long
/// enough to hold several of the scheduler's slices, short against a run.
const WINDOW_NS: u64 = 20_000_000;

/// A worker that waited on a run queue for more than this fraction (1 / `TAKEN_BELOW`) of a
/// window has its core taken by someone else.
const TAKEN_BELOW: u64 = 4;

/// Most windows of evidence a grow can be made to wait for.
const MAX_EVIDENCE: u32 = 64;

/// How long one worker has waited on a run queue: `/proc/thread-self/schedstat`, opened once by
/// the worker thread it describes.
pub struct RunDelay {
    file: Option<std::fs::File>,
    last: u64,
}

impl RunDelay {
    /// The counter of the calling thread (none where the kernel does not provide it: every
    /// reading is then 0, and the team never shrinks).
    pub fn open() -> Self {
        let file = std::fs::File::open("/proc/thread-self/schedstat").ok();
        let mut d = RunDelay { file, last: 0 };
        d.last = d.total();
        d
    }

    fn total(&mut self) -> u64 {
        use std::os::unix::fs::FileExt;
        let Some(f) = &self.file else { return 0 };
        let mut buf = [0u8; 96];
        // The file is regenerated on every read from offset 0.
        let n = f.read_at(&mut buf, 0).unwrap_or(0);
        parse_schedstat(&buf[..n]).unwrap_or(self.last)
    }

    /// Nanoseconds waited on a run queue since the last call.
    pub fn take(&mut self) -> u64 {
        let now = self.total();
        let d = now.saturating_sub(self.last);
        self.last = now;
        d
    }
}

/// The run-queue wait of a schedstat line: "cpu-time-ns run-queue-wait-ns timeslices".
fn parse_schedstat(line: &[u8]) -> Option<u64> {
    std::str::from_utf8(line)
        .ok()?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// Runnable tasks on the whole machine right now (`/proc/loadavg`), including the caller.
pub fn runnable() -> Option<usize> {
    let s = std::fs::read_to_string("/proc/loadavg").ok()?;
    s.split_whitespace().nth(3)?.split('/').next()?.parse().ok()
}

/// Runnable tasks of other programs right now: the machine's ([`runnable`]) less this process's
/// own runnable threads (`/proc/self/task/*/stat`), so that neither the team's workers nor the
/// rayon pool's threads, which spin a while after each job, count as someone else. A pool
/// thread can stop spinning between the two readings and be counted as another program's
/// task: a quiet run of 50 ms (the scene just read on the pool) then started with one worker
/// in most runs. So the own threads are counted on both sides of the machine's count, and the
/// least of three samples is taken: another program that takes a core is runnable in all of
/// them.
pub fn others_runnable() -> Option<usize> {
    (0..3).map(|_| others_runnable_once()).min().flatten()
}

fn others_runnable_once() -> Option<usize> {
    let before = own_runnable()?;
    let all = runnable()?;
    let after = own_runnable()?;
    Some(all.saturating_sub(before.max(after)))
}

/// This process's threads that are runnable right now.
fn own_runnable() -> Option<usize> {
    Some(
        std::fs::read_dir("/proc/self/task")
            .ok()?
            .filter_map(|e| e.ok())
            .filter(|e| {
                std::fs::read_to_string(e.path().join("stat"))
                    .ok()
                    .is_some_and(|s| thread_state(&s) == Some('R'))
            })
            .count(),
    )
}

/// The state letter of a `/proc/.../stat` line ("pid (name) S ..."; the name may hold spaces
/// and parentheses, so the state follows the last `)`).
fn thread_state(stat: &str) -> Option<char> {
    stat[stat.rfind(')')? + 1..].trim_start().chars().next()
}

/// The team a run of `full` workers on `cores` cores starts with, when `others` tasks of other
/// programs are runnable before it starts: the cores they leave, at least one.
pub fn first_team(full: usize, cores: usize, others: Option<usize>) -> usize {
    cores.saturating_sub(others.unwrap_or(0)).clamp(1, full)
}

/// Where a sleeping worker rejoins: the step, the disc set that step moves and the team size
/// (0: the run is over).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rejoin {
    /// The next step to run.
    pub step: u64,
    /// The disc set holding its order (`world::Order`).
    pub set: usize,
    /// Workers in the team from that step on; 0 once the run has ended.
    pub team: usize,
}

impl Rejoin {
    fn pack(self) -> u64 {
        debug_assert!(self.step < 1 << 40 && self.team < 1 << 20 && self.set < 2);
        (self.step << 24) | ((self.team as u64) << 1) | self.set as u64
    }

    fn unpack(v: u64) -> Self {
        Rejoin {
            step: v >> 24,
            team: ((v >> 1) & ((1 << 20) - 1)) as usize,
            set: (v & 1) as usize,
        }
    }
}

/// Who is in the team for the next step, and the futex the others sleep on.
pub struct Roster {
    /// The packed [`Rejoin`] of the next step, written by the lead before the barrier that
    /// ends a step, read by everyone after it.
    next: CachePadded<AtomicU64>,
    /// Raised (and woken) when sleepers must look at `next` again.
    epoch: CachePadded<AtomicU32>,
}

impl Roster {
    /// A roster whose first step (`step`, moving set `set`) runs with `team` workers.
    pub fn new(step: u64, set: usize, team: usize) -> Self {
        Roster {
            next: CachePadded::new(AtomicU64::new(Rejoin { step, set, team }.pack())),
            epoch: CachePadded::new(AtomicU32::new(0)),
        }
    }

    /// The next step's team (lead: before a barrier; everyone: after it).
    pub fn next(&self) -> Rejoin {
        Rejoin::unpack(self.next.load(Acquire))
    }

    /// The current wake-up epoch; a worker reads it before the barrier after which it may be
    /// sent to sleep, so that no wake-up after that barrier can be missed.
    pub fn epoch(&self) -> u32 {
        self.epoch.load(Acquire)
    }

    /// Lead only: the next step runs with `r.team` workers. Wakes the sleepers when it grows.
    pub fn set(&self, r: Rejoin, grows: bool) {
        self.next.store(r.pack(), Release);
        if grows {
            self.epoch.fetch_add(1, Release);
            atomic_wait::wake_all(&*self.epoch);
        }
    }

    /// Worker `wid`, left out of the team: sleep until a step includes it (returning where to
    /// rejoin) or the run ends (None). `seen` is the epoch read before the barrier.
    pub fn sleep(&self, wid: usize, mut seen: u32) -> Option<Rejoin> {
        loop {
            let r = self.next();
            if r.team == 0 {
                return None;
            }
            if wid < r.team {
                return Some(r);
            }
            // Returns at once if the epoch has moved on since `seen`.
            atomic_wait::wait(&self.epoch, seen);
            seen = self.epoch();
        }
    }

    /// The step worker `wid` runs next, given the team `next` read after its last step and
    /// the epoch `seen` read before that step's last barrier: `next` if its team holds the
    /// worker, else the one it wakes up for, asleep until then; None once the run is over.
    pub fn turn(&self, wid: usize, next: Rejoin, seen: u32) -> Option<Rejoin> {
        match next.team {
            0 => None,
            t if wid < t => Some(next),
            _ => self.sleep(wid, seen),
        }
    }

    /// Lead only, once the run is over: wake every sleeper for good.
    pub fn finish(&self) {
        self.set(
            Rejoin {
                step: 0,
                set: 0,
                team: 0,
            },
            true,
        );
    }
}

/// The lead's decisions: how many workers the next step gets.
#[derive(Clone, Debug)]
pub struct Adapt {
    /// The largest team a step gets: the team's size or the machine's cores, the fewer.
    full: usize,
    cores: usize,
    window: u64,
    waits: Vec<u64>,
    /// Windows in a row in which the cores would have fitted a bigger team.
    free: u32,
    /// Windows of such evidence the next grow needs.
    evidence: u32,
    /// Whether the team grew at the end of the last window.
    just_grew: bool,
    /// Whether the last window found a core taken (a shrink needs two windows in a row: our
    /// own rayon pool, validating or writing a trace, takes a core for a moment too).
    was_taken: bool,
}

impl Adapt {
    /// Decisions for a team of `full` workers on a machine of `cores` cores. A step never runs
    /// more workers than there are cores: a lockstep team larger than its cores only adds
    /// waits for workers the scheduler has parked (`notes/design.md`, "More threads than
    /// cores"), so the extra workers sleep and their rows go to the others.
    pub fn new(full: usize, cores: usize) -> Self {
        Adapt {
            full: full.min(cores.max(1)),
            cores,
            window: 0,
            waits: vec![0; full],
            free: 0,
            evidence: 1,
            just_grew: false,
            was_taken: false,
        }
    }

    /// After a step of `team` workers that took `wall` ns, in which worker `w` waited `waits[w]`
    /// ns on a run queue: the next step's team. `others` counts the runnable tasks of other
    /// programs (asked only while the team is short).
    pub fn next(
        &mut self,
        team: usize,
        wall: u64,
        waits: &[u64],
        others: impl FnOnce() -> Option<usize>,
    ) -> usize {
        self.window += wall;
        for (acc, &w) in self.waits.iter_mut().zip(&waits[..team]) {
            *acc += w;
        }
        if self.window < WINDOW_NS {
            return team;
        }
        let window = std::mem::take(&mut self.window);
        let taken = self
            .waits
            .iter_mut()
            .take(team)
            .filter(|w| **w * TAKEN_BELOW > window)
            .count();
        self.waits.iter_mut().for_each(|w| *w = 0);
        let grew = std::mem::take(&mut self.just_grew);
        let was_taken = std::mem::replace(&mut self.was_taken, taken > 0);
        if taken > 0 {
            self.free = 0;
            // Right after a grow one window is enough: the grow was wrong.
            if grew {
                self.evidence = (self.evidence * 2).min(MAX_EVIDENCE);
            } else if !was_taken {
                return team;
            }
            self.was_taken = false;
            return team.saturating_sub(taken).max(1);
        }
        if grew {
            // The grow held for a whole window: the evidence it needed was enough.
            self.evidence = (self.evidence / 2).max(1);
        }
        if team == self.full {
            return team;
        }
        let others = others().unwrap_or(0);
        let fits = self.cores.saturating_sub(others).min(self.full);
        if fits <= team {
            self.free = 0;
            return team;
        }
        self.free += 1;
        if self.free < self.evidence {
            return team;
        }
        self.free = 0;
        self.just_grew = true;
        fits
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn rejoin_round_trips() {
        for r in [
            Rejoin {
                step: 1,
                set: 0,
                team: 2,
            },
            Rejoin {
                step: (1 << 40) - 1,
                set: 1,
                team: 1024,
            },
            Rejoin {
                step: 0,
                set: 0,
                team: 0,
            },
        ] {
            assert_eq!(Rejoin::unpack(r.pack()), r);
        }
    }

    #[test]
    fn a_taken_core_shrinks_the_team_and_a_free_one_grows_it() {
        let mut a = Adapt::new(2, 2);
        // Quiet: no decision before a whole window, and none after it.
        assert_eq!(a.next(2, 5 * MS, &[0, 0], || panic!("not asked")), 2);
        assert_eq!(a.next(2, 20 * MS, &[MS, 0], || panic!("not asked")), 2);
        // Worker 1 waits half of a window, twice in a row: the team drops to 1.
        assert_eq!(a.next(2, 20 * MS, &[0, 10 * MS], || None), 2);
        assert_eq!(a.next(2, 20 * MS, &[0, 9 * MS], || None), 1);
        // Someone else still runs beside the lead: stay short.
        assert_eq!(a.next(1, 20 * MS, &[0], || Some(1)), 1);
        // Nobody else runs: both cores free, grow after one window of evidence.
        assert_eq!(a.next(1, 20 * MS, &[0], || Some(0)), 2);
        // The grow was wrong: shrink, and the next grow needs two windows.
        assert_eq!(a.next(2, 20 * MS, &[12 * MS, 0], || None), 1);
        assert_eq!(a.next(1, 20 * MS, &[0], || Some(0)), 1);
        assert_eq!(a.next(1, 20 * MS, &[0], || Some(0)), 2);
    }

    #[test]
    fn a_team_larger_than_the_cores_runs_on_the_cores_only() {
        // 8 workers on 2 cores: a step never gets more than 2, even on a quiet machine.
        let mut a = Adapt::new(8, 2);
        assert_eq!(first_team(8, 2, Some(0)), 2);
        assert_eq!(a.next(2, 20 * MS, &[0, 0], || panic!("not asked")), 2);
        // A busy process takes a core for two windows: one worker is left.
        assert_eq!(a.next(2, 20 * MS, &[0, 8 * MS], || None), 2);
        assert_eq!(a.next(2, 20 * MS, &[0, 8 * MS], || None), 1);
        // It ends: the team grows back to the cores, not to the 8 workers.
        assert_eq!(a.next(1, 20 * MS, &[0], || Some(0)), 2);
        assert_eq!(a.next(2, 20 * MS, &[0, 0], || panic!("not asked")), 2);
        // Beside a busy process from the start, a team of 8 starts with one worker.
        assert_eq!(first_team(8, 2, Some(1)), 1);
    }

    #[test]
    fn a_run_starts_with_the_cores_others_leave() {
        assert_eq!(first_team(2, 2, Some(0)), 2);
        assert_eq!(first_team(2, 2, Some(1)), 1);
        assert_eq!(first_team(2, 2, Some(9)), 1);
        assert_eq!(first_team(4, 8, Some(5)), 3);
        assert_eq!(first_team(4, 8, None), 4);
    }

    #[test]
    fn a_team_of_many_loses_only_the_taken_cores() {
        let mut a = Adapt::new(8, 8);
        let mut waits = [0; 8];
        waits[3] = 9 * MS;
        waits[6] = 7 * MS;
        // One window alone is not enough (a moment of our own rayon pool); two are.
        assert_eq!(a.next(8, 20 * MS, &waits, || None), 8);
        assert_eq!(a.next(8, 20 * MS, &[0; 8], || None), 8);
        assert_eq!(a.next(8, 20 * MS, &waits, || None), 8);
        assert_eq!(a.next(8, 20 * MS, &waits, || None), 6);
        // 6 of ours and 2 others on 8 cores: no room.
        assert_eq!(a.next(6, 20 * MS, &[0; 6], || Some(2)), 6);
        // One other left: room for 7.
        assert_eq!(a.next(6, 20 * MS, &[0; 6], || Some(1)), 7);
    }

    #[test]
    fn sleepers_rejoin_when_the_team_grows_and_leave_when_it_ends() {
        let roster = &Roster::new(1, 0, 1);
        std::thread::scope(|s| {
            let seen = roster.epoch();
            let h = s.spawn(move || {
                let first = roster.sleep(1, seen);
                let seen = roster.epoch();
                let second = roster.sleep(2, seen);
                (first, second)
            });
            std::thread::sleep(std::time::Duration::from_millis(20));
            let r = Rejoin {
                step: 7,
                set: 1,
                team: 2,
            };
            roster.set(r, true);
            std::thread::sleep(std::time::Duration::from_millis(20));
            roster.finish();
            let (first, second) = h.join().unwrap();
            assert_eq!(first, Some(r));
            assert_eq!(second, None);
        });
    }

    #[test]
    fn the_run_delay_counter_reads_on_linux() {
        assert_eq!(parse_schedstat(b"593184 4012 17\n"), Some(4012));
        assert_eq!(parse_schedstat(b"593184"), None);
        if std::path::Path::new("/proc/thread-self/schedstat").exists() {
            let d = RunDelay::open();
            assert!(d.file.is_some());
            assert_eq!(thread_state("12 (a (b) c) R 1 2"), Some('R'));
            assert_eq!(thread_state("12 (x) S 1"), Some('S'));
            // This thread is runnable and counted as our own.
            assert!(others_runnable().is_some());
            assert!(
                runnable().is_some_and(|r| r >= 1),
                "this thread is runnable"
            );
        }
    }
}
