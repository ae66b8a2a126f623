//! `fresco farm SHOT [render flags] --chunk N --warmup K`: a shot split into
//! chunks of N frames, each a `fresco render --frames A-B --warmup K --resume`
//! task on Dask distributed (an embedded local cluster, or `--scheduler` for
//! a real one). This side checks what it can before anything is written and
//! hands over to `farm/runner.py` in the project's venv, which renders the
//! chunks and merges their summaries; the `--expect` rules are then checked
//! here on the merged summary, with the rules `fresco render` uses.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};

use clap::ValueEnum;
use serde_json::json;

use super::expect::{Expect, FrameMeasures};
use super::frames::{frame_path, parse_frames};
use super::outputs::summary_path;
use super::render::{parse_resolution, resolution, RenderArgs};
use crate::scene::import::usd;

#[derive(clap::Args)]
pub struct FarmArgs {
    #[command(flatten)]
    pub render: RenderArgs,
    /// Frames per chunk (one task each).
    #[arg(long, value_name = "N", value_parser = chunk_size)]
    pub chunk: u64,
    /// Dask scheduler to send the chunks to, e.g. `tcp://HOST:8786` (default:
    /// a local cluster of cores / --threads worker processes).
    #[arg(long)]
    pub scheduler: Option<String>,
    /// Times a failed chunk is tried again (a chunk that fails on bad input,
    /// exit 2, is not).
    #[arg(long, default_value_t = 2)]
    pub retries: u32,
    /// The fresco binary the workers run (default: this one; the path must
    /// be the same on every host).
    #[arg(long, value_name = "PATH")]
    pub worker_binary: Option<PathBuf>,
    /// Render nothing: merge the summary of a range whose chunks are all
    /// written (rendered elsewhere, e.g. by the OpenJD template); every
    /// frame's stats go into `per_frame` and the `--expect` checks.
    #[arg(long)]
    pub summarize: bool,
    /// Seconds to wait for the scheduler to answer.
    #[arg(long, default_value_t = 10.0)]
    pub connect_timeout: f64,
}

fn chunk_size(s: &str) -> Result<u64, String> {
    match s.parse::<u64>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err("a chunk is a whole number of frames, at least 1".into()),
    }
}

/// An error for the exit code 2 path, named after the subcommand as the
/// runner's are.
fn fail(message: impl std::fmt::Display) -> ExitCode {
    eprintln!("fresco farm: error: {message}");
    ExitCode::from(2)
}

/// The runner script: `FRESCO_FARM_RUNNER`, else `farm/runner.py` of the
/// repository the binary was built from.
fn runner() -> PathBuf {
    std::env::var_os("FRESCO_FARM_RUNNER")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("farm/runner.py"))
}

