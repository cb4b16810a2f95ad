//! Hard-disc gases (`gas-N-ETA`): scenes that are states of true hard-disc dynamics, for the
//! exact engine ([`crate::engine::exact`]) and for measuring the time-stepped engines against
//! it. No two discs overlap and none touches a wall: a triangular lattice fitted to the box,
//! shuffled and randomly displaced within the clearance it leaves, so any packing fraction
//! below the lattice's (0.907 at best) is reached at once, where random sequential addition
//! would stall near 0.55. Velocities are Maxwell-Boltzmann at `kt` (unit mass) with zero total
//! momentum, or all of one speed.

use super::SplitMix;
use crate::physics::scene::Scene;

/// The velocity distribution of a gas scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Speeds {
    /// Each component normal with variance kT (2-D Maxwell-Boltzmann), then the mean removed
    /// and the whole rescaled so that `sum(v^2) / 2N` is kT exactly.
    Maxwell,
    /// Every disc at speed `sqrt(2 kT)` in a random direction, in opposite pairs (the last
    /// three at 120 degrees when N is odd) so that the total momentum is zero: the start from
    /// which the speed distribution relaxes to Maxwell-Boltzmann (kurtosis 1 to 2N/(N+1)).
    Equal,
}

/// Parameters of a gas scene.
#[derive(Clone, Debug, PartialEq)]
pub struct GasParams {
    /// Number of discs.
    pub n: usize,
    /// Packing fraction aimed at, `N pi r^2 / L^2`.
    pub eta: f64,
    /// Temperature in the scene's units (unit mass, velocities per step); None: `(r / 10)^2`,
    /// so that a thermal disc moves a tenth of its radius per step at any size.
    pub kt: Option<f64>,
    /// Steps.
    pub steps: u64,
    /// Seed of the random stream.
    pub seed: u64,
    /// Velocity distribution.
    pub speeds: Speeds,
}

/// Largest packing fraction a gas scene may ask for: the fitted lattice leaves too little
/// room to displace the discs beyond it.
pub const ETA_MAX: f64 = 0.85;

/// Parse `gas-N-ETA` (N as 1000, 1k, 10k, 1m ...; ETA in (0, 0.85]).
pub fn family(name: &str) -> Option<GasParams> {
    let rest = name.strip_prefix("gas-")?;
    let (size, eta) = rest.split_once('-')?;
    let n = parse_count(size)?;
    let eta: f64 = eta
        .parse()
        .ok()
        .filter(|e: &f64| *e > 0.0 && *e <= ETA_MAX)?;
    Some(GasParams {
        n,
        eta,
        kt: None,
        steps: 100,
        seed: 1,
        speeds: Speeds::Maxwell,
    })
}

/// `1000`, `1k`, `2.5k`, `1m` as a count of at least 1.
fn parse_count(s: &str) -> Option<usize> {
    let (num, mul) = match s.as_bytes().last()? {
        b'k' => (&s[..s.len() - 1], 1e3),
        b'm' => (&s[..s.len() - 1], 1e6),
        _ => (s, 1.0),
    };
    let v: f64 = num.parse().ok()?;
    let n = v * mul;
    ((1.0..=1e9).contains(&n) && n.fract() == 0.0).then_some(n as usize)
}

/// The integer radius and side of a gas of `n` discs at packing fraction `eta`: the smallest
/// radius whose rounded side hits `eta` within 0.1%, else the closest of radii up to 1000
/// (always within 1%: the side is then over 100 radii). Returns `(r, L, eta hit)`.
pub fn box_for(n: usize, eta: f64) -> (u64, u64, f64) {
    let hit = |r: u64, l: u64| n as f64 * std::f64::consts::PI * (r * r) as f64 / (l * l) as f64;
    let mut best = (1, 1, f64::INFINITY);
    for r in 1..=1000u64 {
        let l = ((n as f64 * std::f64::consts::PI / eta).sqrt() * r as f64).round() as u64;
        // The box must hold one disc at least.
        let l = l.max(2 * r + 1);
        let e = hit(r, l);
        let err = (e / eta - 1.0).abs();
        if err < best.2 {
            best = (r, l, err);
        }
        if err <= 1e-3 {
            break;
        }
    }
    (best.0, best.1, hit(best.0, best.1))
}

