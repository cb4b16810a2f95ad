//! The exact engine's step on the pinned team: the regions run their interior events in
//! parallel, optimistically, up to the first border event; the lead takes back what ran past
//! it and runs the border events alone; and again, until the step's end.
//!
//! **The window.** Every region runs its calendar in (time, id) order, in parallel, and
//! stops before its first *border* event ([`Space::border_event`]): it records the event's
//! key and lowers the team's stop time `S` to it. A region also stops before any event later
//! than `S` as it reads it, for that event may be undone by the border event. At the
//! barrier, the earliest recorded key `K` is the first border event of all; every region has
//! run all its events before `K`, and perhaps some after it (it had not yet seen `S` fall).
//! The lead rolls those back, newest first, from the regions' logs; runs `K`'s event and
//! then every next event while the next (over all calendars) is a border event; and opens
//! the next window. A window with no border event before the step's end ends the step.
//!
//! **Why that is the serial engine's run, bit for bit.** Before `K` every event is an
//! interior one; an interior event reads and writes only its own region's discs, and the
//! border rows' discs it reads change only at border events. So each region's events before
//! `K` are those the serial engine runs, on the same values, in the same order among
//! themselves, and the order between regions changes nothing (they share no disc). Every
//! value an event computes is a function of its discs' records and of the neighbours'
//! (ties by id, never by memory order), a roll-back restores exactly the records an event
//! changed (a list's order aside, which no result depends on), and the impulses are summed
//! exactly. The lead's events run in the serial engine's order over all calendars.

use super::sim::Sim;
use super::space::{Hand, Space, Sums};
use crate::error::Result;
use crate::state::config::TeamPolicy;
use crate::team::Barrier;
use crate::team::adapt::{Adapt, Rejoin, Roster, RunDelay};
use crossbeam::utils::CachePadded;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// What the team's regions did over a run, for the summary and `--stats-json`.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct TeamCounts {
    /// Regions the box was cut into.
    pub regions: usize,
    /// Workers that ran them.
    pub workers: usize,
    /// Windows: regions' phases, each ended by a border event or the step's end.
    pub windows: u64,
    /// Team-wide barriers: every worker of the step's team waits at each (two a window
    /// today: the window's opening and its end).
    pub global_barriers: u64,
    /// Events the lead ran alone (border events).
    pub border_events: u64,
    /// Events the regions ran and the lead rolled back.
    pub rolled_back: u64,
    /// Seconds the workers spent waiting at the window's barrier, summed over the workers
    /// (the lead's phase included, for the others).
    pub wait_seconds: f64,
    /// Seconds of the lead's phase: roll-backs and border events.
    pub lead_seconds: f64,
    /// Steps run at each team size, `team_steps[k - 1]` for k workers (fewer than all only
    /// under `--team adapt`, beside other programs or with more workers than cores).
    pub team_steps: Vec<u64>,
}

/// What the lead tells the workers at the window's first barrier, in the low bits of
/// `Control::cmd` (the step in the others: a worker that reads the command late, once the
/// lead has gone on to the next step's first window, sees that its step has ended).
const WINDOW: u64 = 0;
const STEP_END: u64 = 1;
const FINISH: u64 = 2;

/// What the lead tells the workers, and what they tell it back.
pub(super) struct Control {
    /// For a team of `k` workers, `views[k - 1]`: its barrier, and each worker's regions.
    views: Vec<(Barrier, Vec<std::ops::Range<usize>>)>,
    /// `step << 2` and [`WINDOW`], [`STEP_END`] or [`FINISH`], read after the window's first
    /// barrier.
    cmd: AtomicU64,
    /// The step's end (f64 bits), the step and the epoch, for the next window.
    end: AtomicU64,
    step: AtomicU64,
    epoch: AtomicU64,
    /// The earliest stop of the current window (f64 bits).
    stop: CachePadded<AtomicU64>,
    /// Who runs the next step (`--team adapt`: no more workers than cores, fewer while other
    /// programs take them; the rest sleep), and each worker's run-queue wait in its last step.
    pub roster: Roster,
    adapting: bool,
    delays: Vec<CachePadded<AtomicU64>>,
    /// Each worker's nanoseconds waiting at the barriers.
    waits: Vec<CachePadded<AtomicU64>>,
    /// Whether the lead has ended the team (the lead's own flag).
    ended: std::sync::atomic::AtomicBool,
    /// Team-wide barriers so far, counted by the lead (each one every worker of the step's
    /// team passes).
    barriers: AtomicU64,
}

