//! The messages between ranks: little-endian records, and the changes of a shared edge row.
//! A message is data from another process, so every index and length taken from it is checked
//! in every build before the unsafe write it feeds ([`Unpack::index`], [`check_slot`]); a short
//! message ends the run in [`Unpack`]'s reads.

use crate::physics::real::Real;
use crate::state::world::{DiscSet, World};
use std::sync::atomic::Ordering::Relaxed;

/// Little-endian packing of the messages.
#[derive(Default)]
pub(super) struct Pack(pub(super) Vec<u8>);

impl Pack {
    pub(super) fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(super) fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(super) fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
}

pub(super) struct Unpack<'b> {
    b: &'b [u8],
    at: usize,
}

/// An exact sum, to be added on another rank ([`crate::physics::sum::ExactSum::to_words`]).
pub(super) fn pack_sum(p: &mut Pack, s: &crate::physics::sum::ExactSum) {
    let (limbs, special) = s.to_words();
    for l in limbs {
        p.u64(l as u64);
    }
    p.f64(special);
}

/// What [`pack_sum`] packed.
pub(super) fn unpack_sum(u: &mut Unpack) -> crate::physics::sum::ExactSum {
    let limbs = std::array::from_fn(|_| u.u64() as i64);
    crate::physics::sum::ExactSum::from_words(limbs, u.f64())
}

/// A rank's impulses of a step, exactly.
pub(super) fn pack_impulses(p: &mut Pack, imp: &crate::physics::model::ImpulseSum) {
    p.u64(imp.pair_hits);
    p.u64(imp.wall_hits);
    for s in &imp.sums {
        pack_sum(p, s);
    }
}

/// What [`pack_impulses`] packed.
pub(super) fn unpack_impulses(u: &mut Unpack) -> crate::physics::model::ImpulseSum {
    let (pair_hits, wall_hits) = (u.u64(), u.u64());
    let sums = std::array::from_fn(|_| unpack_sum(u));
    crate::physics::model::ImpulseSum {
        measured: true,
        pair_hits,
        wall_hits,
        sums,
    }
}

impl<'b> Unpack<'b> {
    pub(super) fn new(b: &'b [u8]) -> Self {
        Unpack { b, at: 0 }
    }
    pub(super) fn done(&self) -> bool {
        self.at >= self.b.len()
    }
    pub(super) fn take<const K: usize>(&mut self) -> [u8; K] {
        let v: [u8; K] = self.b[self.at..self.at + K]
            .try_into()
            .expect("a message holds whole records");
        self.at += K;
        v
    }
    pub(super) fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    pub(super) fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    pub(super) fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
    /// A u32 the receiver will index with, checked against `len` in every build: the unsafe
    /// writes it feeds check bounds only in debug builds, and a message is data from another
    /// process (a short message already ends the run in `take`).
    pub(super) fn index(&mut self, what: &str, len: usize) -> usize {
        let v = self.u32() as usize;
        assert!(
            v < len,
            "a message between ranks holds {what} {v}, past the {len} there are (a bug in the wire format)"
        );
        v
    }
}

/// Check, in every build, that a received disc goes to a slot of `set`.
pub(super) fn check_slot<R: Real>(set: &DiscSet<R>, i: usize) {
    assert!(
        i < set.id.len(),
        "messages between ranks hold more discs than the {} slots of the set they fill (a bug in the wire format)",
        set.id.len()
    );
}

/// Bytes of one migrating or gathered disc: id, x, y, vx, vy.
/// Bytes of a disc packed from or into `set`: its id and four f64s, and its start where the
/// set carries the starts (`--observe`: every rank's sets do, or none).
pub(super) fn disc_bytes<R: Real>(set: &DiscSet<R>) -> usize {
    4 + 4 * 8 + if set.origin.is_empty() { 0 } else { 2 * 8 }
}

/// One disc's state, packed: its id, position and velocity (what rank 0 puts in the scene).
///
/// # Safety
/// No other thread writes index `i` of `set` now.
pub(super) unsafe fn pack_state<R: Real>(p: &mut Pack, set: &DiscSet<R>, i: usize) {
    // SAFETY: the caller's contract.
    unsafe {
        let [vx, vy] = set.v.get(i);
        p.u32(set.id.get(i));
        p.f64(set.x.get(i).to_f64());
        p.f64(set.y.get(i).to_f64());
        p.f64(vx.to_f64());
        p.f64(vy.to_f64());
    }
}

