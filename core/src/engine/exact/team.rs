//! The exact engine's step on the pinned team: the step's opening barrier, each worker's
//! block of regions run by the protocol of `neighbours.rs` (border events agreed between the
//! blocks they touch, no barrier between), the step's end when no block has an event left,
//! and the lead's decision of the next step's team.
//!
//! Three team-wide barriers a step, whatever the team's size: the step's opening, its end,
//! and the lead's word on who runs the next step.

use super::neighbours::Neighbours;
use super::sim::{Layout, Sim, lay_out_rows};
use super::space::{Hand, Space, Sums};
use crate::error::Result;
use crate::state::config::TeamPolicy;
use crate::team::Barrier;
use crate::team::adapt::{Adapt, Rejoin, Roster, RunDelay};
use crossbeam::utils::CachePadded;
use std::sync::atomic::{AtomicPtr, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// What the team's regions did over a run, for the summary and `--stats-json`.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct TeamCounts {
    /// Regions the box was cut into.
    pub regions: usize,
    /// Workers that ran them.
    pub workers: usize,
    /// Windows: the team's phases between barriers (one a step).
    pub windows: u64,
    /// Team-wide barriers: every worker of the step's team waits at each (three a step: its
    /// opening, its end, and the lead's word on the next step's team).
    pub global_barriers: u64,
    /// Team-wide barriers of a start on the team (four: its opening, past the
    /// discs' laying out, between the events' finding and their queueing, its end), outside
    /// the steps.
    pub start_barriers: u64,
    /// Border events: run by one worker with the blocks they touch stopped; those that stand
    /// at the steps' ends (a function of the scene and the blocks, as the events are). The
    /// counts below it, like the seconds, are the protocol's and vary run to run with the
    /// workers' timing: what ran ahead and was taken back, the stops, the retries.
    pub border_events: u64,
    /// Events run ahead and taken back.
    pub rolled_back: u64,
    /// Border events put off because an earlier one needed a block they held.
    pub retries: u64,
    /// Seconds the workers spent at the team-wide barriers, summed over the workers.
    pub wait_seconds: f64,
    /// Stops: a worker let its block go for a neighbour's border event.
    pub stops: u64,
    /// Border events run ahead and taken back (each with what every block it touched ran
    /// after it): the roll-backs that reach past one block.
    pub undone_borders: u64,
    /// Seconds the workers spent waiting for neighbours, summed over the workers: stopped
    /// for a neighbour's border event, or gathering the blocks of their own.
    pub neighbour_wait_seconds: f64,
    /// The same, each worker's.
    pub neighbour_waits: Vec<f64>,
    /// Steps run at each team size, `team_steps[k - 1]` for k workers (fewer than all only
    /// under `--team adapt`, beside other programs or with more workers than cores).
    pub team_steps: Vec<u64>,
}

/// What the lead tells the workers at the step's first barrier, in the low bits of
/// `Control::cmd` (the step in the others: a worker that reads the command late, once the
/// lead has gone on to the next step's first window, sees that its step has ended).
const WINDOW: u64 = 0;
const STEP_END: u64 = 1;
const FINISH: u64 = 2;
const START: u64 = 3;

/// Team-wide barriers of a start on the team: its opening, past the discs' laying out, past
/// the first events' finding, and its end.
pub(super) const START_BARRIERS: u64 = 4;

/// What the lead tells the workers, and what they tell it back.
pub(super) struct Control {
    /// For a team of `k` workers, `views[k - 1]`: its barrier (each worker's regions are the
    /// blocks' protocol's: `nb`).
    views: Vec<Barrier>,
    /// `step << 2` and [`WINDOW`], [`STEP_END`] or [`FINISH`], read after the window's first
    /// barrier.
    cmd: AtomicU64,
    /// The step's end (f64 bits), the step and the epoch, for the next window.
    end: AtomicU64,
    step: AtomicU64,
    epoch: AtomicU64,
    /// The blocks' protocol.
    pub nb: Neighbours,
    /// The insertions a queue is sized for at a start on the team (f64 bits).
    rate: AtomicU64,
    /// At a start on the team, the lead's [`Layout`] (null otherwise): set before the
    /// start's first barrier, read by the workers until its last, while the lead keeps it.
    lay: AtomicPtr<()>,
    /// Who runs the next step (`--team adapt`: no more workers than cores, fewer while other
    /// programs take them; the rest sleep), and each worker's run-queue wait in its last step.
    pub roster: Roster,
    adapting: bool,
    delays: Vec<CachePadded<AtomicU64>>,
    /// Each worker's nanoseconds waiting at the barriers.
    waits: Vec<CachePadded<AtomicU64>>,
    /// Whether the lead has ended the team (the lead's own flag).
    ended: std::sync::atomic::AtomicBool,
    /// Team-wide barriers of the steps so far, counted by the lead (each one every worker of
    /// the step's team passes), and those of a start on the team.
    barriers: AtomicU64,
    start_barriers: AtomicU64,
}

