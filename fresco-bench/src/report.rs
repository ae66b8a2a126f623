//! The bench's report: everything measured ([`Report`]), the read-outs and
//! plots derived from it, and the writers of `bench.json` and `bench.md`.
//! The frame sequences (cumulative time over frames, per-frame reuse,
//! flicker) derive and print their own section (`sequence`).

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::format::{fmt_count, md_table, sig, Align};
use super::mitsuba::MitsubaSummary;
use super::plot;
use super::readout::{error_at_time, time_to_reach, Readout};
use super::record::{curves, BenchRun, Budget, Findings, ThroughputRun, METRICS};
use super::sequence::SequenceReport;
use super::time_to_error::{self, EqualSppRow, TimeToErrorRow, TARGET_RATIO, THRESHOLDS};
use super::BenchError;

/// The parameters of a bench run, as reported.
#[derive(Clone, Debug, Serialize)]
pub struct ConfigSummary {
    pub quick: bool,
    pub shots: Vec<String>,
    pub width: usize,
    pub height: usize,
    pub frames: Vec<i64>,
    pub threads: usize,
    pub repeats: usize,
    pub ladder: Vec<u32>,
    pub reference_spp: u32,
    pub seed: u32,
    pub reference_seed: u32,
    pub mitsuba: bool,
    pub mitsuba_ladder: Vec<u32>,
}

/// Equal-error and equal-time read-outs of one curve against the target
/// (`mis` at 64 spp of the same shot and frame).
#[derive(Clone, Debug, Serialize)]
pub struct ReadoutRow {
    pub shot: String,
    pub frame: i64,
    /// `RMSE`, `display RMSE` or `relMSE`: the error the row reads off.
    pub metric: String,
    pub curve: String,
    /// What the target is (`mis 64 spp`).
    pub target: String,
    /// The target's error (in `metric`).
    pub target_error: f64,
    pub target_seconds: f64,
    /// Seconds the curve needs to reach `target_error`.
    pub time_to_target_error: Readout,
    /// `target_seconds / time_to_target_error` where that is exact.
    pub equal_error_speedup: Option<f64>,
    /// Error (in `metric`) the curve reaches in `target_seconds`.
    pub error_at_target_seconds: Readout,
}

/// Everything one `fresco bench` measured.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub machine: String,
    pub command: String,
    pub code_version: String,
    pub config: ConfigSummary,
    pub wall_seconds: f64,
    pub throughput: Vec<ThroughputRun>,
    /// The integrators on one thread and on all (`scaling`).
    pub scaling: Vec<crate::scaling::ScalingRun>,
    /// `mis`'s own rays through the bare tracer (`ray_mix`).
    pub ray_mix: Vec<crate::ray_mix::RayMixRun>,
    #[serde(flatten)]
    pub findings: Findings,
    pub readouts: Vec<ReadoutRow>,
    /// Seconds to error thresholds, fresco against Mitsuba 3, per shot.
    pub time_to_error: Vec<TimeToErrorRow>,
    /// `mis` against Mitsuba 3 at equal spp, per shot.
    pub equal_spp: Vec<EqualSppRow>,
    pub mitsuba: Option<MitsubaSummary>,
    /// The frame sequences (`None`: stage skipped).
    pub sequence: Option<SequenceReport>,
    pub plots: Vec<PathBuf>,
}

fn seconds(x: f64) -> String {
    sig(x, 4)
}

/// Distinct (shot, frame) pairs of the runs, in order of first appearance.
fn shot_frames(runs: &[BenchRun]) -> Vec<(String, i64)> {
    let mut out: Vec<(String, i64)> = Vec::new();
    for r in runs {
        if !out.iter().any(|(s, f)| s == &r.shot && *f == r.frame) {
            out.push((r.shot.clone(), r.frame));
        }
    }
    out
}

/// The run the read-outs are measured against: `mis` at 64 spp, else the
/// largest `mis` ladder point below it, else the largest one.
fn target_run<'a>(runs: &[&'a BenchRun]) -> Option<&'a BenchRun> {
    let mis: Vec<&BenchRun> = runs
        .iter()
        .copied()
        .filter(|r| r.renderer == "fresco" && r.mode == "mis")
        .collect();
    let spp = |r: &BenchRun| match r.budget {
        Budget::Spp(n) | Budget::NMax(n) => n,
        Budget::Default => 0,
    };
    mis.iter()
        .copied()
        .filter(|r| spp(r) <= 64)
        .max_by_key(|r| spp(r))
        .or_else(|| mis.iter().copied().max_by_key(|r| spp(r)))
}

