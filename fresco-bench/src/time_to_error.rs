//! Seconds per frame to reach fixed error thresholds, fresco against
//! Mitsuba 3, on each shot's Mitsuba comparison (same variant of the shot,
//! same reference, same unmasked pixels for both renderers).
//!
//! For every threshold of [`THRESHOLDS`] and every fresco curve (one per
//! mode), [`readout::time_to_reach`] reads the seconds off the curve and off
//! Mitsuba's `multijitter` curve, and their ratio is fresco's seconds over
//! Mitsuba's (the project's target is [`TARGET_RATIO`]). A threshold met
//! before a curve's cheapest point or not met by its dearest one gives a
//! bound, never an extrapolated value, and the ratio keeps that bound's
//! direction ([`readout::ratio`]).

use serde::Serialize;

use super::format::{md_table, sig, Align};
use super::readout::{ratio, time_to_reach, Readout};
use super::record::{curves, BenchRun, Budget, METRICS};

/// fresco's seconds over Mitsuba's at equal error that the project aims for.
pub const TARGET_RATIO: f64 = 0.5;

/// The Mitsuba curves the comparison reads, best first: the LLVM variant
/// (Mitsuba's fast CPU path), else the scalar one; `multijitter` either way.
pub const MITSUBA_CURVES: [&str; 2] = [
    "mitsuba llvm_ad_rgb multijitter",
    "mitsuba scalar_rgb multijitter",
];

/// An error metric of the read-outs ([`METRICS`]) and the two thresholds
/// it is read at. Linear and display RMSE at 0.02 and 0.01; relative MSE, a
/// squared error, at 2e-3 and 5e-4 (the same factor 4 in squared error as
/// RMSE's factor 2).
pub struct Threshold {
    pub metric: &'static str,
    pub of: fn(&BenchRun) -> f64,
    /// The metric is a squared error (it scales as 1 / spp, not its root).
    pub squared: bool,
    pub values: [f64; 2],
}

pub const THRESHOLDS: [Threshold; 3] = [
    Threshold {
        metric: METRICS[0].0,
        of: METRICS[0].1,
        squared: false,
        values: [0.02, 0.01],
    },
    Threshold {
        metric: METRICS[1].0,
        of: METRICS[1].1,
        squared: false,
        values: [0.02, 0.01],
    },
    Threshold {
        metric: METRICS[2].0,
        of: METRICS[2].1,
        squared: true,
        values: [2e-3, 5e-4],
    },
];

/// One fresco curve against Mitsuba at one threshold.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TimeToErrorRow {
    /// The bench shot (`helico`).
    pub shot: String,
    /// The runs compared (`helico_mitsuba`).
    pub compared_as: String,
    pub frame: i64,
    /// `RMSE`, `display RMSE` or `relMSE`.
    pub metric: String,
    pub threshold: f64,
    /// fresco's mode (`mis`, `adaptive`, `cached`).
    pub curve: String,
    /// fresco's seconds per frame to reach `threshold`.
    pub seconds: Readout,
    /// The Mitsuba curve read (`None`: no Mitsuba run on this shot).
    pub mitsuba_curve: Option<String>,
    pub mitsuba_seconds: Readout,
    /// `seconds / mitsuba_seconds`.
    pub ratio: Readout,
    /// The reference's own error in `metric`, estimated from the dearest
    /// `mis` run (see [`reference_noise`]): thresholds below it cannot be
    /// reached by either renderer.
    pub reference_noise: Option<f64>,
}

/// The reference's own error in a metric, from a `mis` run of `n` spp
/// whose measured error is `e` against a reference of `n_ref` spp: with
/// both unbiased and errors ~ spp^-1/2, the measured squared error is
/// c (1/n + 1/n_ref), and the reference's own is c / n_ref. `squared`:
/// the metric is already a squared error (relMSE).
pub fn reference_noise(e: f64, n: u32, n_ref: u32, squared: bool) -> f64 {
    let (n, n_ref) = (n as f64, n_ref as f64);
    let share = (1.0 / n_ref) / (1.0 / n + 1.0 / n_ref);
    if squared {
        e * share
    } else {
        e * share.sqrt()
    }
}

/// The runs of comparison `compared_as` at `frame`.
fn runs_of<'r>(runs: &'r [BenchRun], compared_as: &str, frame: i64) -> Vec<&'r BenchRun> {
    runs.iter()
        .filter(|r| r.shot == compared_as && r.frame == frame)
        .collect()
}