impl Control {
    /// The control of `workers` workers on `regions` regions, from step `first`, under the
    /// team policy `team` (only `adapt` changes the team's size), and the lead's decisions
    /// of the team's size where it adapts.
    pub fn new(
        workers: usize,
        regions: usize,
        first: u64,
        team: &TeamPolicy,
    ) -> (Self, Option<Adapt>) {
        let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
        let adapt = (*team == TeamPolicy::Adapt && workers > 1).then(|| Adapt::new(workers, cores));
        let first_team = if adapt.is_some() {
            crate::team::adapt::first_team(workers, cores, crate::team::adapt::others_runnable())
        } else {
            workers
        };
        let ctl = Control {
            views: (1..=workers)
                .map(|k| {
                    let blocks = (0..k).map(|w| crate::team::block(regions, k, w)).collect();
                    (Barrier::new(k), blocks)
                })
                .collect(),
            cmd: AtomicU64::new(WINDOW),
            end: AtomicU64::new(0),
            step: AtomicU64::new(0),
            epoch: AtomicU64::new(0),
            stop: CachePadded::new(AtomicU64::new(f64::INFINITY.to_bits())),
            roster: Roster::new(first, 0, first_team),
            adapting: adapt.is_some(),
            delays: (0..workers)
                .map(|_| CachePadded::new(AtomicU64::new(0)))
                .collect(),
            waits: (0..workers)
                .map(|_| CachePadded::new(AtomicU64::new(0)))
                .collect(),
            ended: std::sync::atomic::AtomicBool::new(false),
            barriers: AtomicU64::new(0),
        };
        (ctl, adapt)
    }

    /// Seconds waited, over the workers.
    pub fn waited(&self) -> f64 {
        let ns: u64 = self.waits.iter().map(|w| w.load(Ordering::Relaxed)).sum();
        Duration::from_nanos(ns).as_secs_f64()
    }

    /// Team-wide barriers the run has passed so far.
    pub fn barriers(&self) -> u64 {
        self.barriers.load(Ordering::Relaxed)
    }

    /// Worker `w`'s wait at the barrier of a team of `k`, counted.
    fn wait(&self, k: usize, w: usize) {
        if w == 0 {
            self.barriers.fetch_add(1, Ordering::Relaxed);
        }
        let t = Instant::now();
        self.views[k - 1].0.wait();
        self.waits[w].fetch_add(t.elapsed().as_nanos() as u64, Ordering::Relaxed);
    }

    /// Worker `w`'s share of a window in a team of `k`: its regions' events, an error kept
    /// in its first region's tally for the lead.
    fn regions(&self, sp: Hand, k: usize, w: usize) {
        let end = f64::from_bits(self.end.load(Ordering::Relaxed));
        let at = (
            self.step.load(Ordering::Relaxed),
            self.epoch.load(Ordering::Relaxed),
        );
        let block = self.views[k - 1].1[w].clone();
        if block.is_empty() {
            return;
        }
        let first = block.start;
        if let Err(e) = sp.run_regions(block, end, &self.stop, at) {
            sp.tally(first).error = Some(e);
        }
    }

    /// Worker `w` (not the lead): the windows of every step it is in, asleep in the others,
    /// until the lead says the run is over.
    pub fn worker(&self, sp: &Space, w: usize) {
        // SAFETY: this worker uses the hand in the regions' phases of the windows it is
        // opened into (`regions`: the block of regions the lead gave it, by the module's
        // rules) and in nothing else; between them it waits at the barrier through the
        // lead's phases, and the hand's references end with each event.
        let sp = unsafe { sp.hand() };
        let mut delay = self.adapting.then(RunDelay::open);
        let mut next = self.roster.next();
        let mut seen = self.roster.epoch();
        while let Some(n) = self.roster.turn(w, next, seen) {
            next = n;
            let (k, step) = (next.team, next.step);
            loop {
                self.wait(k, w);
                let cmd = self.cmd.load(Ordering::Relaxed);
                match cmd & 3 {
                    FINISH => return,
                    WINDOW if cmd >> 2 == step => {
                        self.regions(sp, k, w);
                        self.wait(k, w);
                    }
                    _ => break,
                }
            }
            if let Some(d) = delay.as_mut() {
                self.delays[w].store(d.take(), Ordering::Relaxed);
            }
            seen = self.roster.epoch();
            next = self.roster.next();
        }
    }

