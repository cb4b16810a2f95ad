//! The layout of a run's cells and supercells: the grid, the supercells' shape, the keys that
//! number cells supercell by supercell, and the reach of a pair list under a skin.

use crate::geometry::grid::Grid;
use crate::physics::real::Real;
use crate::physics::scene::Scene;
use crate::state::config::RunConfig;
use crate::state::start::Start;

/// Cells grouped into rectangular supercells of `kx x ky` cells, `sdx` of them across and `sdy`
/// down. Cells are numbered supercell by supercell (a cell's *key*), so the discs of one
/// supercell are contiguous once sorted by key: resolution then reads velocities from a
/// compact block instead of all over memory. The strategies `cell` (1 x 1), `supercell`
/// (K x K) and `rows` (the grid's width x K) are this one layout with different shapes.
#[derive(Clone, Debug)]
pub struct Layout {
    /// The detection grid.
    pub grid: Grid,
    /// Supercell width in cells.
    pub kx: usize,
    /// Supercell height in cells.
    pub ky: usize,
    /// Supercells across.
    pub sdx: usize,
    /// Supercells down (rows of supercells).
    pub sdy: usize,
    /// Resolve tiles per supercell row ([`crate::state::config::Tiles`]); tile `k` holds supercell
    /// columns `tile_start[k]..tile_start[k + 1]`, and task `row * tiles + k` is its arena.
    pub tiles: usize,
    /// See `tiles` (`tiles + 1` entries).
    pub tile_start: Vec<usize>,
    /// The Verlet skin `s` the cells were sized for (0: none; [`RunConfig::skin`]).
    pub skin: f64,
    /// Streams a unit's pairs are interleaved from ([`RunConfig::pair_streams`]).
    pub streams: usize,
    /// Key contribution of a column: `(col / kx) * kx ky + col % kx` (a table, so the hot
    /// paths need no integer division).
    col_key: Vec<u32>,
    /// Key contribution of a row: `(row / ky) * sdx kx ky + (row % ky) * kx`.
    row_key: Vec<u32>,
    /// [`crate::geometry::reach::inner_reach`] of the supercell shape.
    inner: Vec<[u32; 3]>,
    /// [`crate::geometry::reach::border_reach`] of the supercell shape.
    border: [Vec<[u32; 5]>; 4],
}

impl Layout {
    /// The layout for a scene and settings, for a run from step 1.
    pub fn new(s: &Scene, cfg: &RunConfig) -> crate::error::Result<Self> {
        Self::starting(s, cfg, &Start::default())
    }

    /// The layout for a scene and settings, for a run from `start`.
    pub fn starting(s: &Scene, cfg: &RunConfig, start: &Start) -> crate::error::Result<Self> {
        // Under a skin, a listed pair may be 2r + s apart, and must still be in touching cells.
        Self::of_box(s.l, s.r, s.n(), start.skin(cfg, s), cfg)
    }

    /// The layout of a box of side `l` holding `n` discs of radius `r`, with skin `skin`,
    /// under `cfg` (what [`Layout::starting`] takes from a scene).
    pub fn of_box(
        l: f64,
        r: f64,
        n: usize,
        skin: f64,
        cfg: &RunConfig,
    ) -> crate::error::Result<Self> {
        let reach = (cfg.cell_radii.max(2.0) * r).max(list_reach(r, l, skin));
        let grid = if cfg.shortcuts.sized_grid {
            Grid::new(l, reach, n)
        } else {
            Grid::uncapped(l, reach).ok_or_else(|| {
                crate::error::Error::Usage(format!(
                    "--no-shortcut sized-grid: a box of side {l} with cells {reach} wide needs more than 2^26 cells"
                ))
            })?
        };
        let (kx, ky) = cfg.strategy.group(cfg.supercell, cfg.group_width, grid.dim);
        let mut lay = Self::with_groups(grid, kx, ky);
        lay.skin = skin;
        lay.streams = cfg.pair_streams;
        // Only the supercell schedules resolve by rows, so only they can split them.
        if cfg.strategy.caps().by_rows {
            let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
            lay.set_tiles(
                cfg.tiles
                    .count(cfg.threads.max(1), cores, lay.sdx, cfg.rows),
            );
        }
        Ok(lay)
    }

    /// Cut each supercell row into `tiles` column tiles as even as can be (`tiles` from
    /// [`crate::state::config::Tiles::count`], which keeps every tile two supercells wide).
    fn set_tiles(&mut self, tiles: usize) {
        debug_assert!(tiles >= 1 && (tiles == 1 || 2 * tiles <= self.sdx));
        self.tiles = tiles;
        self.tile_start = (0..=tiles).map(|k| k * self.sdx / tiles).collect();
    }

