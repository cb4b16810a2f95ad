//! The observables' sums over the sorted discs, after a step's gather or its last pass: the
//! discs' `(r - c) . v`, `v^2`, `v^4` and displacements by supercell row (the fixed units
//! whose sums have the same bits at every split, team and rank count), and the energy and
//! top speed of `--stats`. Kernels over the rows or keys a worker owns, like `binning`'s.

use super::binning::OutView;
use crate::physics::moments::{displacement2, rv_term, speed2};
use crate::physics::real::Real;
use crate::physics::sum::ExactSum;
use crate::state::layout::Layout;
use crate::state::world::{DiscSet, sorted_range};
use std::ops::Range;

/// The supercell rows whose first key lies in `keys`: the fixed units of the observables'
/// per-row sums, the same rows whatever the split of the keys (a row belongs to the piece
/// that holds its first key; a rank's strip is whole rows).
pub fn rows_of(lay: &Layout, keys: Range<usize>) -> Range<usize> {
    let per_row = lay.group() * lay.sdx;
    keys.start.div_ceil(per_row)..keys.end.div_ceil(per_row)
}

/// For the supercell rows `rows`: the discs' `(r - c) . v`, with `c` the box's centre;
/// minus it and their `sum(v^2)` (the next step's `(r - c) . v` before its resolution, since
/// its move adds `v` to every `r`: `Control::rv_next`); and for a step whose kinetic sums
/// are due, `sum(v^2)`, `sum(v^4)` (velocities times `scale`, the model step's) and the
/// squared displacements from the starts the set carries (`DiscSet::origin`). Each row's in
/// f64 in the sorted order ([`row_sums`]), the rows' added exactly: a row's sorted order is
/// the same at every split, team and rank count (the sort is stable within a key, and MPI
/// rebuilds the one-process order), while an exact sum a disc costs about 3 ns
/// (`notes/design.md`, "What `--observe` costs"). After resolution, the first sum and the walls' part
/// (`model::resolve_wall_observed`) make the step's collisional virial with the one before
/// it; a run's first step takes that one here too, before resolving.
///
/// # Safety
/// After the gather (and halo) barrier and before resolution, or after the last pass's
/// barrier: nobody writes the positions or velocities of `dst` meanwhile.
pub unsafe fn observe_rows<R: Real>(
    w: &OutView,
    lay: &Layout,
    dst: &DiscSet<R>,
    rows: Range<usize>,
    c: f64,
    kinetic: Option<f64>,
) -> (ExactSum, ExactSum, Option<[ExactSum; 3]>) {
    let per_row = lay.group() * lay.sdx;
    let [mut rv, mut next, mut v2, mut v4, mut msd] = <[ExactSum; 5]>::default();
    for row in rows {
        // SAFETY: the function's contract: `dst` is only read meanwhile.
        let discs = unsafe { sorted_range(w.start, row * per_row..(row + 1) * per_row) };
        // SAFETY: as above.
        let [r, u, q, m] = unsafe {
            if kinetic.is_some() {
                row_sums::<R, true>(dst, discs, c)
            } else {
                row_sums::<R, false>(dst, discs, c)
            }
        };
        rv.add(r);
        next.sub(r);
        next.sub(u);
        if let Some(scale) = kinetic {
            // The model step's velocities are `scale` times the sub-step's: `v^2` and `v^4`
            // scale as its square and fourth power, once a row rather than once a disc.
            let s2 = scale * scale;
            v2.add(s2 * u);
            v4.add(s2 * s2 * q);
            msd.add(m);
        }
    }
    (rv, next, kinetic.map(|_| [v2, v4, msd]))
}

/// One row's `[sum (r - c) . v, sum v^2, sum v^4, sum |r - r_0|^2]` over the sorted positions
/// `discs` (the last two only where `KINETIC`), in f64, in two lanes of alternate discs added
/// at the end: the row's order fixes the bits, and the lanes let two discs' terms be
/// computed side by side (packed instructions), where one chain of dependent adds a disc
/// bound the pass.
///
/// # Safety
/// As [`observe_rows`]: nobody writes the positions or velocities of `dst` meanwhile.
#[inline(always)]
unsafe fn row_sums<R: Real, const KINETIC: bool>(
    dst: &DiscSet<R>,
    discs: Range<usize>,
    c: f64,
) -> [f64; 4] {
    // SAFETY: the function's contract: `dst` is only read meanwhile.
    let (x, y, v) = unsafe {
        (
            dst.x.slice(discs.clone()),
            dst.y.slice(discs.clone()),
            dst.v.slice(discs.clone()),
        )
    };
    let o = if KINETIC {
        // SAFETY: as above.
        unsafe { dst.origin.slice(discs.clone()) }
    } else {
        &[]
    };
    #[cfg(all(target_arch = "x86_64", not(miri)))]
    if std::any::TypeId::of::<R>() == std::any::TypeId::of::<f64>() {
        // SAFETY: `R` is f64, so the slices are of f64 as they are typed.
        let (x, y, v) = unsafe {
            (
                &*(x as *const [R] as *const [f64]),
                &*(y as *const [R] as *const [f64]),
                &*(v as *const [[R; 2]] as *const [[f64; 2]]),
            )
        };
        return row_sums_sse2::<KINETIC>(x, y, v, o, c);
    }
    row_sums_lanes::<R, KINETIC>(x, y, v, o, c)
}