/// The rows of one comparison: the runs of `compared_as` at `frame`.
pub fn rows(
    runs: &[BenchRun],
    shot: &str,
    compared_as: &str,
    frame: i64,
    reference_spp: u32,
) -> Vec<TimeToErrorRow> {
    let runs = runs_of(runs, compared_as, frame);
    let fresco: Vec<&BenchRun> = runs
        .iter()
        .copied()
        .filter(|r| r.renderer == "fresco")
        .collect();
    let dearest_mis = fresco
        .iter()
        .copied()
        .filter(|r| r.mode == "mis")
        .filter_map(|r| match r.budget {
            Budget::Spp(n) => Some((n, r)),
            _ => None,
        })
        .max_by_key(|(n, _)| *n);
    let mut out = Vec::new();
    for t in &THRESHOLDS {
        let mitsuba = curves(&runs, t.of)
            .into_iter()
            .filter(|c| MITSUBA_CURVES.contains(&c.label.as_str()))
            .min_by_key(|c| MITSUBA_CURVES.iter().position(|m| *m == c.label));
        let noise =
            dearest_mis.map(|(n, r)| reference_noise((t.of)(r), n, reference_spp, t.squared));
        for &threshold in &t.values {
            let mitsuba_seconds = mitsuba
                .as_ref()
                .map_or(Readout::Unknown, |c| time_to_reach(&c.points, threshold));
            for c in curves(&fresco, t.of) {
                let seconds = time_to_reach(&c.points, threshold);
                out.push(TimeToErrorRow {
                    shot: shot.to_string(),
                    compared_as: compared_as.to_string(),
                    frame,
                    metric: t.metric.to_string(),
                    threshold,
                    curve: c.label.clone(),
                    seconds,
                    mitsuba_curve: mitsuba.as_ref().map(|m| m.label.clone()),
                    mitsuba_seconds,
                    ratio: ratio(seconds, mitsuba_seconds),
                    reference_noise: noise,
                });
            }
        }
    }
    out
}

/// `mis` against Mitsuba's curve ([`MITSUBA_CURVES`]) at one spp both ran,
/// on one comparison.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EqualSppRow {
    pub shot: String,
    pub frame: i64,
    pub spp: u32,
    pub mis_seconds: f64,
    pub mitsuba_curve: String,
    pub mitsuba_seconds: f64,
    /// `mis_seconds / mitsuba_seconds`.
    pub ratio: f64,
}

/// The runs of `compared_as` at `frame` where `mis` and Mitsuba ran the
/// same spp, cheapest first (none without a Mitsuba curve).
pub fn equal_spp_rows(
    runs: &[BenchRun],
    shot: &str,
    compared_as: &str,
    frame: i64,
) -> Vec<EqualSppRow> {
    let runs = runs_of(runs, compared_as, frame);
    let spp = |r: &BenchRun| match r.budget {
        Budget::Spp(n) => Some(n),
        _ => None,
    };
    let is_mitsuba = |r: &BenchRun, label: &str| r.renderer != "fresco" && r.curve() == label;
    let Some(label) = MITSUBA_CURVES
        .iter()
        .find(|l| runs.iter().any(|r| is_mitsuba(r, l)))
    else {
        return Vec::new();
    };
    let mut out: Vec<EqualSppRow> = runs
        .iter()
        .filter(|r| r.renderer == "fresco" && r.mode == "mis")
        .filter_map(|m| {
            let n = spp(m)?;
            let j = runs
                .iter()
                .find(|r| is_mitsuba(r, label) && spp(r) == Some(n))?;
            Some(EqualSppRow {
                shot: shot.to_string(),
                frame,
                spp: n,
                mis_seconds: m.seconds,
                mitsuba_curve: label.to_string(),
                mitsuba_seconds: j.seconds,
                ratio: m.seconds / j.seconds,
            })
        })
        .collect();
    out.sort_by_key(|r| r.spp);
    out
}

/// The report's table of [`equal_spp_rows`]: one line per shot and spp.
pub fn equal_spp_markdown(rows: &[EqualSppRow]) -> String {
    use Align::{Left as L, Right as R};
    let table: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            vec![
                format!("{} frame {}", r.shot, r.frame),
                r.spp.to_string(),
                seconds(r.mis_seconds),
                seconds(r.mitsuba_seconds),
                times(r.ratio),
            ]
        })
        .collect();
    md_table(
        &["shot", "spp", "mis s", "Mitsuba s", "mis / Mitsuba"],
        &[L, R, R, R, R],
        &table,
    )
}

fn seconds(x: f64) -> String {
    sig(x, 3)
}

fn times(x: f64) -> String {
    format!("{}x", sig(x, 3))
}

