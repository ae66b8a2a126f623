//! Frame lists as pipelines write them: `12`, `1-24`, `1-24x2` (every second
//! frame), and comma-separated lists of those (`1,5,10-12`).

/// Parses a frame list; frames come out in the order given, without duplicates.
pub fn parse_frames(spec: &str) -> Result<Vec<i64>, String> {
    let mut frames = Vec::new();
    for part in spec.split(',').map(str::trim) {
        if part.is_empty() {
            return Err(format!("empty item in frame list '{spec}'"));
        }
        let (range, step) = match part.split_once('x') {
            Some((r, s)) => {
                let step: i64 = s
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
        if b < a {
            return Err(format!("range '{part}' ends before it starts"));
        }
        let mut f = a;
        while f <= b {
            if !frames.contains(&f) {
                frames.push(f);
            }
            f += step;
        }
    }
    Ok(frames)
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
