//! `fresco bench [--quick] [-o DIR]`: run time against error over the fixture
//! shots (references, tracer throughput, each mode's ladder, Mitsuba 3's
//! curve); writes `DIR/bench.json`, `DIR/bench.md` and SVG plots. See
//! `crate::bench`.

use std::path::PathBuf;
use std::process::ExitCode;

use super::fail;
use super::frames::parse_frames;
use super::render::parse_resolution;
use crate::bench::{self, BenchConfig};

#[derive(clap::Args)]
pub struct BenchArgs {
    /// The few-minutes preset: 160x90, ladder to 64 spp, references at 512 spp, 1 repeat.
    #[arg(long)]
    pub quick: bool,
    /// Output folder (references are cached under DIR/refs/).
    #[arg(short, long, default_value = "out/bench")]
    pub output: PathBuf,
    /// Shots: names in fixtures/shots/ or paths.
    #[arg(long, default_value = "helico,car,killeroo")]
    pub shots: String,
    /// Resolution WIDTHxHEIGHT (default 320x180; --quick 160x90).
    #[arg(long)]
    pub res: Option<String>,
    /// Frames of the still-frame ladders, e.g. `1`, `1,12` (throughput: the first).
    #[arg(long, default_value = "1")]
    pub frames: String,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Repeats per run; the median time is reported (default 3; --quick 1).
    #[arg(long)]
    pub repeats: Option<usize>,
    /// Highest spp of the mis ladder (default 256; --quick 64).
    #[arg(long)]
    pub max_spp: Option<u32>,
    /// Reference spp (default 4096; --quick 512).
    #[arg(long)]
    pub ref_spp: Option<u32>,
    /// Leave out the Mitsuba 3 curve.
    #[arg(long)]
    pub no_mitsuba: bool,
}

fn config(args: &BenchArgs) -> Result<BenchConfig, String> {
    let mut cfg = BenchConfig::preset(args.quick);
    cfg.out_dir = args.output.clone();
    cfg.shots = args
        .shots
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| bench::shot_spec(&cfg.root, s))
        .collect();
    if cfg.shots.is_empty() {
        return Err("--shots: no shot given".into());
    }
    for s in &cfg.shots {
        if !s.path.is_file() {
            return Err(format!("--shots: {}: no such file", s.path.display()));
        }
    }
    if let Some(res) = &args.res {
        (cfg.width, cfg.height) = parse_resolution(res)?;
    }
    cfg.frames = parse_frames(&args.frames).map_err(|e| format!("--frames: {e}"))?;
    if let Some(r) = args.repeats {
        if r == 0 {
            return Err("--repeats must be at least 1".into());
        }
        cfg.repeats = r;
    }
    if let Some(m) = args.max_spp {
        if m == 0 {
            return Err("--max-spp must be at least 1".into());
        }
        cfg.ladder = bench::spp_ladder(m);
    }
    if let Some(r) = args.ref_spp {
        if r == 0 {
            return Err("--ref-spp must be at least 1".into());
        }
        cfg.reference_spp = r;
    }
    cfg.mitsuba = !args.no_mitsuba;
    cfg.command = std::env::args().collect::<Vec<_>>().join(" ");
    Ok(cfg)
}

pub fn run(args: BenchArgs) -> ExitCode {
    let mut cfg = match config(&args) {
        Ok(c) => c,
        Err(e) => return fail(e),
    };
    let pool = match rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
    {
        Ok(p) => p,
        Err(e) => return fail(format!("--threads: {e}")),
    };
    cfg.threads = pool.current_num_threads();
    match pool.install(|| bench::run(&cfg)) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => fail(format!("bench: {e}")),
    }
}
