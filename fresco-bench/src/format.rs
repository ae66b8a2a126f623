//! Numbers and tables as the report prints them (a leaf: every section's
//! writer uses it, it uses none of them).

/// `x` with `digits` significant digits, plain notation from 1e-4 to 1e6.
pub fn sig(x: f64, digits: usize) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    if x == 0.0 {
        return "0".into();
    }
    let mag = x.abs().log10().floor() as i32;
    if !(-4..6).contains(&mag) {
        return format!("{:.*e}", digits.saturating_sub(1), x);
    }
    let decimals = (digits as i32 - 1 - mag).max(0) as usize;
    format!("{x:.decimals$}")
}

/// A ray count: `921.6 k`, `15.94 M`.
pub fn fmt_count(n: u64) -> String {
    let x = n as f64;
    if x >= 1e9 {
        format!("{} G", sig(x * 1e-9, 4))
    } else if x >= 1e6 {
        format!("{} M", sig(x * 1e-6, 4))
    } else if x >= 1e3 {
        format!("{} k", sig(x * 1e-3, 4))
    } else {
        n.to_string()
    }
}

/// Column alignment of a Markdown table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Align {
    Left,
    Right,
}

/// A Markdown (GFM) table, columns padded to equal width, `|` in cells escaped.
pub fn md_table(headers: &[&str], align: &[Align], rows: &[Vec<String>]) -> String {
    let escape = |s: &str| s.replace('|', "\\|");
    let n = headers.len();
    let cells: Vec<Vec<String>> = std::iter::once(headers.iter().map(|h| escape(h)).collect())
        .chain(rows.iter().map(|r| {
            (0..n)
                .map(|i| r.get(i).map_or(String::new(), |c| escape(c)))
                .collect()
        }))
        .collect();
    let width: Vec<usize> = (0..n)
        .map(|i| {
            cells
                .iter()
                .map(|r| r[i].chars().count())
                .max()
                .unwrap_or(0)
                .max(3)
        })
        .collect();
    let right = |i: usize| align.get(i) == Some(&Align::Right);
    let line = |r: &[String]| {
        let mut s = String::from("|");
        for (i, c) in r.iter().enumerate() {
            let pad = width[i] - c.chars().count();
            if right(i) {
                s += &format!(" {}{} |", " ".repeat(pad), c);
            } else {
                s += &format!(" {}{} |", c, " ".repeat(pad));
            }
        }
        s + "\n"
    };
    let mut out = line(&cells[0]);
    out += "|";
    for (i, w) in width.iter().enumerate() {
        out += &if right(i) {
            format!(" {}: |", "-".repeat(w - 1))
        } else {
            format!(" {} |", "-".repeat(*w))
        };
    }
    out += "\n";
    for r in &cells[1..] {
        out += &line(r);
    }
    out
}
