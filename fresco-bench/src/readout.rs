//! Equal-error and equal-time read-outs of error-versus-time curves, by
//! interpolation in log-log space (error curves of Monte Carlo renderers are
//! close to straight lines there: RMSE ~ t^-1/2).
//!
//! A curve is a list of `(seconds, error)` points sorted by seconds. Outside
//! the measured range nothing is extrapolated: the read-out is a bound
//! (`<= t` when even the cheapest point already reaches the target, `> t`
//! when the most expensive one does not).

use serde::Serialize;

/// A value read off a curve: exact (interpolated) or a one-sided bound.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", content = "value", rename_all = "snake_case")]
pub enum Readout {
    /// Interpolated between two measured points (or equal to one).
    Exact(f64),
    /// The true value is at most this (the target lies before the curve's first point).
    AtMost(f64),
    /// The true value is more than this (the target lies past the curve's last point).
    MoreThan(f64),
    /// The true value is at least this (a ratio whose denominator is an upper bound).
    AtLeast(f64),
    /// The curve has no usable points (empty, or non-positive values).
    Unknown,
}

impl Readout {
    pub fn value(&self) -> Option<f64> {
        match *self {
            Readout::Exact(v) => Some(v),
            _ => None,
        }
    }

    /// Formats with `fmt` for the number: `1.23`, `<= 1.23`, `> 1.23`, `>= 1.23`, `n/a`.
    pub fn display(&self, fmt: impl Fn(f64) -> String) -> String {
        match *self {
            Readout::Exact(v) => fmt(v),
            Readout::AtMost(v) => format!("<= {}", fmt(v)),
            Readout::MoreThan(v) => format!("> {}", fmt(v)),
            Readout::AtLeast(v) => format!(">= {}", fmt(v)),
            Readout::Unknown => "n/a".into(),
        }
    }

    /// The interval of positive values the read-out allows: (lower bound and
    /// whether it is strict, upper bound).
    fn bounds(&self) -> Option<(Option<(f64, bool)>, Option<f64>)> {
        match *self {
            Readout::Exact(v) => Some((Some((v, false)), Some(v))),
            Readout::AtMost(v) => Some((None, Some(v))),
            Readout::MoreThan(v) => Some((Some((v, true)), None)),
            Readout::AtLeast(v) => Some((Some((v, false)), None)),
            Readout::Unknown => None,
        }
    }
}

/// `a / b` of two positive read-outs, as tight as their bounds allow: exact
/// over exact is exact; a bound over an exact value (or an exact value over
/// a bound the other way) is a bound; two bounds that pull the same way say
/// nothing. An upper bound is reported as `<=` even where it is strict.
pub fn ratio(a: Readout, b: Readout) -> Readout {
    let (Some((a_lo, a_hi)), Some((b_lo, b_hi))) = (a.bounds(), b.bounds()) else {
        return Readout::Unknown;
    };
    // lower bound of a/b: a's lower over b's upper; upper: a's upper over b's lower
    let lo = match (a_lo, b_hi) {
        (Some((x, strict)), Some(y)) if y > 0.0 => Some((x / y, strict)),
        _ => None,
    };
    let hi = match (a_hi, b_lo) {
        (Some(x), Some((y, _))) if y > 0.0 => Some(x / y),
        _ => None,
    };
    match (lo, hi) {
        (Some((l, false)), Some(h)) if l == h => Readout::Exact(l),
        (Some((l, true)), _) => Readout::MoreThan(l),
        (Some((l, false)), _) => Readout::AtLeast(l),
        (None, Some(h)) => Readout::AtMost(h),
        (None, None) => Readout::Unknown,
    }
}

/// `y(x)` on the straight line through `(x0, y0)` and `(x1, y1)` in log-log space.
pub fn loglog_interpolate(x0: f64, y0: f64, x1: f64, y1: f64, x: f64) -> f64 {
    let (lx0, lx1, ly0, ly1) = (x0.ln(), x1.ln(), y0.ln(), y1.ln());
    if (lx1 - lx0).abs() < 1e-300 {
        return y0;
    }
    (ly0 + (x.ln() - lx0) / (lx1 - lx0) * (ly1 - ly0)).exp()
}

