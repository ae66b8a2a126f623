//! Frame lists as pipelines write them: `12`, `1-24`, `1-24x2` (every second
//! frame), and comma-separated lists of those (`1,5,10-12`).
//!
//! A list is held as its ranges and iterated lazily, so a long range costs
//! nothing before work starts; parsing is one pass over the text, and every
//! count and step is checked arithmetic.

use std::collections::HashSet;

/// Frames one command may evaluate (listed frames plus warm-up frames):
/// beyond it a command runs for days, and the summary keeps a line per frame.
pub const MAX_FRAMES: u64 = 1_000_000;

/// Largest frame number: every integer up to 2^53 is a distinct f64 time code.
pub const MAX_FRAME_NUMBER: i64 = 1 << 53;

/// `first..=last` every `step` frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Range {
    first: i64,
    last: i64,
    step: i64,
}

impl Range {
    /// Frames in the range; `first <= last` and `step > 0`, so it fits.
    fn count(&self) -> u64 {
        (self.last.abs_diff(self.first) / self.step as u64) + 1
    }

    fn contains(&self, f: i64) -> bool {
        (self.first..=self.last).contains(&f) && (f - self.first) % self.step == 0
    }

    fn frames(self) -> impl Iterator<Item = i64> {
        (0..self.count()).map(move |k| self.first + k as i64 * self.step)
    }
}

/// A parsed frame list: frames in the order given, each once.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FrameList {
    ranges: Vec<Range>,
    /// Frames listed, counting repeats.
    listed: u64,
    /// True when no two ranges share a frame span, so iteration needs no
    /// memory of what it has given.
    disjoint: bool,
}

impl FrameList {
    /// Parses a list such as `1-24x2,30`.
    pub fn parse(spec: &str) -> Result<FrameList, String> {
        let mut ranges = Vec::new();
        for part in spec.split(',').map(str::trim) {
            if part.is_empty() {
                return Err(format!("empty item in frame list '{spec}'"));
            }
            ranges.push(parse_range(part)?);
        }
        FrameList::from_ranges(ranges, || format!("'{spec}'"))
    }

    /// Every frame of `first..=last` (a stage's range).
    pub fn span(first: i64, last: i64) -> Result<FrameList, String> {
        let range = checked_range(first, last, 1, &format!("{first}-{last}"))?;
        FrameList::from_ranges(vec![range], || format!("the stage range {first}-{last}"))
    }

    fn from_ranges(ranges: Vec<Range>, what: impl Fn() -> String) -> Result<FrameList, String> {
        let listed = ranges
            .iter()
            .try_fold(0_u64, |sum, r| sum.checked_add(r.count()))
            .filter(|&n| n <= MAX_FRAMES)
            .ok_or_else(|| {
                format!(
                    "{} holds more than {MAX_FRAMES} frames, the limit of one command",
                    what()
                )
            })?;
        let mut spans: Vec<(i64, i64)> = ranges.iter().map(|r| (r.first, r.last)).collect();
        spans.sort_unstable();
        let disjoint = spans.windows(2).all(|w| w[0].1 < w[1].0);
        Ok(FrameList {
            ranges,
            listed,
            disjoint,
        })
    }

    /// Frames listed, repeats included (an upper bound of [`FrameList::len`]).
    pub fn listed(&self) -> u64 {
        self.listed
    }

    pub fn first(&self) -> Option<i64> {
        self.ranges.first().map(|r| r.first)
    }

    pub fn contains(&self, frame: i64) -> bool {
        self.ranges.iter().any(|r| r.contains(frame))
    }

    /// The frames in order, each once.
    pub fn iter(&self) -> impl Iterator<Item = i64> + '_ {
        let mut seen = (!self.disjoint).then(HashSet::new);
        self.ranges
            .iter()
            .flat_map(|r| r.frames())
            .filter(move |&f| seen.as_mut().is_none_or(|s| s.insert(f)))
    }

    /// Frames without repeats (one pass when ranges overlap).
    pub fn len(&self) -> usize {
        if self.disjoint {
            self.listed as usize
        } else {
            self.iter().count()
        }
    }

    pub fn is_empty(&self) -> bool {
        self.ranges.is_empty()
    }
}