impl Control {
    /// The control of `workers` workers on `regions` regions, from step `first`, under the
    /// team policy `team` (only `adapt` changes the team's size), and the lead's decisions
    /// of the team's size where it adapts.
    pub fn new(
        workers: usize,
        regions: usize,
        row_region: &[u16],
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
            views: (1..=workers).map(Barrier::new).collect(),
            cmd: AtomicU64::new(WINDOW),
            end: AtomicU64::new(0),
            step: AtomicU64::new(0),
            epoch: AtomicU64::new(0),
            nb: Neighbours::new(workers, regions, row_region),
            rate: AtomicU64::new(0),
            lay: AtomicPtr::new(std::ptr::null_mut()),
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
            start_barriers: AtomicU64::new(0),
        };
        (ctl, adapt)
    }

    /// Seconds waited, over the workers.
    pub fn waited(&self) -> f64 {
        let ns: u64 = self.waits.iter().map(|w| w.load(Ordering::Relaxed)).sum();
        Duration::from_nanos(ns).as_secs_f64()
    }

    /// Team-wide barriers the run's steps have passed so far, and its start.
    pub fn barriers(&self) -> (u64, u64) {
        (
            self.barriers.load(Ordering::Relaxed),
            self.start_barriers.load(Ordering::Relaxed),
        )
    }

    /// Worker `w`'s wait at the barrier of a team of `k`, counted.
    fn wait(&self, k: usize, w: usize) {
        if w == 0 {
            self.barriers.fetch_add(1, Ordering::Relaxed);
        }
        let t = Instant::now();
        self.views[k - 1].wait();
        self.waits[w].fetch_add(t.elapsed().as_nanos() as u64, Ordering::Relaxed);
    }

    /// Worker `w`'s share of a step in a team of `k`: its block's events, an error kept in
    /// its first region's tally for the lead.
    fn regions(&self, sp: Hand, k: usize, w: usize) {
        let end = f64::from_bits(self.end.load(Ordering::Relaxed));
        let at = (
            self.step.load(Ordering::Relaxed),
            self.epoch.load(Ordering::Relaxed),
        );
        let block = self.nb.regions_of(k, w);
        if let Err(e) = sp.run_block(&self.nb, k, w, end, at) {
            // The worker holds no lock now: the tally is written before the barrier the
            // lead reads it after.
            // SAFETY: the block's tally, and no other reference to it is in use.
            unsafe { sp.tally(block.start) }.error = Some(e);
        }
    }

    /// Worker `w` (not the lead): the windows of every step it is in, asleep in the others,
    /// until the lead says the run is over.
    pub fn worker(&self, sp: &Space, w: usize) {
        // SAFETY: this worker uses the hand only in the steps it is opened into (`regions`:
        // its block by the rules of `neighbours.rs`, touching a block's elements only under
        // its lock); between steps it waits at the barrier while the lead works alone, and
        // the hand's references end with each event.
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
                    START => self.start_block(sp, k, w),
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
        self.barriers.fetch_add(1, Ordering::Relaxed);
        self.views[k - 1].wait();
    }

    /// Worker `w`'s part of a start on a team of `k` (the lead binned the discs by cell, in
    /// [`Control::lay`]): its block's discs laid out and its rows' cells linked, then, past
    /// a barrier, the events of its block's discs found while every disc is only read, then,
    /// past another, given to the discs and put in its regions' queues (each region's its
    /// own: no one else touches them), and a barrier. The discs of a block are a run of
    /// indices: they are in the order of their cells, and a block is whole rows.
    fn start_block(&self, sp: Hand, k: usize, w: usize) {
        // SAFETY: the lead stored a pointer to its `Layout` before the start's first
        // barrier and keeps the layout alive and unchanged until after the start's last,
        // which this worker passes before it returns; nobody writes the scene or the bins
        // in between.
        let lay = unsafe { &*(self.lay.load(Ordering::Relaxed) as *const Layout) };
        let regions = self.nb.regions_of(k, w);
        let region = |i: usize| sp.row_region[sp.d(i).cy as usize] as usize;
        let first_row = |r: usize| sp.row_region.partition_point(|&g| (g as usize) < r);
        let rows = first_row(regions.start)..first_row(regions.end);
        let discs = lay.discs_of(sp.grid.dim, &rows);
        // This block's discs and its rows' cells, which no other worker writes or reads
        // before the barrier below.
        lay_out_rows(sp, lay, rows);
        // Past it every disc is laid out: a block's events read its neighbours' discs.
        self.wait(k, w);
        for i in discs.clone() {
            // SAFETY: a region of this block, which no other worker touches in this phase;
            // `find` uses no tally but the one it is given.
            let f = sp.find(i, 0.0, unsafe { sp.tally(region(i)) });
            sp.set_found(i, f);
        }
        self.wait(k, w);
        for i in discs.clone() {
            let t = sp.apply(i, sp.found(i));
            sp.record(i, t, sp.partner_of(i));
        }
        sp.fill_queues(
            regions,
            discs,
            f64::from_bits(self.rate.load(Ordering::Relaxed)),
        );
        self.wait(k, w);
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
        self.barriers.fetch_add(1, Ordering::Relaxed);
        self.views[k - 1].wait();
        self.roster.finish();
    }
}