/// [`row_sums`] over the row's columns, in two scalar lanes of alternate discs.
#[inline(always)]
fn row_sums_lanes<R: Real, const KINETIC: bool>(
    x: &[R],
    y: &[R],
    v: &[[R; 2]],
    o: &[[f64; 2]],
    c: f64,
) -> [f64; 4] {
    let mut acc = [[0.0f64; 2]; 4];
    let mut add = |lane: usize, x: R, y: R, [vx, vy]: [R; 2], o: [f64; 2]| {
        let (vx, vy, x, y) = (vx.to_f64(), vy.to_f64(), x.to_f64(), y.to_f64());
        add_terms::<KINETIC>(&mut acc, lane, [x, y, vx, vy], o, c);
    };
    let at = |i: usize| if KINETIC { o[i] } else { [0.0; 2] };
    let n = x.len();
    let mut i = 0;
    while i + 2 <= n {
        add(0, x[i], y[i], v[i], at(i));
        add(1, x[i + 1], y[i + 1], v[i + 1], at(i + 1));
        i += 2;
    }
    if i < n {
        add(0, x[i], y[i], v[i], at(i));
    }
    acc.map(|[a, b]| a + b)
}

/// One disc's terms (`[x, y, vx, vy]` in f64, its start `[x0, y0]`) into `lane` of `acc`:
/// the same expressions, in the same order, for every disc and both kernels.
#[inline(always)]
fn add_terms<const KINETIC: bool>(
    acc: &mut [[f64; 2]; 4],
    lane: usize,
    [x, y, vx, vy]: [f64; 4],
    [x0, y0]: [f64; 2],
    c: f64,
) {
    let u = speed2(vx, vy);
    acc[0][lane] += rv_term(x, y, vx, vy, c);
    acc[1][lane] += u;
    if KINETIC {
        acc[2][lane] += u * u;
        acc[3][lane] += displacement2(x - x0, y - y0);
    }
}

/// [`row_sums`] of f64 discs in SSE2's two-lane registers, lane 0 the even discs and lane
/// 1 the odd ones, each term the same expression as [`rv_term`], [`speed2`] and
/// [`displacement2`] compute (a multiply, a multiply, an add: no fused step), so the sums
/// have the bits of the scalar lanes.
#[cfg(all(target_arch = "x86_64", not(miri)))]
#[inline(always)]
fn row_sums_sse2<const KINETIC: bool>(
    x: &[f64],
    y: &[f64],
    v: &[[f64; 2]],
    o: &[[f64; 2]],
    c: f64,
) -> [f64; 4] {
    use std::arch::x86_64::*;
    let n = x.len().min(y.len()).min(v.len());
    let n = if KINETIC { n.min(o.len()) } else { n };
    // SAFETY: SSE2 is in every x86_64; every load reads within the slices, below `n`.
    unsafe {
        let cc = _mm_set1_pd(c);
        let (mut a0, mut a1, mut a2, mut a3) = (
            _mm_setzero_pd(),
            _mm_setzero_pd(),
            _mm_setzero_pd(),
            _mm_setzero_pd(),
        );
        let mut i = 0;
        while i + 2 <= n {
            let xs = _mm_loadu_pd(x.as_ptr().add(i));
            let ys = _mm_loadu_pd(y.as_ptr().add(i));
            let v0 = _mm_loadu_pd(v.as_ptr().add(i).cast());
            let v1 = _mm_loadu_pd(v.as_ptr().add(i + 1).cast());
            let (vx, vy) = (_mm_unpacklo_pd(v0, v1), _mm_unpackhi_pd(v0, v1));
            let rv = _mm_add_pd(
                _mm_mul_pd(_mm_sub_pd(xs, cc), vx),
                _mm_mul_pd(_mm_sub_pd(ys, cc), vy),
            );
            a0 = _mm_add_pd(a0, rv);
            let u = _mm_add_pd(_mm_mul_pd(vx, vx), _mm_mul_pd(vy, vy));
            a1 = _mm_add_pd(a1, u);
            if KINETIC {
                a2 = _mm_add_pd(a2, _mm_mul_pd(u, u));
                let o0 = _mm_loadu_pd(o.as_ptr().add(i).cast());
                let o1 = _mm_loadu_pd(o.as_ptr().add(i + 1).cast());
                let dx = _mm_sub_pd(xs, _mm_unpacklo_pd(o0, o1));
                let dy = _mm_sub_pd(ys, _mm_unpackhi_pd(o0, o1));
                a3 = _mm_add_pd(a3, _mm_add_pd(_mm_mul_pd(dx, dx), _mm_mul_pd(dy, dy)));
            }
            i += 2;
        }
        let mut acc = [[0.0f64; 2]; 4];
        for (k, r) in [a0, a1, a2, a3].into_iter().enumerate() {
            _mm_storeu_pd(acc[k].as_mut_ptr(), r);
        }
        if i < n {
            // The odd disc out, in lane 0 as the scalar lanes take it.
            let [vx, vy] = v[i];
            let o = if KINETIC { o[i] } else { [0.0; 2] };
            add_terms::<KINETIC>(&mut acc, 0, [x[i], y[i], vx, vy], o, c);
        }
        acc.map(|[a, b]| a + b)
    }
}

