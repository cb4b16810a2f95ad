//! The end of a step across the ranks: the state gathered on rank 0 when something needs it,
//! the observer and the checkpoint there, one verdict for every rank, the strips' balance; and
//! each rank's report at the end of the run.

use super::wire::{Pack, Unpack, pack_impulses, pack_state, pack_sum, unpack_impulses, unpack_sum};
use super::{Comm, RankCtx, RankLead, library_version, output};
use crate::engine::schedule::{checkpoint_done, record_step, stopped_early};
use crate::engine::{PassGovernor, StepInfo, StopReason};
use crate::error::Error;
use crate::format::TraceFormat;
use crate::format::split::Disc;
use crate::geometry::decompose::{StripMode, Strips};
use crate::physics::real::Real;
use crate::state::world::DiscSet;
use crate::team;
use std::sync::atomic::Ordering::Relaxed;

/// What one rank reports at the end (gathered on rank 0 for the summary and `--stats-json`).
pub(super) fn rank_report<R: Real>(
    ctx: &RankCtx<R>,
    lead: &RankLead,
    pinned: &[Option<usize>],
    steps: u64,
) -> serde_json::Value {
    let s = &lead.comm.stats;
    let per_step = |v: u64| v as f64 / steps.max(1) as f64;
    let pct = |h: &Option<hdrhistogram::Histogram<u64>>| {
        h.as_ref().filter(|h| !h.is_empty()).map(|h| {
            serde_json::json!({
                "calls": h.len(),
                "p50_us": h.value_at_quantile(0.5) as f64 / 1e3,
                "p99_us": h.value_at_quantile(0.99) as f64 / 1e3,
                "max_us": h.max() as f64 / 1e3,
                "total_ms": h.mean() * h.len() as f64 / 1e6,
            })
        })
    };
    let cpus: Vec<usize> = team::Topology::live().usable_ids();
    let p = &ctx.pub_;
    serde_json::json!({
        "rank": lead.comm.rank,
        "ranks": lead.comm.size,
        "mpi_library": library_version(),
        "cpus": cpus,
        "pinned_to": pinned,
        "rows": [p.lo.load(Relaxed), p.hi.load(Relaxed)],
        "discs": p.own.load(Relaxed),
        "messages_per_step": per_step(s.messages),
        "bytes_per_step": per_step(s.bytes),
        "exchange": pct(&s.exchange_ns),
        "global_count": pct(&s.count_ns),
        "migrate_gather": pct(&s.move_ns),
        "rebalanced_steps": lead.rebalanced,
        "imbalance_mean": if lead.imbalance.1 > 0 { lead.imbalance.0 / lead.imbalance.1 as f64 } else { 1.0 },
    })
}

pub(super) fn gather_reports(comm: &mut Comm, mine: &serde_json::Value) -> Vec<serde_json::Value> {
    let text = mine.to_string();
    match comm.gather(text.as_bytes()) {
        Some(all) => all
            .iter()
            .filter_map(|b| serde_json::from_slice(b).ok())
            .collect(),
        None => Vec::new(),
    }
}