/// One disc of a set, packed: its state, and its start where the set carries them.
///
/// # Safety
/// No other thread writes index `i` of `set` now.
pub(super) unsafe fn pack_disc<R: Real>(p: &mut Pack, set: &DiscSet<R>, i: usize) {
    // SAFETY: the caller's contract.
    unsafe {
        pack_state(p, set, i);
        if !set.origin.is_empty() {
            let [x0, y0] = set.origin.get(i);
            p.f64(x0);
            p.f64(y0);
        }
    }
}

/// Unpack one disc into index `i` of `set`.
///
/// # Safety
/// No other thread touches index `i` of `set` now.
pub(super) unsafe fn unpack_disc<R: Real>(u: &mut Unpack, set: &DiscSet<R>, i: usize) {
    check_slot(set, i);
    let (id, x, y, vx, vy) = (u.u32(), u.f64(), u.f64(), u.f64(), u.f64());
    // SAFETY: the caller's contract. The f64 values were exact copies of `R` values.
    unsafe {
        set.id.set(i, id);
        set.x.set(i, R::from_f64(x));
        set.y.set(i, R::from_f64(y));
        set.v.set(i, [R::from_f64(vx), R::from_f64(vy)]);
        if !set.origin.is_empty() {
            set.origin.set(i, [u.f64(), u.f64()]);
        }
    }
}

/// Velocities and stamps of the supercells of edge row `row` stamped at `from` or later (the
/// discs of their bottom cells: the only ones the other side holds).
///
/// # Safety
/// Worker 0, while no other thread touches the supercells of row `row`.
pub(super) unsafe fn pack_changes<R: Real>(
    w: &World<R>,
    dst: &DiscSet<R>,
    row: usize,
    from: u32,
) -> Vec<u8> {
    let sdx = w.lay.sdx;
    let mut out = Pack::default();
    for sc in 0..sdx {
        let s = row * sdx + sc;
        let c = w.changed[s].load(Relaxed);
        if c >= from {
            out.u32(sc as u32);
            out.u32(c);
            // SAFETY: the caller's contract.
            for i in unsafe { w.sorted_range(edge_keys(w, s)) } {
                // SAFETY: the caller's contract: the edge rows are this thread's alone now.
                let [vx, vy] = unsafe { dst.v.get(i) };
                out.f64(vx.to_f64());
                out.f64(vy.to_f64());
            }
        }
    }
    out.0
}

/// Apply a neighbour's changes to edge row `row`.
///
/// # Safety
/// Worker 0, while no other thread touches the supercells of row `row`.
pub(super) unsafe fn apply_changes<R: Real>(
    w: &World<R>,
    dst: &DiscSet<R>,
    row: usize,
    msg: &[u8],
) {
    let sdx = w.lay.sdx;
    let mut u = Unpack::new(msg);
    while !u.done() {
        let s = row * sdx + u.index("supercell column", sdx);
        let c = u.u32();
        // SAFETY: the caller's contract.
        for i in unsafe { w.sorted_range(edge_keys(w, s)) } {
            let (vx, vy) = (u.f64(), u.f64());
            // SAFETY: the caller's contract: the halo rows are this thread's alone now.
            unsafe { dst.v.set(i, [R::from_f64(vx), R::from_f64(vy)]) };
        }
        w.changed[s].fetch_max(c, Relaxed);
        w.row_changed[row].fetch_max(c, Relaxed);
    }
}

/// The keys of the bottom row of cells of supercell `s`: the only cells of a supercell that a
/// unit of the supercell row below reaches (units pair border cells only). The halo holds
/// these cells alone, and the edge exchanges carry their discs alone.
pub(super) fn edge_keys<R: Real>(w: &World<R>, s: usize) -> std::ops::Range<usize> {
    let kk = w.lay.group();
    s * kk..s * kk + w.lay.kx
}

#[cfg(test)]
mod tests {
    use super::Unpack;

    #[test]
    fn indices_from_a_message_are_checked_in_every_build() {
        let msg: Vec<u8> = [3u32, 9].iter().flat_map(|v| v.to_le_bytes()).collect();
        let mut u = Unpack::new(&msg);
        assert_eq!(u.index("disc id", 4), 3);
        let past = std::panic::catch_unwind(move || u.index("disc id", 9));
        let err = past.expect_err("9 is past 9 discs");
        let text = err.downcast_ref::<String>().cloned().unwrap_or_default();
        assert!(text.contains("disc id 9, past the 9"), "{text}");
    }
}
