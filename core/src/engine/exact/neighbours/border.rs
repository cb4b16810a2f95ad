//! A border event on the team, step by step as the protocol (`neighbours.rs`) has it: the
//! locks of every block it touches gathered (each standing at or before its key), what those
//! blocks ran after the key taken back (with the cascade of a taken-back border event), the
//! event run and logged in every touched log, and everything let go.

use super::{Key, Layout, Neighbours, Pause, Retry, before};
use crate::engine::exact::space::{Hand, TOUCH};
use crate::error::Result;
use std::sync::atomic::Ordering;
use std::time::Instant;

/// A border event's worker and what it asks for: its event's key, before the step's `end`.
struct Ask<'n> {
    nb: &'n Neighbours,
    lay: &'n Layout,
    w: usize,
    key: Key,
    end: f64,
}

/// What a worker running a border event holds and has asked for.
#[derive(Default)]
struct Hold {
    held: Vec<usize>,
    posted: Vec<usize>,
    touched: Vec<usize>,
}

impl Hand<'_, '_> {
    /// Run the border event `ev` (region, disc, time, word) of block `w` as the module
    /// documentation says.
    pub(super) fn border(
        &self,
        nb: &Neighbours,
        lay: &Layout,
        w: usize,
        ev: (usize, usize, f64, u32),
        end: f64,
        at: (u64, u64),
    ) -> std::result::Result<(), Retry> {
        let (i, now) = (ev.1, ev.2);
        let key = (now + 0.0, self.id(i));
        let mut hold = Hold::default();
        let began = Instant::now();
        let ask = Ask {
            nb,
            lay,
            w,
            key,
            end,
        };
        let gathered = self.gather(&ask, i, &mut hold);
        nb.counted[w]
            .waited_ns
            .fetch_add(began.elapsed().as_nanos() as u64, Ordering::Relaxed);
        // A roll-back that reached this block may have changed its next event.
        let gathered = gathered.and_then(|()| {
            if self.next_event(lay.blocks[w].clone(), end) == Some(ev) {
                Ok(())
            } else {
                Err(Retry::Again)
            }
        });
        if let Err(e) = gathered {
            self.let_go(nb, lay, w, &mut hold, end);
            return Err(e);
        }
        let touched = std::mem::take(&mut hold.touched);
        let mut ran = self.run_border(nb, w, ev, &touched, at);
        let mut count = 1;
        // The next events of the held blocks, in their (time, id) order, while each is a
        // border event touching held blocks only: they stand exactly where the serial run
        // would be, so these run at once, without a stop and a roll-back each (a disc at a
        // border often has several events there in a row).
        let mut all = hold.held.clone();
        all.push(w);
        while ran.is_ok() {
            let mut next: Option<(usize, (usize, usize, f64, u32))> = None;
            for &x in &all {
                if let Some(e) = self.next_event(lay.blocks[x].clone(), end)
                    && next.is_none_or(|(_, n)| before((e.2, self.id(e.1)), (n.2, self.id(n.1))))
                {
                    next = Some((x, e));
                }
            }
            let Some((x, e)) = next else { break };
            if !self.crosses(lay, x, e.1) {
                break;
            }
            let t = self.touched(lay, x, e.1, &all);
            if !t.iter().all(|b| all.contains(b)) {
                break;
            }
            ran = self.run_border(nb, x, e, &t, at);
            count += 1;
        }
        nb.counted[w]
            .border_events
            .fetch_add(count, Ordering::Relaxed);
        self.let_go(nb, lay, w, &mut hold, end);
        ran.map_err(Retry::Fail)
    }

    /// Run the border event `ev` of block `x`, which touches the blocks `touched` (held, as
    /// `x` is), and log it in the logs of all of them.
    fn run_border(
        &self,
        nb: &Neighbours,
        x: usize,
        ev: (usize, usize, f64, u32),
        touched: &[usize],
        at: (u64, u64),
    ) -> Result<()> {
        let (r, i, now, partner) = ev;
        // SAFETY: `x` holds region `r`'s block; the tally's reference is the only one to it
        // while the event runs.
        let tally = unsafe { self.tally(r) };
        // SAFETY: as above; the calendar's reference is used for this call only.
        unsafe { self.queue(r) }.take();
        self.watch(tally, at.0, at.1, now, i)?;
        let mut undo = self
            .run_event(i, now, partner, tally, true)
            .expect("a logged event");
        undo.seq = nb.seq.fetch_add(1, Ordering::Relaxed) + 1;
        undo.with[0] = x as u16;
        for (s, &b) in undo.with[1..].iter_mut().zip(touched) {
            *s = b as u16;
        }
        undo.n = (touched.len() + 1) as u8;
        for &b in undo.with() {
            self.log_push(b as usize, undo);
        }
        Ok(())
    }