/// Energy and largest speed of the discs at sorted positions of `keys` (diagnostics).
///
/// # Safety
/// After resolution: nobody writes the velocities of `dst` until the next step's move.
pub unsafe fn velocity_sums<R: Real>(
    w: &OutView,
    dst: &DiscSet<R>,
    keys: Range<usize>,
) -> (crate::physics::sum::ExactSum, f64) {
    // Each disc's v^2 added exactly: the pieces of keys follow the team's size and its
    // learned speeds, so a float sum over a piece would give other last bits at every split.
    let (mut e, mut vmax2) = (crate::physics::sum::ExactSum::default(), 0.0f64);
    // SAFETY: after resolution velocities are only read until the next step's move.
    unsafe {
        for p in sorted_range(w.start, keys) {
            let [vx, vy] = dst.v.get(p);
            let (vx, vy) = (vx.to_f64(), vy.to_f64());
            let s2 = vx * vx + vy * vy;
            e.add(s2);
            vmax2 = vmax2.max(s2);
        }
    }
    (e, vmax2.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The packed rows' sums are the scalar lanes' bit for bit, for rows of every length
    /// parity (an odd disc out goes to lane 0 in both), with and without the kinetic terms,
    /// on values of mixed signs and scales; and the f32 columns take the lanes.
    #[test]
    fn the_packed_rows_sums_have_the_bits_of_the_lanes() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for n in 0..40 {
            let scale = 10f64.powi((n % 7) as i32 - 3);
            let mut col = || (0..n).map(|_| (next() - 0.3) * scale).collect::<Vec<f64>>();
            let (x, y, vx, vy, x0, y0) = (col(), col(), col(), col(), col(), col());
            let v: Vec<[f64; 2]> = vx.iter().zip(&vy).map(|(&a, &b)| [a, b]).collect();
            let o: Vec<[f64; 2]> = x0.iter().zip(&y0).map(|(&a, &b)| [a, b]).collect();
            let c = 0.5 * scale;
            let bits = |s: [f64; 4]| s.map(f64::to_bits);
            let lanes_k = row_sums_lanes::<f64, true>(&x, &y, &v, &o, c);
            let lanes = row_sums_lanes::<f64, false>(&x, &y, &v, &[], c);
            #[cfg(all(target_arch = "x86_64", not(miri)))]
            {
                assert_eq!(
                    bits(row_sums_sse2::<true>(&x, &y, &v, &o, c)),
                    bits(lanes_k)
                );
                assert_eq!(
                    bits(row_sums_sse2::<false>(&x, &y, &v, &[], c)),
                    bits(lanes)
                );
            }
            // The lanes are the sums of the scalar terms, evens and odds apart.
            let mut want = [[0.0f64; 2]; 4];
            for i in 0..n {
                let u = speed2(vx[i], vy[i]);
                want[0][i % 2] += rv_term(x[i], y[i], vx[i], vy[i], c);
                want[1][i % 2] += u;
                want[2][i % 2] += u * u;
                want[3][i % 2] += displacement2(x[i] - x0[i], y[i] - y0[i]);
            }
            assert_eq!(bits(lanes_k), bits(want.map(|[a, b]| a + b)));
            assert_eq!(bits(lanes)[..2], bits(lanes_k)[..2]);
            let x32: Vec<f32> = x.iter().map(|&a| a as f32).collect();
            let y32: Vec<f32> = y.iter().map(|&a| a as f32).collect();
            let v32: Vec<[f32; 2]> = v.iter().map(|&[a, b]| [a as f32, b as f32]).collect();
            let s32 = row_sums_lanes::<f32, true>(&x32, &y32, &v32, &o, c);
            assert!(s32.iter().all(|s| s.is_finite()));
        }
    }
}
