//! Uniform grid of square cells and serial binning (a stable counting sort).
//!
//! Cells are at least `reach` wide, so two discs within `reach` of each other lie in the same or
//! in neighbouring cells. Discs outside the square are binned into the nearest edge cell: clamping
//! is monotone and never separates two cells by more than it found them, so that still holds.

/// The half stencil: each unordered pair of neighbouring cells is visited once, from the cell
/// whose forward neighbour the other is. `(dcol, drow)`.
pub const FORWARD: [(isize, isize); 4] = [(1, 0), (-1, 1), (0, 1), (1, 1)];

/// Grid geometry.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    /// Cells per side.
    pub dim: usize,
    /// Side of a cell.
    pub cell: f64,
    inv: f64,
}

/// Most cells a grid may have per disc: beyond this a huge sparse box would cost memory that
/// scales with L^2 instead of N, so cells grow instead (still correct, only coarser).
const MAX_CELLS_PER_DISC: usize = 4;

impl Grid {
    /// A grid over `[0, l]` whose cells are at least `reach` wide (and at least `l / dim_cap`
    /// wide, where `dim_cap^2` is about `4 n`).
    pub fn new(l: f64, reach: f64, n: usize) -> Self {
        let cap = (((MAX_CELLS_PER_DISC * n.max(16)) as f64).sqrt().floor()).max(1.0);
        Self::capped(l, reach, cap)
    }

    /// A grid over `[0, l]` whose cells are as small as `reach` allows, whatever the number of
    /// discs (the `sized_grid` shortcut switched off), or None beyond 2^26 cells (half a GB of
    /// counts and offsets).
    pub fn uncapped(l: f64, reach: f64) -> Option<Self> {
        (Self::want(l, reach) <= (1 << 13) as f64).then(|| Self::capped(l, reach, f64::INFINITY))
    }

    /// Cells per side that `reach` allows. The margin keeps rounding in `x / cell` from putting
    /// two discs exactly `reach` apart two cells apart.
    fn want(l: f64, reach: f64) -> f64 {
        (l / (reach * (1.0 + 1e-9))).floor()
    }

    fn capped(l: f64, reach: f64, cap: f64) -> Self {
        let want = Self::want(l, reach);
        let dim = if want.is_finite() && want >= 1.0 {
            want.min(cap) as usize
        } else {
            1
        };
        let cell = l / dim as f64;
        Grid {
            dim,
            cell,
            inv: 1.0 / cell,
        }
    }

    /// Number of cells.
    pub fn cells(&self) -> usize {
        self.dim * self.dim
    }

    /// Column (or row) of a coordinate, clamped into the grid.
    #[inline]
    pub fn coord(&self, x: f64) -> usize {
        let c = x * self.inv;
        // Truncation is floor for c >= 0; negative values and NaN fail the test and clamp to 0,
        // large ones clamp to the last cell. (No call to libm's floor.) The clamp is in floats,
        // before the conversion: `c as usize` saturates and handles values past 2^63, about
        // 16 instructions a coordinate, a fifth of the move's (cachegrind).
        if c > 0.0 {
            // The last cell's index, exact as a float (a grid has at most 2 sqrt(n) or 2^13
            // cells a side, far below the bound that makes it certain).
            let last = (self.dim - 1).min(u32::MAX as usize) as f64;
            // SAFETY: `c.min(last)` is in `(0, last]` (not NaN: `c` passed `c > 0.0`), so its
            // truncation fits in a u32.
            unsafe { c.min(last).to_int_unchecked::<u32>() as usize }
        } else {
            0
        }
    }

    /// Cell index of a position.
    #[inline]
    pub fn cell_of(&self, x: f64, y: f64) -> usize {
        self.coord(y) * self.dim + self.coord(x)
    }

    /// The neighbour of cell `(col, row)` at offset `(dc, dr)`, if inside the grid.
    #[inline]
    pub fn offset(&self, col: usize, row: usize, dc: isize, dr: isize) -> Option<usize> {
        let c = col.checked_add_signed(dc)?;
        let r = row.checked_add_signed(dr)?;
        (c < self.dim && r < self.dim).then_some(r * self.dim + c)
    }
}

/// Discs sorted by cell: the discs of cell `c` are `order[start[c]..start[c + 1]]`, by id.
#[derive(Clone, Debug, Default)]
pub struct Bins {
    /// `cells + 1` offsets into `order`.
    pub start: Vec<u32>,
    /// Disc ids, by cell, by id inside a cell.
    pub order: Vec<u32>,
}

impl Bins {
    /// The discs of cell `c`.
    #[inline]
    pub fn cell(&self, c: usize) -> &[u32] {
        &self.order[self.start[c] as usize..self.start[c + 1] as usize]
    }

