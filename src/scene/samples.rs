//! Time samples: sorted `(time, value)` pairs with one `eval(t)`, the way USD
//! evaluates attributes (held before the first and after the last sample,
//! interpolated between samples). Values say how they interpolate through
//! [`Interpolate`]. Validation of the sample times lives here too, so every
//! importer gets the same rules.

/// How a value is blended between two samples (`alpha` in [0, 1]).
pub trait Interpolate: Clone {
    fn interpolate(a: &Self, b: &Self, alpha: f64) -> Self;
}

impl Interpolate for f64 {
    fn interpolate(a: &f64, b: &f64, alpha: f64) -> f64 {
        a + (b - a) * alpha
    }
}

/// Where a time falls among the samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bracket {
    /// Exactly at sample `i` (also before the first or after the last: held).
    At(usize),
    /// Strictly between samples `i` and `i + 1`, `alpha` of the way.
    Between(usize, f64),
}

/// Time-sampled values, times strictly increasing and finite.
#[derive(Clone, Debug)]
pub struct TimeSamples<T> {
    times: Vec<f64>,
    values: Vec<T>,
    constant: bool,
}

/// Why a list of samples was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum SamplesError {
    Empty,
    CountMismatch {
        times: usize,
        values: usize,
    },
    NonFiniteTime {
        index: usize,
    },
    NotIncreasing {
        index: usize,
        previous: f64,
        time: f64,
    },
}

impl std::fmt::Display for SamplesError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SamplesError::Empty => write!(f, "no samples"),
            SamplesError::CountMismatch { times, values } => {
                write!(f, "{times} times but {values} values")
            }
            SamplesError::NonFiniteTime { index } => write!(f, "time {index} is not finite"),
            SamplesError::NotIncreasing {
                index,
                previous,
                time,
            } => write!(
                f,
                "time samples not increasing: time {index} is {time} after {previous}"
            ),
        }
    }
}

impl<T: Interpolate + PartialEq> TimeSamples<T> {
    /// Validates and wraps samples. `constant` is precomputed so that static
    /// prims cost nothing per frame.
    pub fn new(times: Vec<f64>, values: Vec<T>) -> Result<Self, SamplesError> {
        if times.is_empty() {
            return Err(SamplesError::Empty);
        }
        if times.len() != values.len() {
            return Err(SamplesError::CountMismatch {
                times: times.len(),
                values: values.len(),
            });
        }
        for (i, t) in times.iter().enumerate() {
            if !t.is_finite() {
                return Err(SamplesError::NonFiniteTime { index: i });
            }
            if i > 0 && *t <= times[i - 1] {
                return Err(SamplesError::NotIncreasing {
                    index: i,
                    previous: times[i - 1],
                    time: *t,
                });
            }
        }
        let constant = values.windows(2).all(|w| w[0] == w[1]);
        Ok(TimeSamples {
            times,
            values,
            constant,
        })
    }

    pub fn constant(value: T) -> Self {
        TimeSamples {
            times: vec![0.0],
            values: vec![value],
            constant: true,
        }
    }
}

impl<T: Interpolate> TimeSamples<T> {
    /// True when every sample holds the same value: the attribute never changes.
    pub fn is_constant(&self) -> bool {
        self.constant
    }

    pub fn times(&self) -> &[f64] {
        &self.times
    }

    pub fn values(&self) -> &[T] {
        &self.values
    }

    pub fn len(&self) -> usize {
        self.times.len()
    }

    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// Where `t` falls among the samples (binary search).
    pub fn bracket(&self, t: f64) -> Bracket {
        let n = self.times.len();
        if self.constant || t <= self.times[0] {
            return Bracket::At(0);
        }
        if t >= self.times[n - 1] {
            return Bracket::At(n - 1);
        }
        // first index whose time is > t; 1 <= hi <= n - 1 here
        let hi = self.times.partition_point(|&s| s <= t);
        let lo = hi - 1;
        if self.times[lo] == t {
            return Bracket::At(lo);
        }
        let alpha = (t - self.times[lo]) / (self.times[hi] - self.times[lo]);
        Bracket::Between(lo, alpha)
    }

    /// The value at time `t`: exact at samples, interpolated between them.
    pub fn eval(&self, t: f64) -> T {
        match self.bracket(t) {
            Bracket::At(i) => self.values[i].clone(),
            Bracket::Between(i, alpha) => {
                T::interpolate(&self.values[i], &self.values[i + 1], alpha)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples() -> TimeSamples<f64> {
        TimeSamples::new(vec![1.0, 2.0, 4.0], vec![10.0, 20.0, 0.0]).unwrap()
    }

    #[test]
    fn exact_at_samples_and_held_outside() {
        let s = samples();
        assert_eq!(s.eval(1.0), 10.0);
        assert_eq!(s.eval(2.0), 20.0);
        assert_eq!(s.eval(4.0), 0.0);
        assert_eq!(s.eval(-5.0), 10.0);
        assert_eq!(s.eval(9.0), 0.0);
    }

    #[test]
    fn linear_between_samples() {
        let s = samples();
        assert_eq!(s.eval(1.5), 15.0);
        assert_eq!(s.eval(3.0), 10.0);
        assert_eq!(s.bracket(3.0), Bracket::Between(1, 0.5));
        assert_eq!(s.bracket(2.0), Bracket::At(1));
    }

    #[test]
    fn refuses_bad_times() {
        assert_eq!(
            TimeSamples::new(vec![1.0, 1.0], vec![0.0, 0.0]).unwrap_err(),
            SamplesError::NotIncreasing {
                index: 1,
                previous: 1.0,
                time: 1.0
            }
        );
        assert!(matches!(
            TimeSamples::new(vec![2.0, 1.0], vec![0.0, 0.0]),
            Err(SamplesError::NotIncreasing { .. })
        ));
        assert_eq!(
            TimeSamples::new(vec![0.0, f64::NAN], vec![0.0, 0.0]).unwrap_err(),
            SamplesError::NonFiniteTime { index: 1 }
        );
        assert_eq!(
            TimeSamples::<f64>::new(vec![], vec![]).unwrap_err(),
            SamplesError::Empty
        );
        assert!(matches!(
            TimeSamples::new(vec![0.0], vec![0.0, 1.0]),
            Err(SamplesError::CountMismatch { .. })
        ));
    }

    #[test]
    fn constant_detection() {
        assert!(TimeSamples::new(vec![0.0, 1.0], vec![3.0, 3.0])
            .unwrap()
            .is_constant());
        assert!(!samples().is_constant());
    }
}