/// The end of a step on worker 0: gather the state on rank 0 if it is needed, run the
/// observer there, agree on whether to go on, and move the strips if the balance drifted.
///
/// # Safety
/// Worker 0, while every other worker waits at a barrier; after the write-back.
pub(super) unsafe fn observe<R: Real>(
    ctx: &RankCtx<R>,
    lead: &mut RankLead,
    dst: &DiscSet<R>,
    step: u64,
    gov: &PassGovernor,
    stop: Option<StopReason>,
) {
    let (w, p) = (ctx.w, &ctx.pub_);
    let me = lead.comm.rank;
    let own = p.own.load(Relaxed);
    let last = step == ctx.steps;
    if ctx.need_state {
        let mut mine = Pack::default();
        if me != 0 {
            for i in 0..own {
                // SAFETY: the function's contract.
                unsafe { pack_state(&mut mine, dst, i) };
            }
        }
        if let Some(all) = lead.comm.gather(&mine.0) {
            // SAFETY: observe phase: no worker writes the scene now.
            for bytes in all.iter().skip(1) {
                let mut u = Unpack::new(bytes);
                while !u.done() {
                    let id = u.index("disc id", w.n);
                    let (x, y, vx, vy) = (u.f64(), u.f64(), u.f64(), u.f64());
                    // SAFETY: observe phase: the other workers wait at its barrier, so this
                    // thread alone writes the scene's columns.
                    unsafe {
                        w.x.set(id, x);
                        w.y.set(id, y);
                        w.vx.set(id, vx);
                        w.vy.set(id, vy);
                    }
                }
            }
        }
    }
    let mut unresolved = 0;
    let mut failed = None;
    if let Some(reason) = stop {
        let left = colliding_left(ctx, lead, dst);
        match stopped_early(ctx.cfg, gov, step, reason, left) {
            Ok(count) => unresolved = count,
            Err(e) => failed = Some(e),
        }
    }
    // The step's impulses under --observe, as one process has them: every rank's exact sums,
    // added on rank 0 (exactly, so in any order) and rounded once; with the kinetic sums the
    // ranks add by rows where they are due.
    let kinetic_due = w.kinetic_due(step);
    let (impulses, kinetic) = if w.observe {
        let mut mine = Pack::default();
        pack_impulses(&mut mine, &w.ctl.take_impulse_sums(true));
        if kinetic_due {
            for k in &w.ctl.kinetic {
                pack_sum(&mut mine, &k.take());
            }
        }
        lead.comm
            .gather(&mine.0)
            .map(|all| {
                let mut total = crate::physics::model::ImpulseSum {
                    measured: true,
                    ..Default::default()
                };
                let mut kin = <[crate::physics::sum::ExactSum; 3]>::default();
                for b in &all {
                    let mut u = Unpack::new(b);
                    total.merge(&unpack_impulses(&mut u));
                    if kinetic_due {
                        kin.iter_mut().for_each(|k| k.merge(&unpack_sum(&mut u)));
                    }
                }
                let kinetic = kinetic_due.then(|| crate::physics::moments::Kinetic {
                    v2: kin[0].value(),
                    v4: kin[1].value(),
                    msd: kin[2].value(),
                });
                (total.value(), kinetic)
            })
            .unwrap_or_default()
    } else {
        Default::default()
    };
    // The lead's per-step record under --stats, as one process keeps it: the candidates
    // examined on every rank, and the energy (exactly, as one process adds it) and top speed of
    // every rank's discs, gathered on rank 0. Every rank has the same settings, so all gather
    // or none.
    let totals = ctx
        .cfg
        .stats
        .then(|| {
            let (lo, hi) = (p.lo.load(Relaxed), p.hi.load(Relaxed));
            let examined: u64 = (lo..hi).map(|r| ctx.row_work[r].load(Relaxed)).sum();
            let mut mine = Pack::default();
            mine.u64(examined);
            pack_sum(&mut mine, &w.ctl.energy.take());
            mine.f64(w.ctl.max_speed.load(Relaxed));
            lead.comm.gather(&mine.0).map(|all| {
                let (x, e, t) = all.iter().fold(
                    (0u64, crate::physics::sum::ExactSum::default(), 0.0f64),
                    |(x, mut e, t), b| {
                        let mut u = Unpack::new(b);
                        let examined = u.u64();
                        e.merge(&unpack_sum(&mut u));
                        (x + examined, e, t.max(u.f64()))
                    },
                );
                (x, e.value(), t)
            })
        })
        .flatten();
    // Rank 0 observes; its verdict (go on or stop) is every rank's.
    let mut verdict = vec![0u8];
    if let Some(e) = failed {
        lead.error = Some(e);
        verdict[0] = 1;
    } else if let Some(obs) = lead.obs.as_deref_mut() {
        let info = StepInfo {
            step,
            passes: gov.passes(),
            pairs: p.pairs.load(Relaxed),
            wall_discs: p.walls.load(Relaxed),
            collisions: gov.collisions(),
            unresolved,
            largest_group: 0,
            helped: 0,
            rebinned: p.sorted.load(Relaxed),
            impulses,
            kinetic,
        };
        // SAFETY: observe phase: the scene is complete (when needed) and nobody writes it.
        let scene = unsafe { w.scene() };
        if let Err(e) = record_step(&mut lead.records, obs, scene, &info, totals) {
            lead.error = Some(e);
            verdict[0] = 2;
        }
    }
    lead.comm.max_u8(&mut verdict);
    if verdict[0] == 2 && lead.error.is_none() {
        lead.error = Some(Error::Rank {
            code: 1,
            msg: "rank 0 could not record a step (see its message); every rank stops".into(),
        });
    }
    if verdict[0] != 0 {
        p.abort.store(true, Relaxed);
        return;
    }
    // The files: every rank writes its part, and a failure anywhere stops every rank alike.
    // SAFETY: the function's contract.
    if let Err(e) = unsafe { write_files(ctx, lead, dst, step) } {
        lead.error = Some(e);
        p.abort.store(true, Relaxed);
        return;
    }
    if !last
        && lead.policy.mode == StripMode::Balance
        && step.is_multiple_of(lead.policy.every.max(1))
    {
        rebalance(ctx, lead);
    }
}