/// Lattice sites in the box: `cols` per row, `rows` rows, odd rows shifted by half a spacing,
/// spanning the centres' room `[r + clearance, L - r - clearance]`; `ax` and `ay` the
/// spacings. The clearance is how far each disc may move from its site without touching
/// another disc or a wall.
struct Lattice {
    cols: usize,
    rows: usize,
    ax: f64,
    ay: f64,
    lo: f64,
    l: f64,
    clearance: f64,
}

impl Lattice {
    /// The fit of at least `n` sites in an `l` box that leaves the most clearance for discs of
    /// radius `r` (None: no fit leaves any).
    fn fit(n: usize, l: f64, r: f64) -> Option<Lattice> {
        let mut best: Option<Lattice> = None;
        let room = l - 2.0 * r;
        if room <= 0.0 {
            return None;
        }
        // Columns up to the count that would make the spacing a diameter.
        let most = ((room / (2.0 * r)).floor() as usize + 2).clamp(1, n);
        for cols in 1..=most {
            let rows = n.div_ceil(cols);
            // Spacings in units of the room: a row spans cols - 1 spacings, and half a
            // spacing more for the shifted rows (when there are several rows).
            let xspan = (cols - 1) as f64 + if rows > 1 { 0.5 } else { 0.0 };
            let yspan = (rows - 1) as f64;
            let spacings = |cl: f64| {
                let w = room - 2.0 * cl;
                (w / xspan, w / yspan) // infinite where a span is empty
            };
            let gap = |cl: f64| {
                let (ax, ay) = spacings(cl);
                let mut d = f64::INFINITY;
                if cols > 1 {
                    d = d.min(ax);
                }
                if rows > 1 {
                    d = d.min((0.25 * ax * ax + ay * ay).sqrt());
                }
                // Every other row has the same shift.
                if rows > 2 {
                    d = d.min(2.0 * ay);
                }
                d - 2.0 * r
            };
            // The clearance is the largest margin cl with cl <= gap(cl) / 2 (the gap shrinks
            // as the margin grows): bisection.
            let (mut lo, mut hi) = (0.0, 0.5 * room);
            if gap(0.0) <= 0.0 {
                continue;
            }
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if mid <= 0.5 * gap(mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let (ax, ay) = spacings(lo);
            if lo > 0.0 && best.as_ref().is_none_or(|b| lo > b.clearance) {
                best = Some(Lattice {
                    cols,
                    rows,
                    ax,
                    ay,
                    lo: r + lo,
                    l,
                    clearance: lo,
                });
            }
        }
        best
    }

    fn site(&self, k: usize) -> (f64, f64) {
        let (row, col) = (k / self.cols, k % self.cols);
        let shift = if row % 2 == 1 { 0.5 } else { 0.0 };
        // A lone row or column sits in the middle.
        let x = if self.ax.is_finite() {
            self.lo + (col as f64 + shift) * self.ax
        } else {
            0.5 * self.l
        };
        let y = if self.ay.is_finite() {
            self.lo + row as f64 * self.ay
        } else {
            0.5 * self.l
        };
        (x, y)
    }
}

/// Generate the gas scene of `p`; an error says why it cannot be made.
pub fn generate(p: &GasParams) -> Result<Scene, String> {
    if p.n == 0 {
        return Err("a gas needs at least one disc".into());
    }
    if !(p.eta > 0.0 && p.eta <= ETA_MAX) {
        return Err(format!(
            "packing fraction {} is outside (0, {ETA_MAX}] (the hexagonal packing is 0.9069; \
             beyond {ETA_MAX} the lattice leaves no room to randomise)",
            p.eta
        ));
    }
    let (r, l, _) = box_for(p.n, p.eta);
    let (rf, lf) = (r as f64, l as f64);
    let kt = p.kt.unwrap_or(rf * rf / 100.0);
    if !(kt >= 0.0 && kt.is_finite()) {
        return Err(format!("--kt must be a non-negative number, not {kt}"));
    }
    let lat = Lattice::fit(p.n, lf, rf).ok_or_else(|| {
        format!(
            "no lattice of {} discs of radius {r} fits a box of side {l} with room to spare",
            p.n
        )
    })?;
    let mut rng = SplitMix(p.seed ^ 0x6761_735f_6761_735f);
    // Shuffle the sites (Fisher-Yates) and take the first n, so the empty sites are spread.
    let mut sites: Vec<u32> = (0..(lat.cols * lat.rows) as u32).collect();
    for i in (1..sites.len()).rev() {
        let j = (rng.next() % (i as u64 + 1)) as usize;
        sites.swap(i, j);
    }
    // A little inside the clearance, so that rounding can never make two discs touch.
    let reach = lat.clearance * (1.0 - 1e-6);
    let mut s = Scene::new(lf, rf, p.steps);
    for &k in &sites[..p.n] {
        let (x, y) = lat.site(k as usize);
        // Uniform in the disc of radius `reach` around the site.
        let (rho, phi) = (
            reach * rng.unit().sqrt(),
            std::f64::consts::TAU * rng.unit(),
        );
        s.push(x + rho * phi.cos(), y + rho * phi.sin(), 0.0, 0.0);
    }
    match p.speeds {
        Speeds::Maxwell => maxwell(&mut s, kt, &mut rng),
        Speeds::Equal => equal(&mut s, kt, &mut rng),
    }
    Ok(s)
}

fn maxwell(s: &mut Scene, kt: f64, rng: &mut SplitMix) {
    let n = s.n();
    for i in 0..n {
        // Box-Muller: two standard normals from two uniforms (1 - u is in (0, 1]).
        let (u, w) = (1.0 - rng.unit(), rng.unit());
        let rad = (-2.0 * u.ln()).sqrt();
        let phi = std::f64::consts::TAU * w;
        s.vx[i] = rad * phi.cos();
        s.vy[i] = rad * phi.sin();
    }
    let (mx, my) = (
        s.vx.iter().sum::<f64>() / n as f64,
        s.vy.iter().sum::<f64>() / n as f64,
    );
    s.vx.iter_mut().for_each(|v| *v -= mx);
    s.vy.iter_mut().for_each(|v| *v -= my);
    let e = s.energy();
    if e > 0.0 {
        let k = (2.0 * n as f64 * kt / e).sqrt();
        s.map_velocities(|v| v * k);
    }
}

fn equal(s: &mut Scene, kt: f64, rng: &mut SplitMix) {
    let n = s.n();
    let speed = (2.0 * kt).sqrt();
    let mut i = 0;
    // Three at 120 degrees when n is odd (one disc alone cannot move with zero momentum).
    if n % 2 == 1 && n >= 3 {
        let phi = std::f64::consts::TAU * rng.unit();
        for k in 0..3 {
            let a = phi + k as f64 * std::f64::consts::TAU / 3.0;
            s.vx[k] = speed * a.cos();
            s.vy[k] = speed * a.sin();
        }
        i = 3;
    } else if n == 1 {
        return;
    }
    while i + 1 < n {
        let phi = std::f64::consts::TAU * rng.unit();
        let (c, sn) = (speed * phi.cos(), speed * phi.sin());
        (s.vx[i], s.vy[i], s.vx[i + 1], s.vy[i + 1]) = (c, sn, -c, -sn);
        i += 2;
    }
}

/// The first pair of discs `(i, j)`, `i < j` in id order, that overlap (closer than 2r), or
/// else the first disc that crosses a wall: what makes a scene no hard-disc state. None: the scene
/// is one. O(N) with a grid of cells at least a diameter wide.
pub fn first_violation(s: &Scene) -> Option<String> {
    let grid = crate::geometry::grid::Grid::new(s.l, 2.0 * s.r, s.n());
    let bins = crate::geometry::grid::Bins::build(&grid, &s.x, &s.y);
    first_violation_binned(s, &grid, &bins)
}

/// [`first_violation`] with the discs already binned in `bins` on `grid`, whose cells are at
/// least a diameter wide.
pub fn first_violation_binned(
    s: &Scene,
    grid: &crate::geometry::grid::Grid,
    bins: &crate::geometry::grid::Bins,
) -> Option<String> {
    debug_assert!(grid.cell >= 2.0 * s.r || s.r.is_nan());
    // A hard-disc state, the case of every run, is proved one in cell order; only a scene
    // that fails is searched again in id order, for the first culprit.
    if !may_violate(s, grid, bins) {
        return None;
    }
    ordered_violation(s, grid, bins)
}

/// [`first_violation`] by the search in id order over `bins`.
fn ordered_violation(
    s: &Scene,
    grid: &crate::geometry::grid::Grid,
    bins: &crate::geometry::grid::Bins,
) -> Option<String> {
    let (r, l) = (s.r, s.l);
    let m = grid.dim;
    let mut first: Option<(usize, usize)> = None;
    let d2min = 4.0 * r * r;
    // Disc by disc in id order, so the search ends at the first disc with an overlap: a pile
    // of discs on one spot costs O(N) here, not the N^2 / 2 pairs of the whole pile.
    for i in 0..s.n() {
        let (cx, cy) = (grid.coord(s.x[i]), grid.coord(s.y[i]));
        for ny in cy.saturating_sub(1)..=(cy + 1).min(m - 1) {
            for nx in cx.saturating_sub(1)..=(cx + 1).min(m - 1) {
                for &j in bins.cell(ny * m + nx) {
                    let ju = j as usize;
                    if ju > i {
                        let (dx, dy) = (s.x[ju] - s.x[i], s.y[ju] - s.y[i]);
                        if dx * dx + dy * dy < d2min && first.is_none_or(|f| (i, ju) < f) {
                            first = Some((i, ju));
                        }
                    }
                }
            }
        }
        if first.is_some() {
            break;
        }
    }
    if let Some((i, j)) = first {
        let d = (s.x[j] - s.x[i]).hypot(s.y[j] - s.y[i]);
        return Some(format!(
            "discs {i} and {j} overlap (centres {d} apart, less than the diameter {})",
            2.0 * r
        ));
    }
    for i in 0..s.n() {
        let (x, y) = (s.x[i], s.y[i]);
        if crosses_wall(x, y, r, l) {
            return Some(format!(
                "disc {i} at ({x}, {y}) crosses a wall (a disc of radius {r} needs its centre in \
                 [{r}, {}] on both axes)",
                l - r
            ));
        }
    }
    None
}

/// Whether a disc of radius `r` at `(x, y)` is not wholly inside the box `[0, l]^2`
/// (touching a wall is inside; NaN is not).
fn crosses_wall(x: f64, y: f64, r: f64, l: f64) -> bool {
    !(x - r >= 0.0 && x + r <= l && y - r >= 0.0 && y + r <= l)
}

/// Cell rows [`may_violate`] checks at a time: their coordinates gathered stay in the cache,
/// and are many beside the one row past them it also reads.
const ROWS_A_BAND: usize = 16;

/// Whether `s` may hold two discs closer than `2r` or a disc across a wall: false only when
/// it holds none (true for any overlap or crossing, and where a cell holds more discs than
/// can fit in it apart). A band of cell rows at a time, each band's coordinates (and the
/// row above's) first gathered in cell order: 2 scattered reads a disc where the search by
/// id makes about 20 (a 10^6-disc gas, 2026-12-25, the 2-vCPU KVM guest: 0.44-0.81 s by id,
/// most of it waiting on memory; 26-44 ms in bands, and 19-21 ms with the bands on both
/// cores, which was not worth a parallel helper in this layer).
fn may_violate(
    s: &Scene,
    grid: &crate::geometry::grid::Grid,
    bins: &crate::geometry::grid::Bins,
) -> bool {
    use crate::geometry::grid::FORWARD;
    let (r, l, m) = (s.r, s.l, grid.dim);
    let d2min = 4.0 * r * r;
    // Discs of radius r with centres in a cell, none closer than 2r, are disjoint and lie in
    // a square of side cell + 2r: no more than its area over a disc's. One more than that is
    // an overlap, so a pile on one spot costs its count here, not its pairs (a bound from
    // above, rounded up and widened by one: a full cell goes on to the search, which is
    // exact).
    let fits = ((grid.cell + 2.0 * r).powi(2) / (std::f64::consts::PI * r * r)).ceil();
    let fits = if fits.is_finite() && fits < 1e6 {
        fits as usize + 1
    } else {
        usize::MAX
    };
    let band = |t: usize| {
        let rows = t * ROWS_A_BAND..((t + 1) * ROWS_A_BAND).min(m);
        // This band's rows and the one above them, which their forward cells reach.
        let (first, last) = (rows.start * m, (rows.end + 1).min(m) * m);
        let base = bins.start[first] as usize;
        let ids = &bins.order[base..bins.start[last] as usize];
        let xs: Vec<f64> = ids.iter().map(|&i| s.x[i as usize]).collect();
        let ys: Vec<f64> = ids.iter().map(|&i| s.y[i as usize]).collect();
        let span = |c: usize| bins.start[c] as usize - base..bins.start[c + 1] as usize - base;
        for row in rows {
            for col in 0..m {
                let here = span(row * m + col);
                if here.len() > fits {
                    return true;
                }
                for a in here.clone() {
                    let (x, y) = (xs[a], ys[a]);
                    if crosses_wall(x, y, r, l) {
                        return true;
                    }
                    let near = |b: usize| {
                        let (dx, dy) = (xs[b] - x, ys[b] - y);
                        dx * dx + dy * dy < d2min
                    };
                    if (a + 1..here.end).any(near) {
                        return true;
                    }
                    for &(dc, dr) in &FORWARD {
                        if let Some(c) = grid.offset(col, row, dc, dr)
                            && span(c).any(near)
                        {
                            return true;
                        }
                    }
                }
            }
        }
        false
    };
    (0..m.div_ceil(ROWS_A_BAND)).any(band)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_family_member_is_a_hard_disc_state_at_its_packing_fraction() {
        for n in [1usize, 2, 3, 7, 1000, 4000] {
            for eta in [0.05, 0.3, 0.5, 0.7, 0.85] {
                let p = GasParams {
                    n,
                    eta,
                    kt: Some(1.0),
                    steps: 1,
                    seed: 5,
                    speeds: Speeds::Maxwell,
                };
                let Ok(s) = generate(&p) else {
                    // Only a handful of discs cannot fill a box densely as a lattice.
                    assert!(n < 8, "n {n} eta {eta}");
                    continue;
                };
                assert_eq!(s.n(), n);
                assert_eq!(first_violation(&s), None, "n {n} eta {eta}");
                if n >= 1000 {
                    assert!((s.density() / eta - 1.0).abs() <= 0.01, "{}", s.density());
                }
                let (px, py): (f64, f64) = (s.vx.iter().sum(), s.vy.iter().sum());
                assert!(px.abs() < 1e-9 && py.abs() < 1e-9);
                if n > 1 {
                    let kt = s.energy() / (2.0 * n as f64);
                    assert!((kt - 1.0).abs() < 1e-12, "kT {kt}");
                }
            }
        }
    }

    #[test]
    fn equal_speeds_have_one_speed_and_no_momentum() {
        for n in [2usize, 3, 5, 1000] {
            let s = generate(&GasParams {
                n,
                eta: 0.3,
                kt: Some(2.0),
                steps: 1,
                seed: 1,
                speeds: Speeds::Equal,
            })
            .unwrap();
            for i in 0..n {
                assert!((s.vx[i].hypot(s.vy[i]) - 2.0).abs() < 1e-12);
            }
            let (px, py): (f64, f64) = (s.vx.iter().sum(), s.vy.iter().sum());
            assert!(px.abs() < 1e-9 && py.abs() < 1e-9);
        }
    }

    #[test]
    fn names_parse_and_boxes_hit_their_packing_fraction() {
        let p = family("gas-10k-0.5").unwrap();
        assert_eq!((p.n, p.eta), (10_000, 0.5));
        assert_eq!(family("gas-1m-0.05").unwrap().n, 1_000_000);
        assert_eq!(family("gas-2500-0.3").unwrap().n, 2500);
        assert!(family("gas-10k-0.9").is_none() && family("gas-0-0.5").is_none());
        assert!(family("gas-10k").is_none() && family("gass-10k-0.5").is_none());
        for n in [1000, 10_000, 100_000, 1_000_000] {
            for eta in [0.05, 0.3, 0.5, 0.85] {
                let (_, _, hit) = box_for(n, eta);
                assert!((hit / eta - 1.0).abs() <= 1e-3, "{n} {eta} {hit}");
            }
        }
    }

    #[test]
    fn the_first_violation_is_named() {
        let mut s = Scene::new(100.0, 2.0, 1);
        s.push(10.0, 10.0, 0.0, 0.0);
        s.push(50.0, 50.0, 0.0, 0.0);
        s.push(13.0, 10.0, 0.0, 0.0); // overlaps 0
        s.push(51.0, 50.0, 0.0, 0.0); // overlaps 1
        assert!(
            first_violation(&s)
                .unwrap()
                .starts_with("discs 0 and 2 overlap")
        );
        s.x[2] = 6.0; // touching each other is allowed
        assert!(first_violation(&s).unwrap().starts_with("discs 1 and 3"));
        s.x[3] = 54.0;
        s.x[0] = 1.0;
        assert!(first_violation(&s).unwrap().starts_with("disc 0 "));
        s.x[0] = 2.0; // and touching a wall
        assert_eq!(first_violation(&s), None);
    }

    /// The filter in cell order never passes a scene the search in id order faults: random
    /// scenes with a few discs nudged onto a neighbour (across cell borders and the bands'
    /// borders), piles on one spot, discs past a wall, NaN, lattices with touching discs; and
    /// it passes the gases.
    #[test]
    fn the_filter_never_passes_a_violation() {
        use crate::geometry::grid::{Bins, Grid};
        let mut rng = SplitMix(17);
        let mut faulted = 0;
        for case in 0..400 {
            // A jittered square lattice, no two discs closer than 2.02 r: a hard-disc state.
            let side = 1 + (rng.unit() * 60.0) as usize;
            let l = 2.5 * side as f64 + 1.0;
            let mut s = Scene::new(l, 1.0, 1);
            for i in 0..side * side {
                let (cx, cy) = ((i % side) as f64, (i / side) as f64);
                let x = 1.5 + 2.5 * cx + 0.48 * (rng.unit() - 0.5);
                let y = 1.5 + 2.5 * cy + 0.48 * (rng.unit() - 0.5);
                s.push(x, y, 0.0, 0.0);
            }
            let n = s.n();
            let pick = |rng: &mut SplitMix| (rng.unit() * n as f64) as usize;
            match case % 5 {
                0 | 1 => {
                    // One disc moved to just under a diameter from another, in any direction:
                    // across every kind of cell border and the bands.
                    let (i, j) = (pick(&mut rng), pick(&mut rng));
                    let a = rng.unit() * std::f64::consts::TAU;
                    s.x[j] = (s.x[i] + 1.999 * a.cos()).clamp(1.0, l - 1.0);
                    s.y[j] = (s.y[i] + 1.999 * a.sin()).clamp(1.0, l - 1.0);
                }
                2 => {
                    let k = pick(&mut rng).min(40);
                    for i in 0..k {
                        s.x[i] = l / 2.0;
                        s.y[i] = l / 2.0;
                    }
                }
                3 => s.x[pick(&mut rng)] = if case % 2 == 0 { 0.5 } else { f64::NAN },
                _ => {}
            }
            let grid = Grid::new(s.l, 2.0 * s.r, s.n());
            let bins = Bins::build(&grid, &s.x, &s.y);
            if ordered_violation(&s, &grid, &bins).is_some() {
                faulted += 1;
                assert!(may_violate(&s, &grid, &bins), "case {case}: n {n}, L {l}");
            } else {
                assert!(!may_violate(&s, &grid, &bins), "case {case}: n {n}, L {l}");
            }
        }
        assert!((200..320).contains(&faulted), "{faulted}");
        // Touching is allowed: a square lattice of spacing 2r exactly passes.
        let mut s = Scene::new(64.0, 1.0, 1);
        for i in 0..32 {
            for j in 0..32 {
                s.push(1.0 + 2.0 * i as f64, 1.0 + 2.0 * j as f64, 0.0, 0.0);
            }
        }
        assert_eq!(first_violation(&s), None);
    }
}