/// The frames a command works on: `--frames`, else the stage's whole range.
pub fn requested(spec: Option<&str>, scene: &crate::scene::Scene) -> Result<FrameList, String> {
    match spec {
        Some(spec) => FrameList::parse(spec).map_err(|e| format!("--frames: {e}")),
        None => {
            let (first, last) = scene.frame_range();
            FrameList::span(first, last).map_err(|e| {
                format!(
                    "{}: stage: endTimeCode: {e}; pass --frames",
                    scene.source.display()
                )
            })
        }
    }
}

/// Parses a frame list into its frames.
pub fn parse_frames(spec: &str) -> Result<Vec<i64>, String> {
    Ok(FrameList::parse(spec)?.iter().collect())
}

/// One item: `F`, `A-B` or `A-BxS`.
fn parse_range(part: &str) -> Result<Range, String> {
    let (range, step) = match part.split_once('x') {
        Some((r, s)) => {
            let step: i64 = s
                .trim()
                .parse()
                .map_err(|_| format!("bad step '{s}' in '{part}'"))?;
            if step <= 0 {
                return Err(format!("step must be positive in '{part}'"));
            }
            (r, step)
        }
        None => (part, 1),
    };
    let (a, b) = match split_range(range) {
        Some((a, b)) => (parse_int(a, part)?, parse_int(b, part)?),
        None => {
            let f = parse_int(range, part)?;
            (f, f)
        }
    };
    checked_range(a, b, step, part)
}

fn checked_range(first: i64, last: i64, step: i64, part: &str) -> Result<Range, String> {
    for f in [first, last] {
        if f.unsigned_abs() > MAX_FRAME_NUMBER as u64 {
            return Err(format!(
                "frame {f} in '{part}' is beyond +-2^53, where time codes stop being whole numbers"
            ));
        }
    }
    if last < first {
        return Err(format!("range '{part}' ends before it starts"));
    }
    Ok(Range { first, last, step })
}

/// `A-B` where A may be negative (`-5-3`).
fn split_range(s: &str) -> Option<(&str, &str)> {
    let start = usize::from(s.starts_with('-'));
    s[start..]
        .find('-')
        .map(|i| (&s[..start + i], &s[start + i + 1..]))
}

fn parse_int(s: &str, part: &str) -> Result<i64, String> {
    s.trim()
        .parse()
        .map_err(|_| format!("bad frame number '{s}' in '{part}'"))
}

/// Expands `####` (zero-padded to the number of hashes) or `$F4` / `$F` in an
/// output path pattern.
pub fn frame_path(pattern: &str, frame: i64) -> String {
    if let Some(start) = pattern.find('#') {
        let len = pattern[start..].chars().take_while(|&c| c == '#').count();
        return format!(
            "{}{:0width$}{}",
            &pattern[..start],
            frame,
            &pattern[start + len..],
            width = len
        );
    }
    if let Some(start) = pattern.find("$F") {
        let digits: String = pattern[start + 2..]
            .chars()
            .take_while(|c| c.is_ascii_digit())
            .collect();
        let width: usize = digits.parse().unwrap_or(0);
        let end = start + 2 + digits.len();
        return format!(
            "{}{:0width$}{}",
            &pattern[..start],
            frame,
            &pattern[end..],
            width = width
        );
    }
    pattern.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_steps_and_lists() {
        assert_eq!(parse_frames("5").unwrap(), vec![5]);
        assert_eq!(parse_frames("1-4").unwrap(), vec![1, 2, 3, 4]);
        assert_eq!(parse_frames("1-9x4").unwrap(), vec![1, 5, 9]);
        assert_eq!(parse_frames("1,3,2-4").unwrap(), vec![1, 3, 2, 4]);
        assert_eq!(parse_frames("-2-1").unwrap(), vec![-2, -1, 0, 1]);
        assert!(parse_frames("4-1").is_err());
        assert!(parse_frames("1-4x0").is_err());
        assert!(parse_frames("a").is_err());
        assert!(parse_frames("1,,2").is_err());
    }

    #[test]
    fn padding() {
        assert_eq!(frame_path("out/shot.####.exr", 7), "out/shot.0007.exr");
        assert_eq!(frame_path("out/shot.$F4.exr", 12), "out/shot.0012.exr");
        assert_eq!(frame_path("out/shot.$F.exr", 12), "out/shot.12.exr");
        assert_eq!(frame_path("still.exr", 3), "still.exr");
    }
}