impl Sim<'_, '_> {
    /// The start of a run at step `epoch` from the scene's state, on the team `ctl` where
    /// its first step has more than one worker: the lead lays the discs out, and every worker
    /// predicts its block's events and fills its regions' queues ([`Control::start_block`]).
    pub fn start_on(&mut self, epoch: u64, ctl: &Control) {
        let k = ctl.roster.next().team;
        if k == 1 || self.sp.regions == 1 {
            self.start(epoch);
            return;
        }
        self.bin(epoch);
        ctl.rate
            .store(self.queue_rate().to_bits(), Ordering::Relaxed);
        {
            let lay = self.layout();
            ctl.lay
                .store(&lay as *const Layout as *mut (), Ordering::Relaxed);
            ctl.cmd.store(START, Ordering::Relaxed);
            // The barrier publishes the bins and the stores above to the workers.
            ctl.wait(k, 0);
            ctl.start_block(self.sp, k, 0);
            // Every worker has passed the start's last barrier: none reads the layout
            // again, and it ends here.
            ctl.lay.store(std::ptr::null_mut(), Ordering::Relaxed);
        }
        self.started();
        // The start's four barriers are the run's, not a step's.
        ctl.barriers.fetch_sub(START_BARRIERS, Ordering::Relaxed);
        ctl.start_barriers
            .fetch_add(START_BARRIERS, Ordering::Relaxed);
    }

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
            // SAFETY: between steps, the lead's; the only reference in use.
            let t = unsafe { sp.tally(k) };
            t.sums = Sums::default();
            t.still = (0, f64::NEG_INFINITY);
        }
        ctl.end.store(end.to_bits(), Ordering::Relaxed);
        ctl.step.store(step, Ordering::Relaxed);
        ctl.epoch.store(self.epoch, Ordering::Relaxed);
        let k = ctl.roster.next().team;
        ctl.nb.begin_step(k);
        counts.windows += 1;
        // The barrier publishes the stores above, and the lead's writes between steps, to
        // the workers; the second publishes theirs to the lead.
        ctl.open_window(step, k);
        ctl.regions(sp, k, 0);
        ctl.wait(k, 0);
        for r in 0..sp.regions {
            // SAFETY: the team waits at the barrier: the lead's; used for this read only.
            if let Some(e) = unsafe { sp.tally(r) }.error.take() {
                return Err(e);
            }
        }
        // Every event of the step stands: nothing is taken back past its end.
        for b in 0..k {
            // SAFETY: as above.
            unsafe { sp.log(b) }.clear();
        }
        let mut sums = Sums::default();
        for k in 0..=sp.regions {
            // SAFETY: as above.
            sums.merge(&unsafe { sp.tally(k) }.sums);
        }
        Ok(sums)
    }
}