/// The report's tables: per metric, one line per shot and threshold with
/// Mitsuba's seconds and each fresco curve's seconds and ratio.
pub fn markdown(rows: &[TimeToErrorRow]) -> String {
    use Align::{Left as L, Right as R};
    let mut md = String::new();
    for t in &THRESHOLDS {
        let of_metric: Vec<&TimeToErrorRow> =
            rows.iter().filter(|r| r.metric == t.metric).collect();
        if of_metric.is_empty() {
            continue;
        }
        let mut curves: Vec<String> = Vec::new();
        let mut lines: Vec<(String, i64, u64)> = Vec::new();
        for r in &of_metric {
            if !curves.contains(&r.curve) {
                curves.push(r.curve.clone());
            }
            let line = (r.shot.clone(), r.frame, r.threshold.to_bits());
            if !lines.contains(&line) {
                lines.push(line);
            }
        }
        let mut header = vec![
            "shot".to_string(),
            format!("{} threshold", t.metric),
            "reference's own (est.)".to_string(),
            "Mitsuba s".to_string(),
        ];
        for c in &curves {
            header.push(format!("{c} s"));
            header.push(format!("{c} / Mitsuba"));
        }
        let mut table = Vec::new();
        for (shot, frame, bits) in &lines {
            let of_line: Vec<&&TimeToErrorRow> = of_metric
                .iter()
                .filter(|r| &r.shot == shot && r.frame == *frame && r.threshold.to_bits() == *bits)
                .collect();
            let first = of_line[0];
            let mut cells = vec![
                if first.frame == 1 {
                    shot.clone()
                } else {
                    format!("{shot} frame {frame}")
                },
                format!("{}", first.threshold),
                match first.reference_noise {
                    // neither renderer can get below the reference's own error
                    Some(v) if v >= first.threshold => {
                        format!("{} (above the threshold)", sig(v, 3))
                    }
                    Some(v) => sig(v, 3),
                    None => "-".into(),
                },
                first.mitsuba_seconds.display(seconds),
            ];
            for c in &curves {
                match of_line.iter().find(|r| &r.curve == c) {
                    Some(r) => {
                        cells.push(r.seconds.display(seconds));
                        cells.push(r.ratio.display(times));
                    }
                    None => cells.extend(["-".to_string(), "-".to_string()]),
                }
            }
            table.push(cells);
        }
        let header_refs: Vec<&str> = header.iter().map(String::as_str).collect();
        let mut align = vec![L, R, R, R];
        align.extend(std::iter::repeat_n(R, 2 * curves.len()));
        md += &format!("### {}\n\n", t.metric);
        md += &md_table(&header_refs, &align, &table);
        md += "\n";
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use fresco::metrics::ImageError;

    fn run(renderer: &str, curve: &str, spp: u32, seconds: f64, rmse: f64) -> BenchRun {
        let (mode, variant, sampler) = match renderer {
            "mitsuba" => {
                let mut parts = curve.split(' ');
                (
                    "direct".to_string(),
                    parts.next().map(String::from),
                    parts.next().map(String::from),
                )
            }
            _ => (curve.to_string(), None, None),
        };
        BenchRun {
            shot: "s_mitsuba".into(),
            frame: 1,
            width: 4,
            height: 2,
            renderer: renderer.into(),
            mode,
            variant,
            sampler,
            budget: Budget::Spp(spp),
            spp: None,
            seconds,
            seconds_repeats: vec![seconds],
            seconds_total: None,
            rays: None,
            after_frame: None,
            error: ImageError {
                rmse,
                display_rmse: rmse / 2.0,
                rel_mse: rmse * rmse,
                ..Default::default()
            },
            image: None,
            stats: None,
        }
    }

    /// Monte Carlo curves, error = c / sqrt(seconds): Mitsuba reaches
    /// RMSE 0.02 at 0.1 s and 0.01 at 0.4 s; fresco `mis` is 4x slower
    /// (0.4 s, 1.6 s); `cached` reaches 0.02 before its cheapest point and
    /// never 0.01.
    fn synthetic() -> Vec<BenchRun> {
        let mut runs = Vec::new();
        let mitsuba_c = 0.02 * 0.1f64.sqrt();
        for (k, spp) in [4u32, 16, 64, 256].into_iter().enumerate() {
            let t = 0.025 * 4f64.powi(k as i32); // 0.025 .. 1.6 s
            runs.push(run(
                "mitsuba",
                "llvm_ad_rgb multijitter",
                spp,
                t,
                mitsuba_c / t.sqrt(),
            ));
            // a worse Mitsuba curve the comparison must not read
            runs.push(run("mitsuba", "llvm_ad_rgb independent", spp, t, 1.0));
        }
        let mis_c = 0.02 * 0.4f64.sqrt();
        for (k, spp) in [1u32, 4, 16, 64].into_iter().enumerate() {
            let t = 0.1 * 4f64.powi(k as i32); // 0.1 .. 6.4 s
            runs.push(run("fresco", "mis", spp, t, mis_c / t.sqrt()));
        }
        runs.push(run("fresco", "cached", 8, 0.05, 0.015));
        runs.push(run("fresco", "cached", 16, 0.1, 0.012));
        // another shot's runs are not read
        let mut other = run("fresco", "mis", 1, 1e-3, 1e-6);
        other.shot = "t_mitsuba".into();
        runs.push(other);
        runs
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * b.abs().max(1.0)
    }

    fn exact(r: Readout) -> f64 {
        match r {
            Readout::Exact(v) => v,
            other => panic!("not exact: {other:?}"),
        }
    }

    fn row<'a>(
        rows: &'a [TimeToErrorRow],
        metric: &str,
        threshold: f64,
        curve: &str,
    ) -> &'a TimeToErrorRow {
        rows.iter()
            .find(|r| r.metric == metric && r.threshold == threshold && r.curve == curve)
            .unwrap_or_else(|| panic!("no row {metric} {threshold} {curve}"))
    }

    #[test]
    fn seconds_and_ratios_at_each_threshold() {
        let rows = rows(&synthetic(), "s", "s_mitsuba", 1, 1024);
        // 3 metrics x 2 thresholds x 2 fresco curves
        assert_eq!(rows.len(), 12);
        let mis = row(&rows, "RMSE", 0.02, "mis");
        assert_eq!(
            mis.mitsuba_curve.as_deref(),
            Some("mitsuba llvm_ad_rgb multijitter")
        );
        assert!(close(exact(mis.mitsuba_seconds), 0.1));
        assert!(close(exact(mis.seconds), 0.4));
        assert!(close(exact(mis.ratio), 4.0));
        let mis = row(&rows, "RMSE", 0.01, "mis");
        assert!(close(exact(mis.mitsuba_seconds), 0.4));
        assert!(close(exact(mis.seconds), 1.6));
        assert!(close(exact(mis.ratio), 4.0));
        // display RMSE is half the RMSE here: 0.02 is reached 4x sooner
        let mis = row(&rows, "display RMSE", 0.02, "mis");
        assert!(close(exact(mis.seconds), 0.1));
        assert_eq!(mis.compared_as, "s_mitsuba");
    }

    #[test]
    fn equal_spp_pairs_mis_with_mitsuba_at_each_spp_both_ran() {
        let rows = equal_spp_rows(&synthetic(), "s", "s_mitsuba", 1);
        let spp: Vec<u32> = rows.iter().map(|r| r.spp).collect();
        assert_eq!(spp, [4, 16, 64]);
        for r in &rows {
            assert_eq!(r.mitsuba_curve, MITSUBA_CURVES[0]);
            // the synthetic mis takes 16x Mitsuba's time at every spp
            assert!(close(r.ratio, 16.0), "{r:?}");
            assert!(close(r.ratio, r.mis_seconds / r.mitsuba_seconds));
        }
        assert!(equal_spp_rows(&synthetic(), "s", "other_mitsuba", 1).is_empty());
        let md = equal_spp_markdown(&rows);
        assert!(md.contains("| s frame 1 |  64 |"), "{md}");
    }

    #[test]
    fn reached_before_the_first_point_and_never_reached() {
        let rows = rows(&synthetic(), "s", "s_mitsuba", 1, 1024);
        // cached is below 0.02 at its cheapest point (0.05 s): at most
        // 0.05 s, so at most 0.5x Mitsuba's 0.1 s
        let cached = row(&rows, "RMSE", 0.02, "cached");
        assert_eq!(cached.seconds, Readout::AtMost(0.05));
        assert!(
            matches!(cached.ratio, Readout::AtMost(r) if close(r, 0.5)),
            "{:?}",
            cached.ratio
        );
        // never at 0.01: more than its dearest point's 0.1 s, more than 0.25x
        let cached = row(&rows, "RMSE", 0.01, "cached");
        assert_eq!(cached.seconds, Readout::MoreThan(0.1));
        assert!(
            matches!(cached.ratio, Readout::MoreThan(r) if close(r, 0.25)),
            "{:?}",
            cached.ratio
        );
        // relMSE 5e-4 = RMSE 0.0224 for these runs: Mitsuba between 4 and 16 spp
        let mis = row(&rows, "relMSE", 5e-4, "mis");
        assert!(matches!(mis.mitsuba_seconds, Readout::Exact(t) if t > 0.025 && t < 0.1));
    }

    #[test]
    fn without_mitsuba_the_ratio_is_unknown() {
        let runs: Vec<BenchRun> = synthetic()
            .into_iter()
            .filter(|r| r.renderer == "fresco")
            .collect();
        let rows = rows(&runs, "s", "s_mitsuba", 1, 1024);
        let mis = row(&rows, "RMSE", 0.02, "mis");
        assert_eq!(mis.mitsuba_curve, None);
        assert_eq!(mis.mitsuba_seconds, Readout::Unknown);
        assert_eq!(mis.ratio, Readout::Unknown);
        assert!(close(exact(mis.seconds), 0.4));
    }

    #[test]
    fn reference_noise_from_the_dearest_mis_run() {
        // measured^2 = c (1/64 + 1/512): the reference's own is c / 512
        let c = 0.5f64;
        let e = (c * (1.0 / 64.0 + 1.0 / 512.0)).sqrt();
        assert!(close(
            reference_noise(e, 64, 512, false),
            (c / 512.0).sqrt()
        ));
        assert!(close(reference_noise(e * e, 64, 512, true), c / 512.0));
        let rows = rows(&synthetic(), "s", "s_mitsuba", 1, 1024);
        let mis_64 = 0.02 * 0.4f64.sqrt() / 6.4f64.sqrt();
        let expected = reference_noise(mis_64, 64, 1024, false);
        assert!(close(
            row(&rows, "RMSE", 0.02, "mis").reference_noise.unwrap(),
            expected
        ));
    }

    #[test]
    fn table_has_one_line_per_shot_and_threshold() {
        let rows = rows(&synthetic(), "s", "s_mitsuba", 1, 1024);
        let md = markdown(&rows);
        let cells =
            |line: &str| -> Vec<String> { line.split('|').map(|c| c.trim().to_string()).collect() };
        let header = md
            .lines()
            .skip_while(|l| *l != "### RMSE")
            .nth(2)
            .unwrap_or_else(|| panic!("{md}"));
        assert_eq!(
            &cells(header)[1..10],
            &[
                "shot",
                "RMSE threshold",
                "reference's own (est.)",
                "Mitsuba s",
                "mis s",
                "mis / Mitsuba",
                "cached s",
                "cached / Mitsuba",
                ""
            ],
            "{md}"
        );
        let line = md
            .lines()
            .find(|l| l.starts_with("| s ") && l.contains(" 0.01 |"))
            .unwrap_or_else(|| panic!("{md}"));
        let cells = cells(line);
        // | shot | threshold | noise | Mitsuba | mis | ratio | cached | ratio |
        assert_eq!(
            &cells[4..9],
            &["0.400", "1.60", "4.00x", "> 0.100", "> 0.250x"].map(String::from),
            "{line}"
        );
        // 3 metrics x 2 thresholds
        assert_eq!(md.lines().filter(|l| l.starts_with("| s ")).count(), 6);
    }

    #[test]
    fn a_threshold_below_the_reference_noise_is_flagged() {
        let line = |noise: f64, threshold: f64| TimeToErrorRow {
            shot: format!("n{noise}"),
            compared_as: "x_mitsuba".into(),
            frame: 1,
            metric: "RMSE".into(),
            threshold,
            curve: "mis".into(),
            seconds: Readout::Exact(1.0),
            mitsuba_curve: Some(MITSUBA_CURVES[0].into()),
            mitsuba_seconds: Readout::Exact(2.0),
            ratio: Readout::Exact(0.5),
            reference_noise: Some(noise),
        };
        let md = markdown(&[line(0.015, 0.02), line(0.015, 0.01), line(0.01, 0.01)]);
        let noise_cell = |shot: &str, threshold: &str| -> String {
            md.lines()
                .find(|l| {
                    l.starts_with(&format!("| {shot} ")) && l.contains(&format!(" {threshold} |"))
                })
                .unwrap_or_else(|| panic!("{md}"))
                .split('|')
                .nth(3)
                .unwrap()
                .trim()
                .to_string()
        };
        assert_eq!(noise_cell("n0.015", "0.02"), "0.0150");
        assert_eq!(noise_cell("n0.015", "0.01"), "0.0150 (above the threshold)");
        assert_eq!(noise_cell("n0.01", "0.01"), "0.0100 (above the threshold)");
    }
}