    /// The lead, after step `step` that a team of `k` ran in `wall` (the run's last if
    /// `last`): the next step's team, decided by `adapt` where the team adapts, told to the
    /// workers (those left out sleep, those let back in are woken).
    pub fn end_step(
        &self,
        step: u64,
        k: usize,
        wall: Duration,
        last: bool,
        adapt: Option<(&mut Adapt, u64)>,
    ) {
        if self.views.len() == 1 {
            return;
        }
        if last {
            self.finish(k);
            return;
        }
        let team = match adapt {
            Some((a, own)) => {
                // The lead's own wait is this step's; the others' their last step's.
                let mut waits: Vec<u64> = self.delays[..k]
                    .iter()
                    .map(|d| d.load(Ordering::Relaxed))
                    .collect();
                waits[0] = own;
                a.next(
                    k,
                    wall.as_nanos() as u64,
                    &waits,
                    crate::team::adapt::others_runnable,
                )
            }
            None => k,
        };
        self.roster.set(
            Rejoin {
                step: step + 1,
                set: 0,
                team,
            },
            team > k,
        );
        self.cmd.store(step << 2 | STEP_END, Ordering::Relaxed);
        // The barrier orders the stores above before the workers' loads; no worker reads
        // `cmd` again before the next window's first barrier.
        self.views[k - 1].0.wait();
    }

    /// The lead opens a window of step `step` in a team of `k`: the first barrier, after
    /// which the workers run their regions.
    fn open_window(&self, step: u64, k: usize) {
        self.cmd.store(step << 2 | WINDOW, Ordering::Relaxed);
        self.wait(k, 0);
    }

    /// The lead's last word, in a team of `k` (the current one): the workers leave their
    /// loops, the sleepers are woken for good. Once; later calls do nothing.
    pub fn finish(&self, k: usize) {
        if self.views.len() == 1 || self.ended.swap(true, Ordering::Relaxed) {
            return;
        }
        self.cmd.store(FINISH, Ordering::Relaxed);
        self.views[k - 1].0.wait();
        self.roster.finish();
    }
}

impl Sim<'_, '_> {
    /// Run the events of step `step`, those before `end` (the step's end from the epoch),
    /// on the team `ctl` (the lead is worker 0); the step's impulses summed over the regions
    /// and the lead.
    pub fn step(
        &mut self,
        step: u64,
        end: f64,
        ctl: &Control,
        counts: &mut TeamCounts,
    ) -> Result<Sums> {
        let sp = self.sp;
        for k in 0..=sp.regions {
            let t = sp.tally(k);
            t.sums = Sums::default();
            t.still = (0, f64::NEG_INFINITY);
        }
        let at = (step, self.epoch);
        ctl.end.store(end.to_bits(), Ordering::Relaxed);
        ctl.step.store(step, Ordering::Relaxed);
        ctl.epoch.store(self.epoch, Ordering::Relaxed);
        let k = ctl.roster.next().team;
        loop {
            counts.windows += 1;
            // The barrier publishes the stores above, and the last window's writes, to the
            // workers; the second publishes theirs to the lead.
            ctl.open_window(step, k);
            ctl.regions(sp, k, 0);
            ctl.wait(k, 0);
            let mut first: Option<(f64, u32)> = None;
            for r in 0..sp.regions {
                let t = sp.tally(r);
                if let Some(e) = t.error.take() {
                    return Err(e);
                }
                if let Some(at) = t.stop.take() {
                    first = Some(first.map_or(at, |f| if before(at, f) { at } else { f }));
                }
            }
            let lead_phase = Instant::now();
            let Some(key) = first else {
                for r in 0..sp.regions {
                    sp.tally(r).log.clear();
                }
                break;
            };
            for r in 0..sp.regions {
                let t = sp.tally(r);
                let mut log = std::mem::take(&mut t.log);
                // The log runs in the region's (time, id) order: what ran after `key` is
                // at its end.
                while let Some(u) = log.last() {
                    if before((u.time, sp.id(u.i as usize)), key) {
                        break;
                    }
                    sp.roll_back(u, t);
                    log.pop();
                }
                log.clear();
                t.log = log;
            }
            ctl.stop.store(f64::INFINITY.to_bits(), Ordering::Relaxed);
            counts.border_events += sp.run_borders(end, sp.tally(sp.regions), at)?;
            counts.lead_seconds += lead_phase.elapsed().as_secs_f64();
        }
        let mut sums = Sums::default();
        for k in 0..=sp.regions {
            sums.merge(&sp.tally(k).sums);
        }
        Ok(sums)
    }
}

/// Whether the (time, id) key `a` comes before `b`.
#[inline]
fn before(a: (f64, u32), b: (f64, u32)) -> bool {
    a.0 < b.0 || (a.0 == b.0 && a.1 < b.1)
}