fn usable(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    points
        .iter()
        .copied()
        .filter(|&(t, e)| t > 0.0 && e > 0.0 && t.is_finite() && e.is_finite())
        .collect()
}

/// Seconds a curve needs to bring its error down to `target`: the first
/// crossing of `target` going down, interpolated log-log between the two
/// points around it.
pub fn time_to_reach(points: &[(f64, f64)], target: f64) -> Readout {
    let p = usable(points);
    if p.is_empty() || !(target > 0.0) {
        return Readout::Unknown;
    }
    if p[0].1 <= target {
        return if p[0].1 == target {
            Readout::Exact(p[0].0)
        } else {
            Readout::AtMost(p[0].0)
        };
    }
    for w in p.windows(2) {
        let ((t0, e0), (t1, e1)) = (w[0], w[1]);
        if e0 > target && e1 <= target {
            // error is the abscissa here: t(e) on the segment
            return Readout::Exact(loglog_interpolate(e0, t0, e1, t1, target));
        }
    }
    Readout::MoreThan(p[p.len() - 1].0)
}

/// The error a curve reaches at `seconds`, interpolated log-log between the
/// measured points around it.
pub fn error_at_time(points: &[(f64, f64)], seconds: f64) -> Readout {
    let p = usable(points);
    if p.is_empty() || !(seconds > 0.0) {
        return Readout::Unknown;
    }
    let (first, last) = (p[0], p[p.len() - 1]);
    if seconds < first.0 {
        // less time than the cheapest run: the error is at least that run's
        return Readout::MoreThan(first.1);
    }
    if seconds > last.0 {
        return Readout::AtMost(last.1);
    }
    for w in p.windows(2) {
        let ((t0, e0), (t1, e1)) = (w[0], w[1]);
        if t0 <= seconds && seconds <= t1 {
            return Readout::Exact(loglog_interpolate(t0, e0, t1, e1, seconds));
        }
    }
    Readout::Exact(first.1) // a single point at exactly `seconds`
}

#[cfg(test)]
mod tests {
    use super::*;

    /// RMSE = c t^-1/2, measured at t = 1, 2, 4, ... 64.
    fn monte_carlo(c: f64) -> Vec<(f64, f64)> {
        (0..7)
            .map(|k| {
                let t = (1u32 << k) as f64;
                (t, c / t.sqrt())
            })
            .collect()
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * b.abs().max(1.0)
    }

    #[test]
    fn equal_error_time_is_exact_on_power_laws() {
        // on a power law the log-log interpolation is exact anywhere inside
        let curve = monte_carlo(0.8);
        for target_t in [1.0, 1.5, 3.0, 10.0, 33.3, 64.0] {
            let target = 0.8 / f64::sqrt(target_t);
            match time_to_reach(&curve, target) {
                Readout::Exact(t) => assert!(close(t, target_t), "{t} vs {target_t}"),
                r => panic!("{r:?}"),
            }
        }
    }

    #[test]
    fn equal_error_speedup_of_a_faster_curve() {
        // the same errors in a quarter of the time: 4x at equal error
        let slow = monte_carlo(1.0);
        let fast: Vec<_> = slow.iter().map(|&(t, e)| (t / 4.0, e)).collect();
        let target = 1.0 / 8.0f64.sqrt(); // slow reaches it at t = 8
        let ts = time_to_reach(&slow, target).value().unwrap();
        let tf = time_to_reach(&fast, target).value().unwrap();
        assert!(close(ts, 8.0) && close(tf, 2.0), "{ts} {tf}");
        assert!(close(ts / tf, 4.0));
    }

