//! The validator: applies the rules of MODEL.md ("What a validator checks after every step") to
//! a step, given the state one step before. Tolerances are part of the definition and live here.

use crate::geometry::grid::{Bins, Grid};
use crate::physics::scene::Scene;
use std::fmt;

/// Absolute and relative tolerance of `exceeds`.
pub const TOL: f64 = 1e-4;
/// Slack on `4 r^2` for the pair and grouping tests.
pub const D2_TOL: f64 = 1e-7;

/// `|new - old| > 1e-4 && |new - old| / |old| > 1e-4`.
pub fn exceeds(new: f64, old: f64) -> bool {
    // Equal values never exceed, even infinite ones: a scene with velocities near 1e300 has an
    // energy that overflows to inf in every step, and inf - inf would read as NaN below.
    if new == old {
        return false;
    }
    let d = (new - old).abs();
    // NaN must count as a violation, so test for "not within" rather than "beyond".
    !(d <= TOL || d / old.abs() <= TOL)
}

/// The validator's definite wall collision: past a wall by more than the tolerance and moving
/// further out faster than it.
pub fn definite_wall(x: f64, y: f64, vx: f64, vy: f64, r: f64, l: f64) -> bool {
    let into = |p: f64, v: f64| (p - r <= -TOL && v < -TOL) || (p + r >= l + TOL && v > TOL);
    into(x, vx) || into(y, vy)
}

/// The validator's definite pair collision, for centres `d2` apart approaching at `dot`.
pub fn definite_pair(d2: f64, dot: f64, r: f64) -> bool {
    d2 <= 4.0 * r * r - D2_TOL && dot < -TOL
}

/// Which rule a violation broke.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rule {
    /// An id is missing or repeated.
    Ids,
    /// A disc is not where its previous position and velocity put it.
    Position,
    /// A disc overlaps a wall and moves into it.
    Wall,
    /// An overlapping pair moves closer.
    Pair,
    /// A group's energy changed.
    Energy,
    /// A group's momentum changed (groups away from walls).
    Momentum,
}

/// One broken rule.
#[derive(Clone, Debug, PartialEq)]
pub struct Violation {
    /// The step (1-based) after which it was seen.
    pub step: u64,
    /// The rule.
    pub rule: Rule,
    /// The discs involved (for a group, its first few members).
    pub ids: Vec<usize>,
    /// Numbers that show it.
    pub detail: String,
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "step {}: {:?} rule broken by disc(s) {:?}: {}",
            self.step, self.rule, self.ids, self.detail
        )
    }
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

/// Group the discs by "nearly touching" (`dist^2 <= 4r^2 + 1e-7`, connected components): the
/// group of disc `i` is `find(groups, i)`, the smallest id in it. Used by the conservation rule
/// and by `collide render`.
pub fn touching_groups(s: &Scene) -> Vec<u32> {
    let mut parent: Vec<u32> = (0..s.n() as u32).collect();
    for_each_near_pair(s, |a, b, _| join(&mut parent, a, b));
    parent
}

/// Merge the groups of `a` and `b`, the smaller id becoming the root.
fn join(parent: &mut [u32], a: usize, b: usize) {
    let (ra, rb) = (find(parent, a as u32), find(parent, b as u32));
    if ra != rb {
        parent[ra.max(rb) as usize] = ra.min(rb);
    }
}

/// Call `f(a, b, d2)` once for every pair of discs nearly touching (`d2 <= 4r^2 + 1e-7`), with
/// one grid over the state. Every test of the model on pairs (overlap, definite collision,
/// grouping) is about a subset of these pairs, so one pass serves them all.
pub fn for_each_near_pair(s: &Scene, mut f: impl FnMut(usize, usize, f64)) {
    let near = 4.0 * s.r * s.r + D2_TOL;
    let grid = Grid::new(s.l, near.sqrt(), s.n());
    let bins = Bins::build(&grid, &s.x, &s.y);
    bins.for_each_candidate(&grid, |a, b| {
        let (a, b) = (a as usize, b as usize);
        let (dx, dy) = (s.x[b] - s.x[a], s.y[b] - s.y[a]);
        let d2 = dx * dx + dy * dy;
        if d2 <= near {
            f(a, b, d2);
        }
    });
}

/// The group of disc `i` in a union-find array from [`touching_groups`].
pub fn group_of(groups: &mut [u32], i: usize) -> u32 {
    find(groups, i as u32)
}

/// Check the ids of one step given how often each id appeared (`counts[id]`).
pub fn check_ids(step: u64, counts: &[u32]) -> Vec<Violation> {
    counts
        .iter()
        .enumerate()
        .filter(|&(_, &c)| c != 1)
        .map(|(id, &c)| Violation {
            step,
            rule: Rule::Ids,
            ids: vec![id],
            detail: if c == 0 {
                "id missing".into()
            } else {
                format!("id appears {c} times")
            },
        })
        .collect()
}

