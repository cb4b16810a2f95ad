//! The reach tables of a supercell shape: for a disc in each cell, which cells' discs its
//! forward candidates lie in, inside the supercell and across each border. Made once per
//! layout ([`crate::state::layout::Layout`] keeps them), walked by detection (`crate::kernels::detect`); in
//! a module of their own beneath both, so that neither imports the other for them.

use crate::geometry::grid::FORWARD;

/// All eight neighbour offsets.
pub const AROUND: [(isize, isize); 8] = [
    (-1, -1),
    (0, -1),
    (1, -1),
    (-1, 0),
    (1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

/// For each local key `lr kx + lc` of a `kx x ky` supercell, the keys `[e, lo, hi]` (relative
/// to the supercell's first) whose `start` bound the forward candidates inside the supercell
/// of a disc in that cell: the discs after it up to the start of key `e` (the rest of its cell
/// and the cell to its right), and the discs from the start of key `lo` to the start of key
/// `hi` (the up to three cells of the row above; `lo = hi` in the top row). Keys run row by
/// row inside a supercell, so both are contiguous runs of sorted positions.
pub fn inner_reach(kx: usize, ky: usize) -> Vec<[u32; 3]> {
    (0..kx * ky)
        .map(|lk| {
            let (lc, lr) = (lk % kx, lk / kx);
            let last = (lc + 1).min(kx - 1) + 1;
            let right_end = lr * kx + last;
            if lr + 1 < ky {
                let above = (lr + 1) * kx;
                [right_end, above + lc.saturating_sub(1), above + last].map(|k| k as u32)
            } else {
                [right_end as u32, 0, 0]
            }
        })
        .collect()
}

/// For each forward direction of [`FORWARD`], the pairs of cells `[here, there]` across the
/// border of a `kx x ky` supercell and its neighbour that way (local keys `lr kx + lc`, `here`
/// in the supercell and `there` in the neighbour), in the order detection walks them: by the
/// border cell, then by the offset in `AROUND` order.
pub fn border_pairs(kx: usize, ky: usize) -> [Vec<[u32; 2]>; 4] {
    let (kxi, kyi) = (kx as isize, ky as isize);
    // Only the cells on the border facing the neighbour can reach into it.
    let edge = |d: isize, k: isize| match d {
        1 => k - 1..k,
        -1 => 0..1,
        _ => 0..k,
    };
    let side = |v: isize, k: isize| {
        if v < 0 {
            -1
        } else if v >= k {
            1
        } else {
            0
        }
    };
    FORWARD.map(|(dc, dr)| {
        let mut cells = Vec::new();
        for lr in edge(dr, kyi) {
            for lc in edge(dc, kxi) {
                for &(oc, or) in &AROUND {
                    let (nc, nr) = (lc + oc, lr + or);
                    if (side(nc, kxi), side(nr, kyi)) == (dc, dr) {
                        let there = (nr - dr * kyi) * kxi + (nc - dc * kxi);
                        cells.push([(lr * kxi + lc) as u32, there as u32]);
                    }
                }
            }
        }
        cells
    })
}

/// [`border_pairs`] grouped for detection: for each forward direction, entries `[here, lo1,
/// hi1, lo2, hi2]`, a border cell and up to two runs of consecutive cells across the border
/// (local keys `lo..hi` of the neighbour; an empty second run is `0..0`), covering every
/// pair of [`border_pairs`] once. A border cell gets one entry if its cells across the border
/// make at most two runs (the three cells above a top-row cell are one), else more.
pub fn border_reach(kx: usize, ky: usize) -> [Vec<[u32; 5]>; 4] {
    border_pairs(kx, ky).map(|pairs| {
        let mut out = Vec::new();
        let mut i = 0;
        while i < pairs.len() {
            let h = pairs[i][0];
            let mut runs: Vec<[u32; 2]> = Vec::new();
            while i < pairs.len() && pairs[i][0] == h {
                let t = pairs[i][1];
                match runs.last_mut() {
                    Some(run) if run[1] == t => run[1] = t + 1,
                    _ => runs.push([t, t + 1]),
                }
                i += 1;
            }
            for two in runs.chunks(2) {
                let [lo2, hi2] = two.get(1).copied().unwrap_or([0, 0]);
                out.push([h, two[0][0], two[0][1], lo2, hi2]);
            }
        }
        out
    })
}

#[cfg(test)]
mod tests {
    use super::{border_pairs, border_reach};

    #[test]
    fn border_reach_covers_each_border_pair_once_in_runs() {
        for kx in 1..7 {
            for ky in 1..7 {
                for (pairs, reach) in border_pairs(kx, ky).iter().zip(border_reach(kx, ky)) {
                    let mut covered = Vec::new();
                    for &[h, lo1, hi1, lo2, hi2] in &reach {
                        assert!(
                            lo1 < hi1 && lo2 <= hi2,
                            "{kx}x{ky}: {lo1}..{hi1}, {lo2}..{hi2}"
                        );
                        covered.extend((lo1..hi1).chain(lo2..hi2).map(|t| [h, t]));
                    }
                    let mut want = pairs.clone();
                    want.sort_unstable();
                    covered.sort_unstable();
                    assert_eq!(covered, want, "{kx}x{ky}");
                }
            }
        }
        // The three cells above a top-row cell are one run; the +x neighbour's column is
        // three runs a row apart, so a right-column cell needs two entries.
        let [px, _, py, _] = border_reach(3, 3);
        assert_eq!(py[1], [7, 0, 3, 0, 0]);
        assert_eq!(&px[1..3], &[[5, 0, 1, 3, 4], [5, 6, 7, 0, 0]]);
    }
}