impl Report {
    /// Derives the read-outs and writes the plots (one per shot and frame) into `dir`.
    pub fn derive(&mut self, dir: &Path) -> Result<(), BenchError> {
        self.readouts.clear();
        self.plots.clear();
        self.time_to_error.clear();
        self.equal_spp.clear();
        if let Some(m) = &self.mitsuba {
            for s in &m.shots {
                self.equal_spp.extend(time_to_error::equal_spp_rows(
                    &self.findings.runs,
                    &s.shot,
                    &s.compared_as,
                    s.frame,
                ));
                self.time_to_error.extend(time_to_error::rows(
                    &self.findings.runs,
                    &s.shot,
                    &s.compared_as,
                    s.frame,
                    self.config.reference_spp,
                ));
            }
        }
        let multi_frame = self.config.frames.len() > 1;
        for (shot, frame) in shot_frames(&self.findings.runs) {
            let runs: Vec<&BenchRun> = self
                .findings
                .runs
                .iter()
                .filter(|r| r.shot == shot && r.frame == frame)
                .collect();
            let curves_rmse = curves(&runs, |r| r.error.rmse);
            if let Some(t) = target_run(&runs) {
                let target = format!("mis {} spp", t.budget.label());
                for (metric, of) in METRICS {
                    for c in curves(&runs, of) {
                        // the target's own curve reads the target point itself
                        // (a noisy curve may cross its own target earlier)
                        let own = c.label == t.curve();
                        let time = if own {
                            Readout::Exact(t.seconds)
                        } else {
                            time_to_reach(&c.points, of(t))
                        };
                        self.readouts.push(ReadoutRow {
                            shot: shot.clone(),
                            frame,
                            metric: metric.to_string(),
                            curve: c.label.clone(),
                            target: target.clone(),
                            target_error: of(t),
                            target_seconds: t.seconds,
                            time_to_target_error: time,
                            equal_error_speedup: time.value().map(|v| t.seconds / v),
                            error_at_target_seconds: if own {
                                Readout::Exact(of(t))
                            } else {
                                error_at_time(&c.points, t.seconds)
                            },
                        });
                    }
                }
            }
            let (w, h) = runs.first().map_or((0, 0), |r| (r.width, r.height));
            let file = if multi_frame {
                format!("rmse_vs_seconds_{shot}_f{frame}.svg")
            } else {
                format!("rmse_vs_seconds_{shot}.svg")
            };
            let path = dir.join(file);
            let title = |metric: &str| format!("{shot}, frame {frame}, {w}x{h}: {metric} vs time");
            let curves_display = curves(&runs, |r| r.error.display_rmse);
            plot::write_svg_panels(
                &path,
                &[
                    plot::rmse_vs_seconds(&title("RMSE"), &curves_rmse),
                    plot::error_vs_seconds(&title("display RMSE"), "display RMSE", &curves_display),
                ],
                (1400, 520),
            )?;
            self.plots.push(path);
        }
        if let Some(seq) = &mut self.sequence {
            self.plots.extend(seq.derive(dir)?);
        }
        Ok(())
    }