/// Count the discs still colliding after a step that stopped early, as one process would
/// (`colliding_discs` on the whole state, in f64): each rank tests its own discs against the
/// walls and its strip's pairs (a halo disc is the rank above's, with the velocities the edge
/// exchanges gave it), and rank 0 counts the ids found, each once.
pub(super) fn colliding_left<R: Real>(
    ctx: &RankCtx<R>,
    lead: &mut RankLead,
    dst: &DiscSet<R>,
) -> usize {
    let (w, p) = (ctx.w, &ctx.pub_);
    let (lo, hi) = (p.lo.load(Relaxed), p.hi.load(Relaxed));
    let (l, r) = ctx.box_;
    let tol = w.tol.to_f64();
    let mut mine = Pack::default();
    // SAFETY: observe phase: the other workers wait at the observe barrier, so nothing
    // writes the arenas or the set while the lead reads them.
    unsafe {
        let at = |i: usize| {
            let [vx, vy] = dst.v.get(i);
            [dst.x.get(i), dst.y.get(i), vx, vy].map(|v| v.to_f64())
        };
        for i in 0..p.own.load(Relaxed) {
            let [x, y, vx, vy] = at(i);
            if crate::physics::model::wall_collides(x, y, vx, vy, r, l) {
                mine.u32(dst.id.get(i));
            }
        }
        for arena in w.rows.slice(lo..hi) {
            for pair in &arena.pairs {
                let (a, b) = (pair.a as usize, pair.b as usize);
                let ([xa, ya, vxa, vya], [xb, yb, vxb, vyb]) = (at(a), at(b));
                let g = crate::physics::model::PairGeom::new(xa, ya, xb, yb);
                if crate::physics::model::pair_collides(&g, vxa, vya, vxb, vyb, tol) {
                    mine.u32(dst.id.get(a));
                    mine.u32(dst.id.get(b));
                }
            }
        }
    }
    let count = lead.comm.gather(&mine.0).map(|all| {
        let mut ids: Vec<u32> = all
            .iter()
            .flat_map(|b| b.chunks_exact(4))
            .map(|c| u32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect();
        ids.sort_unstable();
        ids.dedup();
        ids.len()
    });
    let mut v = [count.unwrap_or(0) as u64];
    lead.comm.sum(&mut v);
    v[0] as usize
}

/// Disc `i` of `dst` in f64, velocities times `k` (the sub-stepped scene's, scaled back as
/// `run`'s observer scales them).
///
/// # Safety
/// Observe phase: nobody writes the set.
unsafe fn disc_at<R: Real>(dst: &DiscSet<R>, k: u64, i: usize) -> Disc {
    // SAFETY: the function's contract.
    unsafe {
        let [vx, vy] = dst.v.get(i);
        let (mut vx, mut vy) = (vx.to_f64(), vy.to_f64());
        if k > 1 {
            let kf = k as f64;
            (vx, vy) = (vx * kf, vy * kf);
        }
        (
            dst.id.get(i),
            [dst.x.get(i).to_f64(), dst.y.get(i).to_f64(), vx, vy],
        )
    }
}

/// The files of step `step`, every rank its part: the trace's step, the final state after the
/// last step, and a checkpoint when one is due or an interrupt asked for it.
///
/// # Safety
/// Worker 0, while every other worker waits at a barrier; after the write-back.
unsafe fn write_files<R: Real>(
    ctx: &RankCtx<R>,
    lead: &mut RankLead,
    dst: &DiscSet<R>,
    step: u64,
) -> crate::error::Result<()> {
    let (n, k) = (ctx.n, ctx.k);
    let (l, r) = ctx.box_;
    // Files hold the steps of the scene as given: every k-th sub-step.
    if step.is_multiple_of(k) {
        let own = ctx.pub_.own.load(Relaxed);
        // SAFETY: the function's contract.
        let disc = |i: usize| unsafe { disc_at(dst, k, i) };
        let io = &mut *lead.io;
        if let Some((file, format, at)) = &mut io.trace {
            let (sc, f) = (&mut io.scratch, *format);
            *at +=
                output::write_state(lead.comm, sc, file, f, step / k, n, (l, r), *at, own, disc)?;
        }
        if step == ctx.steps
            && let Some(file) = &io.out
        {
            // The last step's pair lists are done with: their memory holds the block the
            // writing builds, instead of adding to the rank's peak.
            let (lo, hi) = (ctx.pub_.lo.load(Relaxed), ctx.pub_.hi.load(Relaxed));
            // SAFETY: observe phase after the last step: nothing reads the arenas again, and
            // the other workers wait at a barrier.
            for arena in unsafe { ctx.w.rows.slice_mut(lo..hi) } {
                *arena = Default::default();
            }
            let t0 = std::time::Instant::now();
            let sc = &mut io.scratch;
            let text = TraceFormat::Text;
            output::write_state(lead.comm, sc, file, text, step / k, n, (l, r), 0, own, disc)?;
            io.written = t0.elapsed();
        }
    }
    let Some(plan) = &ctx.cfg.checkpoint else {
        return Ok(());
    };
    // An interrupt may reach only some ranks: any rank's is every rank's.
    let mut asked = vec![u8::from(crate::interrupt::requested())];
    lead.comm.max_u8(&mut asked);
    if !(plan.every.is_some_and(|k| step.is_multiple_of(k)) || asked[0] != 0) {
        return Ok(());
    }
    // The engine's order is every rank's set in rank order (strips follow key order): each
    // rank writes its own discs where they are, after the ranks below.
    let file = output::open_shared(lead.comm, &plan.path)?;
    let mut text = if lead.comm.rank == 0 {
        crate::format::checkpoint::checkpoint_head(
            (n, l, r, ctx.steps),
            step,
            plan.engine,
            ctx.w.tol.to_f64(),
            ctx.cfg.precision,
            0.0,
        )
    } else {
        String::new()
    };
    for i in 0..ctx.pub_.own.load(Relaxed) {
        // SAFETY: the function's contract.
        let (id, v) = unsafe { disc_at(dst, 1, i) };
        crate::format::checkpoint::checkpoint_line(&mut text, id, v, None);
    }
    output::write_pieces(lead.comm, &file, 0, text.as_bytes())?;
    drop(text);
    output::commit_shared(lead.comm, file)?;
    if asked[0] != 0 {
        return Err(checkpoint_done(plan, step));
    }
    Ok(())
}

/// Move the cuts if the strips' loads drifted apart (LAMMPS's `balance shift`): every rank
/// sums the same row loads and takes the same decision.
pub(super) fn rebalance<R: Real>(ctx: &RankCtx<R>, lead: &mut RankLead) {
    let (w, p) = (ctx.w, &ctx.pub_);
    let lay = w.lay;
    let (lo, hi) = (p.lo.load(Relaxed), p.hi.load(Relaxed));
    let mut load = vec![0u64; lay.sdy];
    for (row, slot) in load.iter_mut().enumerate().take(hi).skip(lo) {
        // SAFETY: observe phase: `start` is stable until the next prefix phase.
        *slot = unsafe { w.row_weight(row, ctx.row_work[row].load(Relaxed)) };
    }
    lead.comm.sum(&mut load);
    let now = lead.strips.imbalance(&load);
    lead.imbalance.0 += now;
    lead.imbalance.1 += 1;
    if now <= lead.policy.threshold {
        return;
    }
    let next = Strips::by_load(&load, lead.comm.size);
    if next.imbalance(&load) < now && next != lead.strips {
        lead.strips = next;
        lead.rebalanced += 1;
        let me = lead.comm.rank;
        let rows = lead.strips.rows(me);
        p.lo.store(rows.start, Relaxed);
        p.hi.store(rows.end, Relaxed);
        p.above.store(lead.strips.above(me).is_some(), Relaxed);
        p.below.store(lead.strips.below(me).is_some(), Relaxed);
    }
}