    /// Take the locks of every block disc `i`'s event (key `key`) touches, each standing
    /// before `key`, into `hold` (its `touched`).
    fn gather(&self, a: &Ask, i: usize, hold: &mut Hold) -> std::result::Result<(), Retry> {
        let (nb, lay, w, key) = (a.nb, a.lay, a.w, a.key);
        loop {
            let want = self.touched(lay, w, i, &hold.held);
            debug_assert!(want.len() < TOUCH);
            for &x in &want {
                if !hold.posted.contains(&x) {
                    nb.post(x, w, key);
                    hold.posted.push(x);
                }
            }
            let mut pause = Pause::new(nb);
            while want.iter().any(|x| !hold.held.contains(x)) {
                self.keep(a, hold)?;
                for &x in &want {
                    if !hold.held.contains(&x) && self.try_hold(a, x, true) {
                        hold.held.push(x);
                    }
                }
                pause.wait();
            }
            for &x in &want {
                self.roll_back_to(a, x, hold)?;
            }
            let again = self.touched(lay, w, i, &hold.held);
            if again.iter().all(|x| hold.held.contains(x)) {
                hold.touched = again;
                return Ok(());
            }
        }
    }

    /// Whether worker `w` (running the event `key`) may keep waiting: not if the step is
    /// ending on an error, nor if an earlier request waits on a block it holds.
    fn keep(&self, a: &Ask, hold: &Hold) -> std::result::Result<(), Retry> {
        let (nb, w, key) = (a.nb, a.w, a.key);
        if nb.abort.load(Ordering::Relaxed)
            || nb.earlier_request(w, w, key)
            || hold.held.iter().any(|&x| nb.earlier_request(x, w, key))
        {
            return Err(Retry::Again);
        }
        Ok(())
    }

    /// Take block `x`'s lock for worker `w`'s event `key`, if its worker let it go, no earlier
    /// request waits on it, and (if `at_key`) it has no event left before `key`.
    fn try_hold(&self, a: &Ask, x: usize, at_key: bool) -> bool {
        let (nb, w, key) = (a.nb, a.w, a.key);
        if nb.gates[x].lock.load(Ordering::Relaxed) != 0
            || (at_key && before(nb.published(x), key))
            || nb.earlier_request(x, w, key)
            || !nb.try_take(x, w)
        {
            return false;
        }
        if at_key {
            let next = self.next_key(a.lay.blocks[x].clone(), a.end);
            if next.is_some_and(|n| before(n, key)) {
                nb.publish(x, next);
                nb.release(x);
                return false;
            }
        }
        nb.lower(x, key);
        true
    }

    /// Take back what block `x` ran after `key` in the serial order: from the first logged
    /// event with a later key up (the log runs in time order; among events of one instant, an
    /// event made by a later one runs after it, whatever its id).
    fn roll_back_to(&self, a: &Ask, x: usize, hold: &mut Hold) -> std::result::Result<(), Retry> {
        let key = a.key;
        let first = {
            // SAFETY: the only reference to the log while this block reads it; `id` reads
            // no log.
            let log = unsafe { self.log(x) };
            let (mut first, mut k) = (log.len(), log.len());
            while k > 0 && log[k - 1].time >= key.0 {
                k -= 1;
                if before(key, (log[k].time + 0.0, self.id(log[k].i as usize))) {
                    first = k;
                }
            }
            first
        };
        // SAFETY: the reference lives in the condition only.
        while unsafe { self.log(x) }.len() > first {
            self.undo_top(a, x, hold)?;
        }
        Ok(())
    }

    /// Undo the newest event of block `x`'s log; a border event once every block it touched
    /// has taken back what it ran after it.
    fn undo_top(&self, a: &Ask, x: usize, hold: &mut Hold) -> std::result::Result<(), Retry> {
        let (nb, w, key) = (a.nb, a.w, a.key);
        let top = self.log_back(x).expect("an entry to undo");
        if top.n == 0 {
            self.roll_back(&top);
            self.log_pop(x);
            return Ok(());
        }
        for &b in top.with() {
            let b = b as usize;
            if b == x {
                continue;
            }
            if b != w && !hold.held.contains(&b) {
                if !hold.posted.contains(&b) {
                    nb.post(b, w, key);
                    hold.posted.push(b);
                }
                let mut pause = Pause::new(nb);
                while !self.try_hold(a, b, false) {
                    self.keep(a, hold)?;
                    pause.wait();
                }
                hold.held.push(b);
            }
            while self.log_back(b).map(|e| e.seq) != Some(top.seq) {
                self.undo_top(a, b, hold)?;
            }
        }
        self.roll_back(&top);
        nb.counted[w].undone_borders.fetch_add(1, Ordering::Relaxed);
        for &b in top.with() {
            let popped = self.log_pop(b as usize);
            debug_assert_eq!(popped.map(|e| e.seq), Some(top.seq));
        }
        Ok(())
    }

    /// Let go of everything worker `w` holds and has asked for: each held block's next
    /// event published, and counted busy again if it was idle and now has events.
    fn let_go(&self, nb: &Neighbours, lay: &Layout, w: usize, hold: &mut Hold, end: f64) {
        for &x in &hold.posted {
            nb.withdraw(x, w);
        }
        for &x in &hold.held {
            let next = self.next_key(lay.blocks[x].clone(), end);
            let g = &nb.gates[x];
            if next.is_some() && g.idle.load(Ordering::Relaxed) {
                nb.busy.fetch_add(1, Ordering::AcqRel);
                g.idle.store(false, Ordering::Release);
            }
            nb.publish(x, next);
            nb.release(x);
        }
        *hold = Hold::default();
    }
}