    /// Resolve tasks (arenas): `sdy * tiles`.
    pub fn tasks(&self) -> usize {
        self.sdy * self.tiles
    }

    /// The supercell columns of tile `k`.
    pub fn tile_cols(&self, k: usize) -> std::ops::Range<usize> {
        self.tile_start[k]..self.tile_start[k + 1]
    }

    /// A layout of `kx x ky` supercells on `grid` (clamped to the grid).
    pub fn with_groups(grid: Grid, kx: usize, ky: usize) -> Self {
        let (kx, ky) = (kx.clamp(1, grid.dim), ky.clamp(1, grid.dim));
        let (sdx, sdy) = (grid.dim.div_ceil(kx), grid.dim.div_ceil(ky));
        let col_key = (0..grid.dim)
            .map(|c| ((c / kx) * kx * ky + c % kx) as u32)
            .collect();
        let row_key = (0..grid.dim)
            .map(|r| ((r / ky) * sdx * kx * ky + (r % ky) * kx) as u32)
            .collect();
        Layout {
            grid,
            kx,
            ky,
            sdx,
            sdy,
            tiles: 1,
            tile_start: vec![0, sdx],
            skin: 0.0,
            streams: 1,
            col_key,
            row_key,
            inner: crate::geometry::reach::inner_reach(kx, ky),
            border: crate::geometry::reach::border_reach(kx, ky),
        }
    }

    /// The border cells towards forward direction `di` with the runs of cells they touch
    /// across it ([`crate::geometry::reach::border_reach`]).
    #[inline(always)]
    pub fn border(&self, di: usize) -> &[[u32; 5]] {
        &self.border[di]
    }

    /// The keys bounding the forward candidates of a disc in local cell `lk` inside its
    /// supercell ([`crate::geometry::reach::inner_reach`]).
    #[inline(always)]
    pub fn inner_reach(&self, lk: usize) -> [u32; 3] {
        self.inner[lk]
    }

    /// Cells in one supercell.
    pub fn group(&self) -> usize {
        self.kx * self.ky
    }

    /// Number of keys (cells, padded to whole supercells).
    pub fn keys(&self) -> usize {
        self.supercells() * self.group()
    }

    /// Number of supercells.
    pub fn supercells(&self) -> usize {
        self.sdx * self.sdy
    }

    /// Key of the cell at `(col, row)`.
    #[inline]
    pub fn key(&self, col: usize, row: usize) -> usize {
        (self.row_key[row] + self.col_key[col]) as usize
    }

    /// Key of the cell holding a position.
    #[inline]
    pub fn key_of<R: Real>(&self, x: R, y: R) -> usize {
        self.key(self.grid.coord(x.to_f64()), self.grid.coord(y.to_f64()))
    }
}

/// How far apart two discs may be, where they were binned, to be listed under a skin `s`
/// (0 without one): `2r + s`, widened by far more than the rounding of the distances and
/// displacements that are compared with it, so that no pair that overlaps before the next
/// binning can be missing (a disc that moved at most `s / 2`, two of them at most `s`).
pub fn list_reach(r: f64, l: f64, skin: f64) -> f64 {
    if skin == 0.0 {
        return 0.0;
    }
    let d = 2.0 * r + skin;
    d * (1.0 + 1e-9) + 64.0 * f64::EPSILON * (l.abs() + d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_group_supercells() {
        let s = Scene::new(100.0, 1.0, 0);
        let cfg = RunConfig {
            supercell: 3,
            group_width: Some(3),
            ..RunConfig::default()
        };
        let lay = Layout::new(&s, &cfg).unwrap();
        let mut seen = vec![false; lay.keys()];
        for row in 0..lay.grid.dim {
            for col in 0..lay.grid.dim {
                let k = lay.key(col, row);
                assert!(!seen[k]);
                seen[k] = true;
                let sc = (row / 3) * lay.sdx + col / 3;
                assert_eq!(k / 9, sc);
            }
        }
    }

    #[test]
    fn row_groups_span_the_grid() {
        let grid = Grid::new(100.0, 2.0, 1000);
        let lay = Layout::with_groups(grid.clone(), grid.dim, 2);
        assert_eq!((lay.sdx, lay.sdy), (1, grid.dim.div_ceil(2)));
        let mut seen = vec![false; lay.keys()];
        for row in 0..grid.dim {
            for col in 0..grid.dim {
                let k = lay.key(col, row);
                assert!(!seen[k]);
                seen[k] = true;
                assert_eq!(k / lay.group(), row / 2);
            }
        }
    }
}