    /// Bin discs with a stable counting sort (serial).
    pub fn build(grid: &Grid, x: &[f64], y: &[f64]) -> Self {
        let mut b = Bins::default();
        b.rebuild(grid, x, y);
        b
    }

    /// Like [`Bins::build`], reusing the allocations.
    pub fn rebuild(&mut self, grid: &Grid, x: &[f64], y: &[f64]) {
        let cells: Vec<u32> = x
            .iter()
            .zip(y)
            .map(|(&x, &y)| grid.cell_of(x, y) as u32)
            .collect();
        self.rebuild_cells(grid.cells(), &cells);
    }

    /// Bin discs whose cells are known (`cells[i]` for disc `i`, each below `nc`): the same
    /// stable counting sort.
    pub fn rebuild_cells(&mut self, nc: usize, cells: &[u32]) {
        self.start.clear();
        self.start.resize(nc + 1, 0);
        for &c in cells {
            self.start[c as usize + 1] += 1;
        }
        for c in 0..nc {
            self.start[c + 1] += self.start[c];
        }
        let mut next = self.start.clone();
        self.order.clear();
        self.order.resize(cells.len(), 0);
        for (i, &c) in cells.iter().enumerate() {
            let slot = &mut next[c as usize];
            self.order[*slot as usize] = i as u32;
            *slot += 1;
        }
    }

    /// Call `f(a, b)` once for every unordered pair of discs in the same or neighbouring cells,
    /// `a` in the visited cell, cells in row-major order.
    pub fn for_each_candidate(&self, grid: &Grid, mut f: impl FnMut(u32, u32)) {
        for row in 0..grid.dim {
            for col in 0..grid.dim {
                let here = self.cell(row * grid.dim + col);
                for (k, &a) in here.iter().enumerate() {
                    for &b in &here[k + 1..] {
                        f(a, b);
                    }
                    for &(dc, dr) in &FORWARD {
                        if let Some(nb) = grid.offset(col, row, dc, dr) {
                            for &b in self.cell(nb) {
                                f(a, b);
                            }
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_are_wide_enough_and_clamped() {
        let g = Grid::new(100.0, 2.0, 1000);
        assert!(g.cell >= 2.0);
        assert_eq!(g.coord(-5.0), 0);
        assert_eq!(g.coord(1e9), g.dim - 1);
        assert_eq!(g.coord(f64::NAN), 0);
    }

    /// The clamp before the conversion gives what `(c as usize).min(dim - 1)` gave.
    #[test]
    fn coord_is_the_saturating_conversion_clamped() {
        let old = |g: &Grid, x: f64| {
            let c = x * g.inv;
            if c > 0.0 {
                (c as usize).min(g.dim - 1)
            } else {
                0
            }
        };
        let mut next = crate::testing::xorshift(0x9e37_79b9_7f4a_7c15);
        for (l, reach, n) in [(100.0, 2.0, 1000), (20000.0, 60.0, 100_000), (7.0, 7.0, 1)] {
            let g = Grid::new(l, reach, n);
            let edges = (0..=g.dim + 1).flat_map(|k| {
                let x = k as f64 * g.cell;
                [x, x.next_up(), x.next_down()]
            });
            let special = [0.0, -0.0, 1e-300, -1e-300, l, 2.0 * l, 1e300, -1e300];
            let special = special
                .into_iter()
                .chain([f64::INFINITY, f64::NEG_INFINITY]);
            let random =
                (0..100_000).map(|_| (next() >> 11) as f64 / (1u64 << 53) as f64 * 3.0 * l - l);
            for x in edges.chain(special).chain(random) {
                assert_eq!(g.coord(x), old(&g, x), "l {l}, x {x:e}");
            }
            assert_eq!(g.coord(f64::NAN), old(&g, f64::NAN));
        }
    }

    #[test]
    fn huge_sparse_box_stays_small() {
        let g = Grid::new(1e9, 2.0, 10);
        assert!(g.cells() <= 64, "{} cells", g.cells());
    }

    #[test]
    fn candidates_cover_every_close_pair_once() {
        let x = [0.5, 1.9, 3.9, 9.0, -3.0, -1.5];
        let y = [0.5, 0.5, 0.5, 9.0, 5.0, 5.0];
        let g = Grid::new(10.0, 2.0, x.len());
        let b = Bins::build(&g, &x, &y);
        let mut seen = Vec::new();
        b.for_each_candidate(&g, |a, c| seen.push((a.min(c), a.max(c))));
        for i in 0..x.len() {
            for j in i + 1..x.len() {
                let d2: f64 = (x[i] - x[j]).powi(2) + (y[i] - y[j]).powi(2);
                let n = seen.iter().filter(|&&p| p == (i as u32, j as u32)).count();
                if d2 <= 4.0 {
                    assert_eq!(n, 1, "pair {i} {j}");
                }
                assert!(n <= 1);
            }
        }
    }
}