pub fn run(args: FarmArgs) -> ExitCode {
    let r = &args.render;
    if let Some(Err(e)) = r.res.as_deref().map(parse_resolution) {
        return fail(e);
    }
    if r.warmup < 0 {
        return fail(format!("--warmup {}: must be 0 or more", r.warmup));
    }
    let threads = r.threads.unwrap_or(1);
    if threads == 0 {
        return fail("--threads 0: a render needs at least one thread");
    }
    let expect = match r.expect.as_deref().map(Expect::load) {
        Some(Ok(e)) => Some(e),
        Some(Err(e)) => return fail(format!("--expect: {e}")),
        None => None,
    };
    let scene = match super::load_shot(&r.shot, r.strict, r.camera.as_deref()) {
        Ok(s) => s,
        Err(e) => return fail(e),
    };
    // the workers get the resolution spelled out, like every other flag
    let res = match resolution(r.res.as_deref(), &scene) {
        Ok((w, h)) => format!("{w}x{h}"),
        Err(e) => return fail(e),
    };
    let (first, last) = match frame_span(r.frames.as_deref(), scene.frame_range()) {
        Ok(span) => span,
        Err(e) => return fail(format!("{}: {e}", r.shot.display())),
    };
    // Workers run in other folders (and on other machines): every path they
    // see is absolute.
    let cwd = std::env::current_dir().unwrap_or_default();
    let shot = cwd.join(&r.shot);
    let pattern = cwd
        .join(r.output.clone().unwrap_or_else(|| {
            let stem = r
                .shot
                .file_stem()
                .map_or("shot".into(), |s| s.to_string_lossy());
            format!("out/{stem}.####.exr")
        }))
        .to_string_lossy()
        .to_string();
    if last > first && frame_path(&pattern, 1) == frame_path(&pattern, 2) {
        return fail(format!(
            "-o '{pattern}': several frames need a #### or $F4 frame token"
        ));
    }
    let summary = r
        .summary
        .as_ref()
        .map_or_else(|| summary_path(&pattern), |s| cwd.join(s));
    for dir in [Path::new(&frame_path(&pattern, first)), summary.as_path()]
        .iter()
        .filter_map(|p| p.parent())
    {
        if let Err(e) = check_writable(dir) {
            return fail(format!(
                "-o '{pattern}': output folder {}: {e}",
                dir.display()
            ));
        }
    }
    let fresco = match args
        .worker_binary
        .clone()
        .map_or_else(std::env::current_exe, Ok)
    {
        // a bare name is looked up on each worker's PATH
        Ok(p) if p.components().count() == 1 => p,
        Ok(p) => cwd.join(p),
        Err(e) => return fail(format!("cannot find the fresco binary: {e}")),
    };
    let job = json!({
        "fresco": fresco,
        "shot": shot,
        "first": first,
        "last": last,
        "chunk": args.chunk,
        "warmup": r.warmup,
        "pattern": pattern,
        "frame_exr": (first..=last)
            .map(|f| (f.to_string(), json!(frame_path(&pattern, f))))
            .collect::<serde_json::Map<_, _>>(),
        "summary": summary,
        "threads": threads,
        "render_flags": render_flags(r, &res, threads),
        "scheduler": args.scheduler,
        "retries": args.retries,
        "connect_timeout": args.connect_timeout,
        "quiet": r.quiet,
        "summarize": args.summarize,
    });
    let python = usd::python();
    // on stdin: a long shot's frame list would pass the length limit of
    // one command-line argument
    let status = Command::new(&python)
        .arg(runner())
        .stdin(Stdio::piped())
        .spawn()
        .and_then(|mut runner| {
            let sent = runner.stdin.take().map_or(Ok(()), |mut stdin| {
                stdin.write_all(job.to_string().as_bytes())
            });
            // the stdin handle is closed here, so the runner sees the end
            let status = runner.wait();
            sent.and(status)
        });
    match status {
        Err(e) => {
            return fail(format!(
                "cannot run {} ({e}); run tools/bootstrap.sh or set FRESCO_PYTHON",
                python.display()
            ))
        }
        // the runner's own errors are exit 2; a runner that died otherwise
        // (a signal, a broken venv) did not check anything either
        Ok(s) if !s.success() => return ExitCode::from(2),
        Ok(_) => {}
    }
    match expect {
        Some(e) => check_merged(&e, &summary),
        None => ExitCode::SUCCESS,
    }
}

/// The frames to render: one contiguous range inside the shot's (a chunk's
/// warm-up renders the frames just before it, which only an unbroken range
/// gives an uninterrupted render to match).
fn frame_span(spec: Option<&str>, (start, end): (i64, i64)) -> Result<(i64, i64), String> {
    let Some(spec) = spec else {
        return Ok((start, end));
    };
    let frames = parse_frames(spec).map_err(|e| format!("--frames: {e}"))?;
    let (first, last) = (frames[0], frames[frames.len() - 1]);
    if frames.len() as i64 != last - first + 1 || frames.windows(2).any(|w| w[1] != w[0] + 1) {
        return Err(format!(
            "--frames {spec}: a farm render needs one range A-B (chunks are warmed up from the frames before them)"
        ));
    }
    if first < start || last > end {
        return Err(format!(
            "--frames {spec}: outside the shot's frame range {start}-{end}"
        ));
    }
    Ok((first, last))
}

/// `dir` can be written: it, or the nearest folder above it that exists
/// (the runner creates the rest), takes a file. Nothing is left behind.
fn check_writable(dir: &Path) -> Result<(), String> {
    let mut existing = dir;
    while !existing.exists() {
        match existing.parent() {
            Some(p) => existing = p,
            None => break,
        }
    }
    if !existing.is_dir() {
        return Err(format!("{} is not a folder", existing.display()));
    }
    tempfile::tempfile_in(existing)
        .map(drop)
        .map_err(|e| format!("not writable ({} refuses a file: {e})", existing.display()))
}