    /// Writes `bench.json` and `bench.md` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<(), BenchError> {
        let json = serde_json::to_string_pretty(self).map_err(|e| BenchError(e.to_string()))?;
        fresco::output::write_atomically(&dir.join("bench.json"), |tmp| {
            std::fs::write(tmp, json + "\n").map_err(|e| e.to_string())
        })?;
        let md = self.markdown(dir);
        fresco::output::write_atomically(&dir.join("bench.md"), |tmp| {
            std::fs::write(tmp, md).map_err(|e| e.to_string())
        })?;
        Ok(())
    }

    /// The Markdown report; paths are shown relative to `dir`.
    pub fn markdown(&self, dir: &Path) -> String {
        use Align::{Left as L, Right as R};
        let c = &self.config;
        let rel = |p: &Path| p.strip_prefix(dir).unwrap_or(p).display().to_string();
        let mut md = String::from("# fresco bench\n\n");
        md += &format!("- machine: {}\n", self.machine);
        md += &format!("- command: `{}`\n", self.command);
        md += &format!("- code version: {}\n", self.code_version);
        md += &format!(
            "- {}x{}, frame(s) {}, `mis` ladder {} spp, references `mis` at {} spp (seed {}; ladders use seed {}), {} repeat(s) (median), {} thread(s)\n",
            c.width,
            c.height,
            c.frames.iter().map(|f| f.to_string()).collect::<Vec<_>>().join(","),
            c.ladder.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(","),
            c.reference_spp,
            c.reference_seed,
            c.seed,
            c.repeats,
            c.threads,
        );
        md += "- seconds: fresco's render stage of the frame (`FrameStats.seconds.render`: excludes scene evaluation and the BVH commit, like Mitsuba's `mi.render`, whose BVH is built in `load_file`; the whole call is `seconds_total` in bench.json); Mitsuba: `mi.render` (+ `dr.eval` for LLVM)\n";
        md += &format!(
            "- wall time of the bench: {} s\n\n",
            sig(self.wall_seconds, 4)
        );

        if !self.throughput.is_empty() {
            md += "## Tracer throughput\n\n";
            md += "Bulk API, 256 rays per call, frame's BVH; M rays/s.\n\n";
            let mut rows = Vec::new();
            let mut keys: Vec<(String, i64, String)> = Vec::new();
            for t in &self.throughput {
                let k = (t.shot.clone(), t.frame, t.kind.clone());
                if !keys.contains(&k) {
                    keys.push(k);
                }
            }
            for (shot, frame, kind) in keys {
                let of = |one: bool| {
                    self.throughput.iter().find(|t| {
                        t.shot == shot
                            && t.frame == frame
                            && t.kind == kind
                            && (t.threads == 1) == one
                    })
                };
                let (one, all) = (of(true), of(false));
                let rps = |t: Option<&ThroughputRun>| {
                    t.map_or("-".into(), |t| sig(t.rays_per_second * 1e-6, 4))
                };
                rows.push(vec![
                    shot.clone(),
                    kind.clone(),
                    one.map_or(String::new(), |t| t.rays_per_pass.to_string()),
                    rps(one),
                    all.map_or("-".into(), |t| {
                        format!("{} ({} threads)", rps(Some(t)), t.threads)
                    }),
                    match (one, all) {
                        (Some(a), Some(b)) => {
                            format!("{:.2}x", b.rays_per_second / a.rays_per_second)
                        }
                        _ => "-".into(),
                    },
                ]);
            }
            md += &md_table(
                &[
                    "shot",
                    "rays",
                    "rays per pass",
                    "1 thread",
                    "all threads",
                    "scaling",
                ],
                &[L, L, R, R, R, R],
                &rows,
            );
            md += "\n";
        }

        if !self.scaling.is_empty() {
            md += "## Thread scaling\n\n";
            md += "One frame per shot with a pool of one thread and of all; render stage, median of the repeats; speed-up over one thread; `same image`: bit for bit the one-thread image.\n\n";
            let rows: Vec<Vec<String>> = self
                .scaling
                .iter()
                .map(|r| {
                    vec![
                        r.shot.clone(),
                        format!("{} {}", r.mode, r.budget),
                        r.threads.to_string(),
                        seconds(r.seconds),
                        sig(r.rays_per_second * 1e-6, 4),
                        sig(r.rays_per_thread_second * 1e-6, 4),
                        format!("{:.2}x", r.speedup),
                        if r.identical_to_one_thread {
                            "yes"
                        } else {
                            "NO"
                        }
                        .into(),
                    ]
                })
                .collect();
            md += &md_table(
                &[
                    "shot",
                    "run",
                    "threads",
                    "seconds",
                    "M rays/s",
                    "M rays/s per thread",
                    "speed-up",
                    "same image",
                ],
                &[L, L, R, R, R, R, R, L],
                &rows,
            );
            md += "\n";
        }

        if !self.ray_mix.is_empty() {
            md += &ray_mix_section(&self.ray_mix);
        }

        if !self.findings.references.is_empty() {
            md += "## References\n\n";
            let rows: Vec<Vec<String>> = self
                .findings
                .references
                .iter()
                .map(|r| {
                    vec![
                        r.shot.clone(),
                        r.frame.to_string(),
                        format!("{}x{}", r.width, r.height),
                        r.spp.to_string(),
                        seconds(r.seconds),
                        if r.cached {
                            "cached".into()
                        } else {
                            "rendered".into()
                        },
                        format!("`{}`", r.key),
                        rel(&r.path),
                    ]
                })
                .collect();
            md += &md_table(
                &["shot", "frame", "res", "spp", "seconds", "", "key", "file"],
                &[L, R, L, R, R, L, L, L],
                &rows,
            );
            md += "\n";
        }

        for (shot, frame) in shot_frames(&self.findings.runs) {
            md += &format!("## {shot}, frame {frame}\n\n");
            let runs: Vec<&BenchRun> = self
                .findings
                .runs
                .iter()
                .filter(|r| r.shot == shot && r.frame == frame)
                .collect();
            let mut labels: Vec<String> = Vec::new();
            for r in &runs {
                if !labels.contains(&r.curve()) {
                    labels.push(r.curve());
                }
            }
            for label in labels {
                md += &format!("### {label}\n\n");
                let rows: Vec<Vec<String>> = runs
                    .iter()
                    .filter(|r| r.curve() == label)
                    .map(|r| {
                        let spp = match (r.budget, r.spp) {
                            (Budget::Spp(n), Some(a)) if a != n => format!("{n} ({a})"),
                            (b, _) => b.label(),
                        };
                        vec![
                            spp,
                            seconds(r.seconds),
                            r.rays.map_or("-".into(), fmt_count),
                            sig(r.error.rmse, 4),
                            sig(r.error.display_rmse, 4),
                            sig(r.error.rel_mse, 4),
                        ]
                    })
                    .collect();
                md += &md_table(
                    &["spp", "seconds", "rays", "RMSE", "display RMSE", "relMSE"],
                    &[R, R, R, R, R, R],
                    &rows,
                );
                md += "\n";
            }
        }

        if !self.readouts.is_empty() {
            md += "## Equal error and equal time\n\n";
            md += "Per shot, against `mis` at 64 spp: the seconds each curve needs to reach that error, the speed-up that makes at equal error, and the error it reaches in that time (log-log interpolation between ladder points, first downward crossing; `<=` / `>`: outside the measured range). RMSE first (as asked); display RMSE and relMSE are less dominated by a few lamp highlights.\n\n";
            for (metric, _) in METRICS {
                let rows: Vec<Vec<String>> = self
                    .readouts
                    .iter()
                    .filter(|r| r.metric == metric)
                    .map(|r| {
                        vec![
                            r.shot.clone(),
                            r.curve.clone(),
                            format!(
                                "{} {} in {} s",
                                r.target,
                                sig(r.target_error, 4),
                                seconds(r.target_seconds)
                            ),
                            r.time_to_target_error.display(seconds),
                            r.equal_error_speedup
                                .map_or("-".into(), |s| format!("{s:.2}x")),
                            r.error_at_target_seconds.display(|v| sig(v, 4)),
                        ]
                    })
                    .collect();
                md += &format!("### {metric}\n\n");
                let time_col = format!("seconds to target {metric}");
                let err_col = format!("{metric} at target seconds");
                md += &md_table(
                    &["shot", "curve", "target", &time_col, "speed-up", &err_col],
                    &[L, L, L, R, R, R],
                    &rows,
                );
                md += "\n";
            }
        }

        if let Some(seq) = &self.sequence {
            md += &seq.markdown(&rel);
        }

        if let Some(m) = &self.mitsuba {
            md += &self.mitsuba_markdown(m);
        }

        if !self.plots.is_empty() {
            md += "## Plots\n\n";
            for p in &self.plots {
                md += &format!("- [{}]({})\n", rel(p), rel(p));
            }
            md += "\n";
        }
        if !self.findings.notes.is_empty() {
            md += "## Notes\n\n";
            for n in &self.findings.notes {
                md += &format!("- {n}\n");
            }
            md += "\n";
        }
        md
    }
}

