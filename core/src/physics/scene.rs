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
    pub fn max_speed(&self) -> f64 {
        self.vx
            .iter()
            .zip(&self.vy)
            .map(|(a, b)| a.hypot(*b))
            .fold(0.0, f64::max)
    }
}
