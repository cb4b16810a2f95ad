//! The scene: box, radius, step count and the discs, stored as structure-of-arrays.
//!
//! The id of a disc is its index in the arrays, so the arrays are always in id order outside an
//! engine; engines may keep private copies in another order but hand back id order.

/// A square box `[0, l] x [0, l]` with `n` discs of radius `r`, run for `steps` steps.
///
/// ```
/// use collide::physics::scene::Scene;
/// let mut s = Scene::new(100.0, 2.0, 50); // box side 100, radius 2, 50 steps
/// s.push(10.0, 10.0, 1.5, 0.0); // disc 0 at (10, 10) moving right
/// s.push(50.0, 50.0, 0.0, -1.0); // disc 1
/// assert_eq!(s.n(), 2);
/// assert!((s.density() - 2.0 * std::f64::consts::PI * 4.0 / 10_000.0).abs() < 1e-12);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// Side of the square.
    pub l: f64,
    /// Radius of every disc.
    pub r: f64,
    /// Number of steps to run.
    pub steps: u64,
    /// Positions and velocities, by id.
    pub x: Vec<f64>,
    /// See `x`.
    pub y: Vec<f64>,
    /// See `x`.
    pub vx: Vec<f64>,
    /// See `x`.
    pub vy: Vec<f64>,
}

/// A scene's size and box without its discs: what a summary of a run says of it (the
/// distributed engine's ranks hold only some of the discs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// Number of discs.
    pub n: usize,
    /// Side of the square.
    pub l: f64,
    /// Radius of every disc.
    pub r: f64,
}

impl Frame {
    /// The frame of `s`.
    pub fn of(s: &Scene) -> Self {
        Frame {
            n: s.n(),
            l: s.l,
            r: s.r,
        }
    }

    /// Area fraction `N pi r^2 / L^2`.
    pub fn density(&self) -> f64 {
        self.n as f64 * std::f64::consts::PI * self.r * self.r / (self.l * self.l)
    }
}

impl Scene {
    /// An empty scene.
    pub fn new(l: f64, r: f64, steps: u64) -> Self {
        Scene {
            l,
            r,
            steps,
            x: Vec::new(),
            y: Vec::new(),
            vx: Vec::new(),
            vy: Vec::new(),
        }
    }

    /// Number of discs.
    pub fn n(&self) -> usize {
        self.x.len()
    }

    /// Append a disc; its id is the current count.
    pub fn push(&mut self, x: f64, y: f64, vx: f64, vy: f64) {
        self.x.push(x);
        self.y.push(y);
        self.vx.push(vx);
        self.vy.push(vy);
    }

    /// Area fraction `N pi r^2 / L^2`.
    pub fn density(&self) -> f64 {
        Frame::of(self).density()
    }

    /// Apply `f` to every velocity component.
    pub fn map_velocities(&mut self, f: impl Fn(f64) -> f64) {
        self.vx
            .iter_mut()
            .chain(self.vy.iter_mut())
            .for_each(|v| *v = f(*v));
    }

    /// Sum of `vx^2 + vy^2` over all discs (the model's energy, up to a constant).
    pub fn energy(&self) -> f64 {
        self.vx
            .iter()
            .zip(&self.vy)
            .map(|(a, b)| a * a + b * b)
            .sum()
    }

    /// The largest speed `|v|` of any disc (0 for no discs).
    ///
    /// The same bits as the largest `hypot` over the discs, at a fraction of its cost (a
    /// call to libm's `hypot` a disc was 15 ms of a 10^6-disc run's serial start): the
    /// largest `vx^2 + vy^2` in four lanes, then `hypot` only for the discs whose square is
    /// within rounding of it; `hypot` over every disc where a square is NaN, overflows or
    /// underflows.
    pub fn max_speed(&self) -> f64 {
        let exact = |ids: &mut dyn Iterator<Item = usize>| {
            ids.map(|i| self.vx[i].hypot(self.vy[i]))
                .fold(0.0, f64::max)
        };
        let (top, nan) = max_square(&self.vx, &self.vy);
        // Squares in the normal range: sqrt(vx^2 + vy^2) is within 2 ulps of hypot, so the
        // disc of the largest hypot has a square within 1e-12 of `top`.
        if nan || !(top > 1e-290 && top < 1e290) {
            return exact(&mut (0..self.n()));
        }
        let near = top * (1.0 - 1e-12);
        exact(&mut (0..self.n()).filter(|&i| {
            let (a, b) = (self.vx[i], self.vy[i]);
            a * a + b * b >= near
        }))
    }
}

/// The largest `a^2 + b^2` over pairs of `a` and `b` (0 for none), and whether any is NaN.
fn max_square(a: &[f64], b: &[f64]) -> (f64, bool) {
    max_lanes(a.len().min(b.len()), |i| a[i] * a[i] + b[i] * b[i])
}

/// The largest `|x|` of `v` and `floor`, NaN ignored as `f64::max` ignores it.
pub fn max_abs(v: &[f64], floor: f64) -> f64 {
    max_lanes(v.len(), |i| v[i].abs()).0.max(floor)
}

/// The largest `f(i)` for `i` in `0..n`, NaN ignored (0 for none, or none but NaN), and
/// whether any is NaN: in four lanes, which the compiler turns into packed maxima where a
/// fold over `f64::max` goes one value at a time.
#[inline(always)]
fn max_lanes(n: usize, f: impl Fn(usize) -> f64) -> (f64, bool) {
    let (mut m, mut nan) = ([0.0f64; 4], false);
    let mut take = |lane: usize, i: usize| {
        let q = f(i);
        nan |= q.is_nan();
        m[lane] = if q > m[lane] { q } else { m[lane] };
    };
    let whole = n - n % 4;
    for i in (0..whole).step_by(4) {
        for lane in 0..4 {
            take(lane, i + lane);
        }
    }
    for i in whole..n {
        take(0, i);
    }
    (m.into_iter().fold(0.0, f64::max), nan)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `max_speed` and `max_abs` give the bits of the plain folds over `hypot` and `abs`:
    /// random speeds over many scales, near-ties, speeds whose squares overflow or
    /// underflow, NaN and infinities, and every length modulo the four lanes.
    #[test]
    fn the_maxima_are_the_folds_bits() {
        let mut rng = crate::physics::scenegen::SplitMix(9);
        for case in 0..300usize {
            let n = case % 37;
            let mut s = Scene::new(10.0, 1.0, 1);
            let scale = 10f64.powi((case % 13) as i32 * 50 - 300);
            for _ in 0..n {
                let (a, b) = (rng.unit() - 0.5, rng.unit() - 0.5);
                s.push(1.0, 1.0, a * scale, b * scale);
            }
            if n > 2 {
                match case % 7 {
                    0 => (s.vx[1], s.vy[1]) = (s.vy[0], s.vx[0]),
                    1 => s.vy[n - 1] = f64::NAN,
                    2 => (s.vx[0], s.vy[0]) = (f64::NAN, f64::INFINITY),
                    3 => s.vx[1] = f64::NEG_INFINITY,
                    4 => (s.vx[0], s.vy[0]) = (1e300, 1e-300),
                    _ => {}
                }
            }
            let fold =
                s.vx.iter()
                    .zip(&s.vy)
                    .map(|(a, b)| a.hypot(*b))
                    .fold(0.0, f64::max);
            assert_eq!(s.max_speed().to_bits(), fold.to_bits(), "case {case}");
            let abs = s.vx.iter().map(|v| v.abs()).fold(3.0, f64::max);
            assert_eq!(max_abs(&s.vx, 3.0).to_bits(), abs.to_bits(), "case {case}");
        }
    }
}