    #[test]
    fn bounds_outside_the_measured_range() {
        let curve = monte_carlo(1.0);
        assert_eq!(time_to_reach(&curve, 2.0), Readout::AtMost(1.0));
        assert_eq!(time_to_reach(&curve, 0.01), Readout::MoreThan(64.0));
        assert_eq!(error_at_time(&curve, 0.5), Readout::MoreThan(1.0));
        assert_eq!(error_at_time(&curve, 100.0), Readout::AtMost(1.0 / 8.0));
        assert_eq!(time_to_reach(&[], 1.0), Readout::Unknown);
        assert_eq!(time_to_reach(&[(0.0, 1.0)], 1.0), Readout::Unknown);
        // a single point: a bound either way
        assert_eq!(time_to_reach(&[(3.0, 0.5)], 0.6), Readout::AtMost(3.0));
        assert_eq!(time_to_reach(&[(3.0, 0.5)], 0.4), Readout::MoreThan(3.0));
    }

    #[test]
    fn equal_time_error_interpolates_log_log() {
        let curve = monte_carlo(1.0);
        let e = error_at_time(&curve, 10.0).value().unwrap();
        assert!(close(e, 1.0 / 10.0f64.sqrt()), "{e}");
        // between two points that are not on one power law: straight line in log-log
        let two = [(1.0, 1.0), (100.0, 0.01)]; // slope -1
        let e = error_at_time(&two, 10.0).value().unwrap();
        assert!(close(e, 0.1), "{e}");
        let t = time_to_reach(&two, 0.1).value().unwrap();
        assert!(close(t, 10.0), "{t}");
    }

    #[test]
    fn first_downward_crossing_of_a_noisy_curve() {
        // noisy: goes below 0.5 at t in (2, 4), up again, then below for good
        let curve = [(1.0, 1.0), (2.0, 0.6), (4.0, 0.4), (8.0, 0.55), (16.0, 0.3)];
        let t = time_to_reach(&curve, 0.5).value().unwrap();
        assert!(t > 2.0 && t < 4.0, "{t}");
        let expected = loglog_interpolate(0.6, 2.0, 0.4, 4.0, 0.5);
        assert!(close(t, expected));
    }

    #[test]
    fn ratios_of_bounds_keep_their_direction() {
        use Readout::*;
        assert_eq!(ratio(Exact(1.0), Exact(4.0)), Exact(0.25));
        // a faster than some bound, b exact: a/b below that bound's ratio
        assert_eq!(ratio(AtMost(1.0), Exact(4.0)), AtMost(0.25));
        assert_eq!(ratio(MoreThan(8.0), Exact(4.0)), MoreThan(2.0));
        // b reached before its first point: b at most 2, so a/b at least a/2
        assert_eq!(ratio(Exact(1.0), AtMost(2.0)), AtLeast(0.5));
        assert_eq!(ratio(Exact(1.0), MoreThan(2.0)), AtMost(0.5));
        assert_eq!(ratio(MoreThan(3.0), AtMost(2.0)), MoreThan(1.5));
        assert_eq!(ratio(AtMost(3.0), MoreThan(2.0)), AtMost(1.5));
        // both bounds the same way: nothing follows
        assert_eq!(ratio(MoreThan(3.0), MoreThan(2.0)), Unknown);
        assert_eq!(ratio(AtMost(3.0), AtMost(2.0)), Unknown);
        assert_eq!(ratio(Unknown, Exact(1.0)), Unknown);
        assert_eq!(ratio(Exact(1.0), Unknown), Unknown);
    }

    #[test]
    fn display_of_bounds() {
        let f = |v: f64| format!("{v:.1}");
        assert_eq!(Readout::Exact(1.25).display(f), "1.2");
        assert_eq!(Readout::AtMost(2.0).display(f), "<= 2.0");
        assert_eq!(Readout::MoreThan(2.0).display(f), "> 2.0");
        assert_eq!(Readout::AtLeast(2.0).display(f), ">= 2.0");
        assert_eq!(Readout::Unknown.display(f), "n/a");
    }
}