/// The flags every chunk's `fresco render` gets: everything that changes
/// the pixels or the files written, spelled out so that no worker falls
/// back to a default of its own.
fn render_flags(r: &RenderArgs, res: &str, threads: usize) -> Vec<String> {
    let name = |v: Option<clap::builder::PossibleValue>| {
        v.map(|p| p.get_name().to_string()).unwrap_or_default()
    };
    let mut flags: Vec<String> = [
        ("--mode", name(r.mode.to_possible_value())),
        ("--res", res.to_string()),
        ("--seed", r.seed.to_string()),
        ("--fmax", r.fmax.to_string()),
        ("--quality", r.quality.to_string()),
        ("--init-stride", r.init_stride.to_string()),
        ("--motion", name(r.motion.to_possible_value())),
        ("--preview-exposure", r.preview_exposure.to_string()),
        ("--threads", threads.to_string()),
        ("--cache-mb", r.cache_mb.to_string()),
        ("--aovs", r.aovs.clone()),
        (
            "--exr-compression",
            name(r.exr_compression.to_possible_value()),
        ),
    ]
    .into_iter()
    .flat_map(|(k, v)| [k.to_string(), v])
    .collect();
    let overrides = [
        ("--spp", r.spp.map(|v| v.to_string())),
        ("--nmax", r.nmax.map(|v| v.to_string())),
        ("--nmin", r.nmin.map(|v| v.to_string())),
        (
            "--refine-tolerance",
            r.refine_tolerance.map(|v| v.to_string()),
        ),
        ("--refine-max", r.refine_max.map(|v| v.to_string())),
        (
            "--probe-directions",
            r.probe_directions.map(|v| v.to_string()),
        ),
    ];
    for (flag, value) in overrides {
        if let Some(v) = value {
            flags.extend([flag.to_string(), v]);
        }
    }
    for (on, flag) in [
        (r.no_temporal, "--no-temporal"),
        (r.no_key_light, "--no-key-light"),
        (r.initial_everywhere, "--initial-everywhere"),
        (r.no_coverage, "--no-coverage"),
        (r.no_preview, "--no-preview"),
        (r.strict, "--strict"),
    ] {
        if on {
            flags.push(flag.into());
        }
    }
    if let Some(camera) = &r.camera {
        flags.extend(["--camera".to_string(), camera.clone()]);
    }
    flags
}

/// Exit 1 naming every frame of the merged summary that violates a rule.
fn check_merged(expect: &Expect, summary: &Path) -> ExitCode {
    let merged: serde_json::Value = match std::fs::read_to_string(summary)
        .map_err(|e| e.to_string())
        .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
    {
        Ok(v) => v,
        Err(e) => return fail(format!("{}: {e}", summary.display())),
    };
    let frames = merged["per_frame"].as_array().cloned().unwrap_or_default();
    let mut violations = Vec::new();
    for stats in &frames {
        let Some(m) = FrameMeasures::from_json(stats) else {
            return fail(format!(
                "{}: a per_frame entry lacks frame or nonfinite_pixels",
                summary.display()
            ));
        };
        for v in expect.check_measures(&m) {
            violations.push(format!("frame {}: {v}", m.frame));
        }
    }
    if violations.is_empty() {
        return ExitCode::SUCCESS;
    }
    for v in &violations {
        eprintln!("fresco farm: expectation failed: {v}");
    }
    ExitCode::from(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_spans() {
        assert_eq!(frame_span(None, (1, 24)), Ok((1, 24)));
        assert_eq!(frame_span(Some("5-12"), (1, 24)), Ok((5, 12)));
        assert_eq!(frame_span(Some("7"), (1, 24)), Ok((7, 7)));
        assert!(frame_span(Some("1-24x2"), (1, 24)).is_err());
        assert!(frame_span(Some("1,3"), (1, 24)).is_err());
        assert!(frame_span(Some("20-30"), (1, 24))
            .unwrap_err()
            .contains("1-24"));
        assert!(frame_span(Some("0-4"), (1, 24)).is_err());
    }
}
