//! When the next event of a disc happens: the roots of the exact engine, each in the form
//! that keeps its precision. Times are relative to the disc's position at `now`.

/// Time from now until two discs, `d = (dx, dy)` apart (second minus first) with relative
/// velocity `dv` (second minus first), come to the distance `sigma` (the diameter): the
/// earlier root of `|d + dv t|^2 = sigma^2`, or None if they never do, or not before
/// `horizon` (from now; infinite: no bound).
///
/// Only an approaching pair (`d . dv < 0`) can collide. The root is taken in the stable
/// form `t = f0 / (-b + sqrt(b^2 - v^2 f0))` with `f0 = |d|^2 - sigma^2` and `b = d . dv`
/// (Bannerman, Strobl, Formella and Poeschel, Comp. Part. Mech. 1 (2014) 191; DynamO's
/// `magnet/intersection`): the textbook `(-b - sqrt(..)) / v^2` loses all its digits to
/// cancellation for a grazing pair. A pair that rounding has left overlapping (`f0 <= 0`)
/// and that approaches collides at once (0), so that time never runs backwards and the
/// overlap cannot grow. The root is at least `f0 / (-2 b)`, so a pair whose bound lies past
/// the horizon is dropped with a multiplication instead of a square root and a division:
/// most pairs a prediction looks at are dropped so (the disc's other events come first).
#[inline]
pub fn pair(dx: f64, dy: f64, dvx: f64, dvy: f64, sigma2: f64, horizon: f64) -> Option<f64> {
    let b = dx * dvx + dy * dvy;
    if b >= 0.0 {
        return None;
    }
    let f0 = dx * dx + dy * dy - sigma2;
    if f0 <= 0.0 {
        return Some(0.0);
    }
    // t >= f0 / (-2b) since sqrt(b^2 - v^2 f0) <= -b.
    if f0 >= -2.0 * b * horizon {
        return None;
    }
    let v2 = dvx * dvx + dvy * dvy;
    let arg = b * b - v2 * f0;
    if arg <= 0.0 {
        return None;
    }
    Some(f0 / (-b + arg.sqrt()))
}

/// Time from now until a disc at `x` with velocity `v` along one axis touches a wall of the
/// box `[0, l]` (its centre at `r` or `l - r`), or None if it does not move on that axis.
/// Clamped at 0: a disc that rounding left a hair beyond the wall and that still moves
/// into it bounces at once.
#[inline]
pub fn wall(x: f64, v: f64, r: f64, l: f64) -> Option<f64> {
    if v < 0.0 {
        Some(((r - x) / v).max(0.0))
    } else if v > 0.0 {
        Some(((l - r - x) / v).max(0.0))
    } else {
        None
    }
}

/// Time from now until a disc at `x` with velocity `v` along one axis leaves its cell
/// `c` (of width `w`, cells `0..m`) for the next one, or None if it stays (no motion, or the
/// wall comes first: the outer cells end at the box).
#[inline]
pub fn cell(x: f64, v: f64, c: usize, w: f64, m: usize) -> Option<f64> {
    if v > 0.0 && c + 1 < m {
        Some((((c + 1) as f64 * w - x) / v).max(0.0))
    } else if v < 0.0 && c > 0 {
        Some(((c as f64 * w - x) / v).max(0.0))
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn head_on_glancing_missing_receding_and_overlapping_pairs() {
        // 5 apart, closing at 2, diameter 2: contact after 1.5.
        assert_eq!(pair(5.0, 0.0, -2.0, 0.0, 4.0, f64::INFINITY), Some(1.5));
        // Impact parameter 1 (half the diameter), closing at 1: contact after 5 - sqrt(3).
        let t = pair(5.0, 1.0, -1.0, 0.0, 4.0, f64::INFINITY).unwrap();
        assert!((t - (5.0 - 3f64.sqrt())).abs() < 1e-14);
        // Impact parameter 2.5 misses; a receding pair never meets.
        assert_eq!(pair(5.0, 2.5, -1.0, 0.0, 4.0, f64::INFINITY), None);
        assert_eq!(pair(5.0, 0.0, 1.0, 0.0, 4.0, f64::INFINITY), None);
        // Overlapping by rounding and approaching: at once; receding: never.
        assert_eq!(
            pair(1.999_999_999, 0.0, -1.0, 0.0, 4.0, f64::INFINITY),
            Some(0.0)
        );
        assert_eq!(pair(1.999_999_999, 0.0, 1.0, 0.0, 4.0, f64::INFINITY), None);
    }

    /// The stable root keeps its digits for a grazing pair, where the textbook root does not.
    #[test]
    fn a_grazing_pair_keeps_its_digits() {
        let (dx, dy, v, sigma) = (1e3, 2.0 - 1e-9, -1.0, 2.0);
        let t = pair(dx, dy, v, 0.0, sigma * sigma, f64::INFINITY).unwrap();
        // Exact: dx - sqrt(sigma^2 - dy^2).
        let want = dx - (sigma * sigma - dy * dy).sqrt();
        assert!((t - want).abs() / want < 1e-9, "{t} {want}");
    }

    #[test]
    fn the_horizon_drops_only_later_collisions() {
        let t = pair(5.0, 1.0, -1.0, 0.0, 4.0, f64::INFINITY).unwrap();
        assert_eq!(pair(5.0, 1.0, -1.0, 0.0, 4.0, t * 1.000_001), Some(t));
        assert_eq!(pair(5.0, 1.0, -1.0, 0.0, 4.0, t * 0.5), None);
        assert_eq!(pair(1.9, 0.0, -1.0, 0.0, 4.0, 0.0), Some(0.0));
    }

    #[test]
    fn walls_and_cells() {
        assert_eq!(wall(5.0, -2.0, 1.0, 10.0), Some(2.0));
        assert_eq!(wall(5.0, 2.0, 1.0, 10.0), Some(2.0));
        assert_eq!(wall(0.999_999, -2.0, 1.0, 10.0), Some(0.0));
        assert_eq!(wall(5.0, 0.0, 1.0, 10.0), None);
        assert_eq!(cell(5.0, 1.0, 2, 2.0, 5), Some(1.0));
        assert_eq!(cell(5.0, -1.0, 2, 2.0, 5), Some(1.0));
        assert_eq!(cell(9.0, 1.0, 4, 2.0, 5), None);
        assert_eq!(cell(1.0, -1.0, 0, 2.0, 5), None);
    }
}