/// Check the state `now` after `step` against `before` (the state after the previous step, or
/// the input for step 1). Returns every violation found, in rule order.
pub fn check_step(step: u64, before: &Scene, now: &Scene) -> Vec<Violation> {
    let n = now.n();
    let (r, l) = (now.r, now.l);
    let mut out = Vec::new();
    if before.n() != n {
        out.push(Violation {
            step,
            rule: Rule::Ids,
            ids: vec![],
            detail: format!("{} discs, expected {}", n, before.n()),
        });
        return out;
    }
    for i in 0..n {
        let (ex, ey) = (before.x[i] + before.vx[i], before.y[i] + before.vy[i]);
        if exceeds(now.x[i], ex) || exceeds(now.y[i], ey) {
            out.push(Violation {
                step,
                rule: Rule::Position,
                ids: vec![i],
                detail: format!("at ({}, {}), expected ({ex}, {ey})", now.x[i], now.y[i]),
            });
        }
    }
    for i in 0..n {
        let (x, y, vx, vy) = (now.x[i], now.y[i], now.vx[i], now.vy[i]);
        if definite_wall(x, y, vx, vy, r, l) {
            out.push(Violation {
                step,
                rule: Rule::Wall,
                ids: vec![i],
                detail: format!("at ({x}, {y}) moving ({vx}, {vy}) into a wall"),
            });
        }
    }
    // Definite pair collisions and the groups, in one pass over the nearly touching pairs.
    let mut parent: Vec<u32> = (0..n as u32).collect();
    for_each_near_pair(now, |a, b, d2| {
        join(&mut parent, a, b);
        let (dx, dy) = (now.x[b] - now.x[a], now.y[b] - now.y[a]);
        let dot = (now.vx[b] - now.vx[a]) * dx + (now.vy[b] - now.vy[a]) * dy;
        if definite_pair(d2, dot, r) {
            out.push(Violation {
                step,
                rule: Rule::Pair,
                ids: vec![a.min(b), a.max(b)],
                detail: format!("distance^2 {d2} <= 4r^2 and approach speed {dot}"),
            });
        }
    });
    // Per group: [energy now, energy before, px now, px before, py now, py before].
    let mut sums = vec![[0.0f64; 6]; n];
    let mut walled = vec![false; n];
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); n];
    for i in 0..n {
        let g = find(&mut parent, i as u32) as usize;
        let s = &mut sums[g];
        s[0] += now.vx[i] * now.vx[i] + now.vy[i] * now.vy[i];
        s[1] += before.vx[i] * before.vx[i] + before.vy[i] * before.vy[i];
        s[2] += now.vx[i];
        s[3] += before.vx[i];
        s[4] += now.vy[i];
        s[5] += before.vy[i];
        let near_wall = |p: f64| p - r <= TOL || p + r >= l - TOL;
        walled[g] |= near_wall(now.x[i]) || near_wall(now.y[i]);
        if members[g].len() < 8 {
            members[g].push(i);
        }
    }
    for g in 0..n {
        if members[g].is_empty() {
            continue;
        }
        let s = sums[g];
        if exceeds(s[0], s[1]) {
            out.push(Violation {
                step,
                rule: Rule::Energy,
                ids: members[g].clone(),
                detail: format!("group energy {} was {}", s[0], s[1]),
            });
        }
        if !walled[g] && (exceeds(s[2], s[3]) || exceeds(s[4], s[5])) {
            out.push(Violation {
                step,
                rule: Rule::Momentum,
                ids: members[g].clone(),
                detail: format!(
                    "group momentum ({}, {}) was ({}, {})",
                    s[2], s[4], s[3], s[5]
                ),
            });
        }
    }
    out
}

/// Validates a run step by step, keeping the previous state.
///
/// ```
/// use collide::physics::scene::Scene;
/// use collide::measure::validate::Validator;
/// let mut before = Scene::new(10.0, 1.0, 1);
/// before.push(5.0, 5.0, 1.0, 0.0);
/// let mut v = Validator::new(&before, 5);
/// // After one step the disc must be at x + vx: a disc that stayed put breaks the position rule.
/// let mut now = before.clone();
/// assert_eq!(v.check(1, &now), 1);
/// assert!(v.report().unwrap().contains("Position"));
/// let mut v = Validator::new(&before, 5);
/// now.x[0] = 6.0;
/// assert_eq!(v.check(1, &now), 0);
/// assert_eq!(v.report(), None);
/// ```
pub struct Validator {
    prev: Scene,
    /// Violations found so far (at most `keep`).
    pub found: Vec<Violation>,
    /// Total count of violations.
    pub total: usize,
    /// Steps checked.
    pub steps: u64,
    keep: usize,
}

impl Validator {
    /// Start from the input scene; keep at most `keep` violations for the report.
    pub fn new(initial: &Scene, keep: usize) -> Self {
        Validator {
            prev: initial.clone(),
            found: Vec::new(),
            total: 0,
            steps: 0,
            keep,
        }
    }

    /// Check the state after `step`; returns the number of violations in this step.
    pub fn check(&mut self, step: u64, now: &Scene) -> usize {
        let v = check_step(step, &self.prev, now);
        self.record(v);
        self.steps += 1;
        self.prev.clone_from(now);
        self.found.len()
    }

    /// Add violations found elsewhere (e.g. by [`check_ids`]).
    pub fn record(&mut self, v: Vec<Violation>) {
        self.total += v.len();
        let room = self.keep.saturating_sub(self.found.len());
        self.found.extend(v.into_iter().take(room));
    }

    /// A report of the first violations, or None if everything held.
    pub fn report(&self) -> Option<String> {
        if self.total == 0 {
            return None;
        }
        let mut s = format!(
            "{} violation(s) in {} step(s) checked; the first:",
            self.total, self.steps
        );
        for v in &self.found {
            s.push_str("\n  ");
            s.push_str(&v.to_string());
        }
        Some(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exceeds_needs_both_tolerances() {
        assert!(!exceeds(1.00005, 1.0));
        assert!(exceeds(1.001, 1.0));
        assert!(!exceeds(1e6 + 1.0, 1e6)); // relative 1e-6
        assert!(!exceeds(0.00005, 0.0));
        assert!(exceeds(f64::NAN, 0.0));
        assert!(exceeds(f64::NAN, f64::NAN));
        assert!(!exceeds(f64::INFINITY, f64::INFINITY));
        assert!(exceeds(f64::INFINITY, 1.0));
    }
}