impl Report {
    /// The Mitsuba 3 section: what each shot's comparison changed and
    /// masked, the seconds to each error threshold, and how each variant ran.
    fn mitsuba_markdown(&self, m: &MitsubaSummary) -> String {
        use Align::{Left as L, Right as R};
        let mut md = String::from("## Mitsuba 3\n\n");
        md += &format!(
            "`direct` integrator (one emitter and one BSDF sample, like our `mis`), spp ladder {}, each point a warmed-up render. Each shot is compared as `SHOT_mitsuba`, the variant both renderers shade alike: metals white (Mitsuba's `roughconductor` with `material: none` equals our Schlick Fresnel only for F0 = 1), texture-driven diffuse colours replaced by the texture's fallback colour (the export writes constant colours), and pixels whose camera ray hits a mirror (which `direct` does not follow) masked with a one-pixel border. Both renderers' errors are against the bench's reference of that variant (`mis` at {} spp), on the same unmasked pixels; fresco's runs of it are the `SHOT_mitsuba` sections above (`mis` up to Mitsuba's highest spp at least, the sparse modes' N_max twice each spp from 4 up). The frame compared has a frame before it, which `cached` renders untimed first, so that the frame timed starts from a warm cache as in a shot (`mis` and `adaptive` start cold, as they do in a shot).\n\n",
            m.ladder.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(","),
            self.config.reference_spp,
        );
        let list = |v: &[String]| {
            if v.is_empty() {
                "none".to_string()
            } else {
                v.iter()
                    .map(|s| format!("`{s}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        };
        for s in &m.skipped {
            md += &format!("- not compared: {}: {}\n", s.shot, s.reason);
        }
        if !m.skipped.is_empty() {
            md += "\n";
        }
        if m.shots.is_empty() {
            return md;
        }
        let rows: Vec<Vec<String>> = m
            .shots
            .iter()
            .map(|s| {
                vec![
                    s.shot.clone(),
                    s.compared_as.clone(),
                    list(&s.overrides.white_metals),
                    list(&s.overrides.untextured),
                    list(&s.mirror_prims),
                    format!(
                        "{} of {} ({:.1}%)",
                        s.masked_pixels,
                        s.pixels,
                        100.0 * s.masked_pixels as f64 / s.pixels.max(1) as f64
                    ),
                    s.frame.to_string(),
                    s.cache_after
                        .map_or("none (cold cache)".into(), |f| format!("frame {f}")),
                ]
            })
            .collect();
        md += &md_table(
            &[
                "shot",
                "compared as",
                "metals made white",
                "textures replaced by their fallback",
                "mirror prims",
                "masked pixels",
                "frame",
                "`cached` renders first",
            ],
            &[L, L, L, L, L, R, R, L],
            &rows,
        );
        md += "\n";

        if !self.equal_spp.is_empty() {
            md += "### `mis` at equal spp\n\n";
            md += &format!(
                "Seconds of a frame of `mis` and of `{}` at each spp both ran (same variant, same frame, each a warmed-up render).\n\n",
                self.equal_spp[0].mitsuba_curve
            );
            md += &time_to_error::equal_spp_markdown(&self.equal_spp);
            md += "\n";
        }
        let raced: Vec<_> = m.shots.iter().filter(|s| !s.race.is_empty()).collect();
        if !raced.is_empty() {
            md += "### `mis` against Mitsuba, timed in alternation\n\n";
            md += "The two renderers take turns on the same frame (fresco `mis` in the bench's process, Mitsuba `llvm_ad_rgb` `multijitter` in a Python process that stays loaded, `tools/mitsuba_bench.py --serve`), each spp warmed up untimed by both, then one render each per round, the order flipped every round. The ratio is the median of the rounds' ratios, each between renders seconds apart, so the machine's drift between the ladders above does not enter it.\n\n";
            let mut rows = Vec::new();
            for s in &raced {
                for r in &s.race {
                    let (lo, hi) = r
                        .round_ratios()
                        .iter()
                        .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
                    rows.push(vec![
                        format!("{} frame {}", s.shot, s.frame),
                        r.spp.to_string(),
                        r.fresco_seconds.len().to_string(),
                        sig(crate::median(&r.fresco_seconds), 3),
                        sig(crate::median(&r.mitsuba_seconds), 3),
                        format!("{:.2}x", r.median_ratio()),
                        format!("{lo:.2}-{hi:.2}x"),
                    ]);
                }
            }
            md += &md_table(
                &[
                    "shot",
                    "spp",
                    "rounds",
                    "mis s",
                    "Mitsuba s",
                    "mis / Mitsuba",
                    "rounds' range",
                ],
                &[L, R, R, R, R, R, R],
                &rows,
            );
            md += "\n";
        }
        if !self.time_to_error.is_empty() {
            md += "### Seconds to an error threshold\n\n";
            let thresholds = THRESHOLDS
                .iter()
                .map(|t| {
                    format!(
                        "{} {}",
                        t.metric,
                        t.values.map(|v| v.to_string()).join(" and ")
                    )
                })
                .collect::<Vec<_>>()
                .join(", ");
            let mitsuba_curve = self
                .time_to_error
                .iter()
                .find_map(|r| r.mitsuba_curve.clone())
                .unwrap_or_else(|| "no Mitsuba curve".into());
            md += &format!(
                "Seconds per frame each curve needs to reach the threshold ({thresholds}; relMSE, a squared error, moves by 4x where RMSE moves by 2x), read off its ladder by log-log interpolation (first downward crossing), and fresco's seconds over Mitsuba's (`{mitsuba_curve}`); the project's target is {TARGET_RATIO}x. `<= t`: the curve's cheapest point is already below the threshold; `> t`: its dearest point is not; a ratio of such a bound is a bound (`n/a` when both bounds point the same way). \"reference's own\" estimates the reference's own error in the metric from the dearest `mis` run (errors ~ spp^-1/2): thresholds near or below it (flagged \"above the threshold\") cannot be reached against this reference by either renderer.\n\n"
            );
            md += &time_to_error::markdown(&self.time_to_error);
        }

        md += "### Variants\n\n";
        let mut rows = Vec::new();
        for s in &m.shots {
            for v in &s.variants {
                let mut firsts = v
                    .scenes
                    .iter()
                    .map(|(sampler, t)| {
                        format!(
                            "{sampler}: load {} s, first render {} s",
                            sig(t.load_seconds, 3),
                            sig(t.first_render_seconds, 3)
                        )
                    })
                    .collect::<Vec<_>>()
                    .join("; ");
                if v.warmup_seconds_total > 0.0 {
                    firsts += &format!(
                        "; untimed per-spp warm-ups {} s in all",
                        sig(v.warmup_seconds_total, 3)
                    );
                }
                rows.push(vec![
                    s.shot.clone(),
                    v.variant.clone(),
                    if v.available {
                        "yes".into()
                    } else {
                        "no".into()
                    },
                    v.threads.map_or("-".into(), |t| t.to_string()),
                    if firsts.is_empty() {
                        "-".into()
                    } else {
                        firsts
                    },
                    v.error.clone().unwrap_or_default(),
                ]);
            }
        }
        md += &md_table(
            &[
                "shot",
                "variant",
                "ran",
                "threads",
                "load, first (untimed, JIT) render",
                "error",
            ],
            &[L, L, L, R, L, L],
            &rows,
        );
        md += "\n";
        for s in &m.shots {
            for c in &s.sanity {
                md += &format!(
                    "- sanity, {}: Mitsuba {} {} at {} spp vs our reference: mean relative difference {:+.3}%, RMSE {}\n",
                    s.shot,
                    c.variant,
                    c.sampler,
                    c.spp,
                    100.0 * c.mean_relative_difference,
                    sig(c.rmse, 4)
                );
            }
        }
        md += "\n";
        md
    }
}

/// The bench.md section of the replays ([`crate::ray_mix`]).
fn ray_mix_section(runs: &[crate::ray_mix::RayMixRun]) -> String {
    use Align::{Left as L, Right as R};
    let mut md = String::from("## The integrator's rays through the bare tracer\n\n");
    md += "A `mis` frame's own rays (logged call by call: camera rays and mirror bounces as closest-hit calls, shadow rays as occlusion calls) traced again by the tracer alone, the same calls on the same threads; M rays/s per thread; `frame / bare`: how many times the bare tracer's rate the frame's is below (1.0: a frame that only traces). The last two columns render the frame and replay its calls with every prim an Embree instance (no prim baked into the top-level scene), alternated with the runs before them: the frame's time and the replay's, baked over instanced.\n\n";
    let per_thread =
        |rays: u64, s: f64, t: usize| sig(rays as f64 / s.max(1e-12) / t as f64 * 1e-6, 4);
    let rows: Vec<Vec<String>> = runs
        .iter()
        .map(|r| {
            vec![
                r.shot.clone(),
                format!("{} spp", r.spp),
                r.threads.to_string(),
                seconds(r.frame_seconds),
                sig(r.frame_rays_per_thread_second() * 1e-6, 4),
                sig(r.replay_rays_per_thread_second() * 1e-6, 4),
                per_thread(r.closest_rays, r.closest_replay_seconds, r.threads),
                per_thread(r.occlusion_rays, r.occlusion_replay_seconds, r.threads),
                format!("{:.2}x", r.ratio()),
                format!(
                    "{:.0} %",
                    100.0 * r.replay_seconds / r.frame_seconds.max(1e-12)
                ),
                seconds(r.instanced_frame_seconds),
                format!(
                    "{:.2}x / {:.2}x",
                    r.frame_seconds / r.instanced_frame_seconds.max(1e-12),
                    r.replay_seconds / r.instanced_replay_seconds.max(1e-12)
                ),
            ]
        })
        .collect();
    md += &md_table(
        &[
            "shot",
            "run",
            "threads",
            "frame s",
            "frame",
            "bare, all calls",
            "bare, closest-hit",
            "bare, occlusion",
            "frame / bare",
            "tracing's share of the frame",
            "frame s, instanced",
            "baked / instanced: frame, replay",
        ],
        &[L, L, R, R, R, R, R, R, R, R, R, R],
        &rows,
    );
    md + "\n"
}

#[cfg(test)]
mod tests {
    use super::*;
    use fresco::metrics::ImageError;

    fn run(mode: &str, budget: Budget, seconds: f64, rmse: f64) -> BenchRun {
        BenchRun {
            shot: "s".into(),
            frame: 1,
            width: 4,
            height: 2,
            renderer: "fresco".into(),
            mode: mode.into(),
            variant: None,
            sampler: None,
            budget,
            spp: None,
            seconds,
            seconds_repeats: vec![seconds],
            seconds_total: None,
            rays: Some(100),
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

    fn report(runs: Vec<BenchRun>) -> Report {
        Report {
            machine: "cpu, 2 cores".into(),
            command: "fresco bench".into(),
            code_version: "v".into(),
            config: ConfigSummary {
                quick: true,
                shots: vec!["s".into()],
                width: 4,
                height: 2,
                frames: vec![1],
                threads: 2,
                repeats: 1,
                ladder: vec![16, 32, 64],
                reference_spp: 512,
                seed: 0,
                reference_seed: 7919,
                mitsuba: false,
                mitsuba_ladder: vec![4, 16],
            },
            wall_seconds: 1.0,
            throughput: Vec::new(),
            scaling: Vec::new(),
            ray_mix: Vec::new(),
            findings: Findings {
                runs,
                ..Findings::default()
            },
            readouts: Vec::new(),
            time_to_error: Vec::new(),
            equal_spp: Vec::new(),
            mitsuba: None,
            sequence: None,
            plots: Vec::new(),
        }
    }

    #[test]
    fn readouts_against_mis_64() {
        // a noisy mis curve that dips below its own 64-spp error at 32 spp,
        // and a single-point mode 4x faster at half the error of mis 16
        let mut r = report(vec![
            run("mis", Budget::Spp(16), 1.0, 0.2),
            run("mis", Budget::Spp(32), 2.0, 0.09),
            run("mis", Budget::Spp(64), 4.0, 0.1),
            run("cached", Budget::Default, 0.25, 0.1),
        ]);
        let dir = tempfile::tempdir().unwrap();
        r.derive(dir.path()).unwrap();
        let row = |metric: &str, curve: &str| {
            r.readouts
                .iter()
                .find(|x| x.metric == metric && x.curve == curve)
                .unwrap()
                .clone()
        };
        let mis = row("RMSE", "mis");
        assert_eq!(mis.target, "mis 64 spp");
        assert_eq!(mis.time_to_target_error, Readout::Exact(4.0));
        assert_eq!(mis.equal_error_speedup, Some(1.0));
        let cached = row("RMSE", "cached");
        assert_eq!(cached.time_to_target_error, Readout::Exact(0.25));
        assert_eq!(cached.equal_error_speedup, Some(16.0));
        // more time than its only point: at most its error
        assert_eq!(cached.error_at_target_seconds, Readout::AtMost(0.1));
        assert_eq!(r.readouts.len(), 6); // 2 curves x 3 metrics
        assert_eq!(r.plots.len(), 1);
        let md = r.markdown(dir.path());
        assert!(
            md.contains("| s    | cached | mis 64 spp 0.1000 in 4.000 s |"),
            "{md}"
        );
        assert!(md.contains("### mis\n\n| spp | seconds |"), "{md}");
    }

    #[test]
    fn mitsuba_section_reads_every_compared_shot() {
        use crate::mitsuba::{MitsubaShot, MitsubaSummary, Overrides, SkippedShot};
        let mitsuba = |spp: u32, seconds: f64, rmse: f64| BenchRun {
            renderer: "mitsuba".into(),
            mode: "direct".into(),
            variant: Some("llvm_ad_rgb".into()),
            sampler: Some("multijitter".into()),
            ..run("direct", Budget::Spp(spp), seconds, rmse)
        };
        let mut runs = vec![
            run("mis", Budget::Spp(16), 1.0, 0.04),
            run("mis", Budget::Spp(64), 4.0, 0.02),
            run("cached", Budget::NMax(32), 0.5, 0.03),
            run("cached", Budget::NMax(128), 2.0, 0.015),
            mitsuba(16, 0.25, 0.04),
            mitsuba(64, 1.0, 0.02),
            mitsuba(256, 4.0, 0.01),
        ];
        for r in &mut runs {
            r.shot = "s_mitsuba".into();
        }
        let mut r = report(runs);
        r.mitsuba = Some(MitsubaSummary {
            script: "tools/mitsuba_bench.py".into(),
            ladder: vec![16, 64, 256],
            shots: vec![MitsubaShot {
                shot: "s".into(),
                compared_as: "s_mitsuba".into(),
                frame: 1,
                overrides: Overrides {
                    white_metals: vec!["/Looks/Metal/Shader".into()],
                    untextured: Vec::new(),
                },
                cache_after: None,
                mirror_prims: vec!["/World/Ball".into()],
                masked_pixels: 2,
                pixels: 8,
                variants: Vec::new(),
                sanity: Vec::new(),
                // the middle round's ratio is neither ratio of the medians
                race: vec![crate::race::RaceRow {
                    spp: 64,
                    fresco_seconds: vec![2.0, 1.0, 2.0],
                    mitsuba_seconds: vec![1.0, 1.0, 1.5],
                }],
            }],
            skipped: vec![SkippedShot {
                shot: "t".into(),
                reason: "no Mitsuba 3 export: a tinted dome".into(),
            }],
        });
        let dir = tempfile::tempdir().unwrap();
        r.derive(dir.path()).unwrap();
        // 3 metrics x 2 thresholds x 2 fresco curves
        assert_eq!(r.time_to_error.len(), 12);
        let mis = r
            .time_to_error
            .iter()
            .find(|x| x.metric == "RMSE" && x.threshold == 0.02 && x.curve == "mis")
            .unwrap();
        assert_eq!(mis.seconds, Readout::Exact(4.0));
        assert_eq!(mis.mitsuba_seconds, Readout::Exact(1.0));
        assert_eq!(mis.ratio, Readout::Exact(4.0));
        let md = r.markdown(dir.path());
        assert!(
            md.contains("| s    | s_mitsuba   | `/Looks/Metal/Shader` | none"),
            "{md}"
        );
        assert!(
            md.contains("| `/World/Ball` | 2 of 8 (25.0%) |     1 | none (cold cache) "),
            "{md}"
        );
        assert!(
            md.contains("- not compared: t: no Mitsuba 3 export: a tinted dome\n"),
            "{md}"
        );
        assert!(md.contains("### Seconds to an error threshold"), "{md}");
        assert!(md.contains("### `mis` at equal spp"), "{md}");
        assert!(md.contains("`mitsuba llvm_ad_rgb multijitter`"), "{md}");
        let raced = md
            .lines()
            .find(|l| l.starts_with("| s frame 1 |") && l.contains("-2.00x"))
            .unwrap_or_else(|| panic!("{md}"));
        assert!(
            raced.contains("|  64 |      3 |  2.00 |      1.00 |         1.33x |    1.00-2.00x |"),
            "{raced}"
        );
        // the ratio column of mis at RMSE 0.02 and 0.01 (Mitsuba at 1 and 4 s)
        let line = md
            .lines()
            .find(|l| l.starts_with("| s ") && l.contains(" 0.01 |"))
            .unwrap_or_else(|| panic!("{md}"));
        assert!(line.contains("| > 4.00 |"), "{line}");
    }

    #[test]
    fn markdown_table_pads_aligns_and_escapes() {
        let t = md_table(
            &["spp", "RMSE", "note"],
            &[Align::Right, Align::Right, Align::Left],
            &[
                vec!["1".into(), "0.2".into(), "a|b".into()],
                vec!["256".into(), "0.01234".into(), String::new()],
            ],
        );
        let expected = "\
| spp |    RMSE | note |
| --: | ------: | ---- |
|   1 |     0.2 | a\\|b |
| 256 | 0.01234 |      |
";
        assert_eq!(t, expected);
    }

    #[test]
    fn markdown_table_fills_missing_cells() {
        let t = md_table(&["a", "b"], &[], &[vec!["x".into()]]);
        assert_eq!(t, "| a   | b   |\n| --- | --- |\n| x   |     |\n");
        // every line has the same number of cell separators
        assert!(t.lines().all(|l| l.matches('|').count() == 3));
    }

    #[test]
    fn significant_digits() {
        assert_eq!(sig(0.012345, 3), "0.0123");
        assert_eq!(sig(1.5, 4), "1.500");
        assert_eq!(sig(12345.0, 3), "12345");
        assert_eq!(sig(0.0, 3), "0");
        assert_eq!(sig(1.5e-6, 3), "1.50e-6");
        assert_eq!(fmt_count(921_600), "921.6 k");
        assert_eq!(fmt_count(15_937_701), "15.94 M");
        assert_eq!(fmt_count(12), "12");
    }
}
