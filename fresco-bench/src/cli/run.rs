//! `fresco-bench run [--quick] [-o DIR]` (also `fresco bench`): run time
//! against error over the fixture shots (references, tracer throughput, each
//! mode's ladder, frame sequences, Mitsuba 3's curve); writes
//! `DIR/bench.json`, `DIR/bench.md` and SVG plots. See the crate's doc.

use std::path::PathBuf;
use std::process::ExitCode;

use fresco::cli::fail;
use fresco::cli::frames::parse_frames;
use fresco::cli::render::parse_resolution;

use crate::sequence::SequenceConfig;
use crate::{shot_spec, spp_ladder, BenchConfig};

#[derive(clap::Args)]
pub struct BenchArgs {
    /// The few-minutes preset: 160x90, ladder to 64 spp, references at 512 spp, 1 repeat,
    /// sequences of frames 1-8.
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
    /// Leave out the Mitsuba 3 curves.
    #[arg(long)]
    pub no_mitsuba: bool,
    /// Mitsuba 3's spp ladder, comma-separated (default 4,16,64,256,1024; --quick 4,16,64,256).
    #[arg(long)]
    pub mitsuba_spp: Option<String>,
    /// The spp at which `mis` and Mitsuba 3 are timed in alternation,
    /// comma-separated, or `none` (default 16,64,256; --quick 16,64).
    #[arg(long)]
    pub race_spp: Option<String>,
    /// Rounds of that race at each spp (default 5; --quick 3).
    #[arg(long)]
    pub race_rounds: Option<usize>,
    /// Only that race (each shot's Mitsuba variant exported and raced; no
    /// references, ladders, throughput or sequences): the engine's speed
    /// against Mitsuba's in a minute or two.
    #[arg(long)]
    pub race_only: bool,
    /// Only the engine's stages on each shot's first frame (tracer
    /// throughput, thread scaling, `mis`'s own rays through the bare
    /// tracer; no references, ladders, sequences or Mitsuba): a minute.
    #[arg(long, conflicts_with = "race_only")]
    pub engine_only: bool,
    /// Frames of the sequence stage, rendered in order by one renderer per
    /// run, e.g. `1-24` (default 1-24; --quick 1-8).
    #[arg(long)]
    pub seq_frames: Option<String>,
    /// Reference spp of the sequence frames (default: the smaller of the
    /// reference spp and 1024; --quick: the reference spp).
    #[arg(long)]
    pub seq_ref_spp: Option<u32>,
    /// Leave out the frame-sequence stage.
    #[arg(long)]
    pub no_sequence: bool,
}

fn config(args: &BenchArgs) -> Result<BenchConfig, String> {
    let mut cfg = BenchConfig::preset(args.quick);
    cfg.out_dir = args.output.clone();
    cfg.shots = args
        .shots
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| shot_spec(&cfg.root, s))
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
        cfg.ladder = spp_ladder(m);
    }
    if let Some(r) = args.ref_spp {
        if r == 0 {
            return Err("--ref-spp must be at least 1".into());
        }
        cfg.reference_spp = r;
    }
    cfg.mitsuba = !args.no_mitsuba;
    if let Some(list) = &args.mitsuba_spp {
        cfg.mitsuba_ladder = parse_spp_list("--mitsuba-spp", list)?;
    }
    match args.race_spp.as_deref() {
        Some("none") => cfg.race_spp.clear(),
        Some(list) => cfg.race_spp = parse_spp_list("--race-spp", list)?,
        None => {}
    }
    if args.race_only && (args.no_mitsuba || cfg.race_spp.is_empty()) {
        return Err("--race-only needs Mitsuba and --race-spp".into());
    }
    cfg.race_only = args.race_only;
    cfg.engine_only = args.engine_only;
    if let Some(r) = args.race_rounds {
        if r == 0 {
            return Err("--race-rounds must be at least 1".into());
        }
        cfg.race_rounds = r;
    }
    cfg.sequence = if args.no_sequence {
        None
    } else {
        Some(sequence_config(args, &cfg)?)
    };
    cfg.command = std::env::args().collect::<Vec<_>>().join(" ");
    if cfg.engine_only {
        cfg.mitsuba = false;
        cfg.sequence = None;
    }
    Ok(cfg)
}

/// `4,16,64` given to `flag`: positive, ascending, no repeats.
fn parse_spp_list(flag: &str, list: &str) -> Result<Vec<u32>, String> {
    let mut out: Vec<u32> = Vec::new();
    for item in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let n: u32 = item
            .parse()
            .ok()
            .filter(|&n| n > 0)
            .ok_or_else(|| format!("{flag}: '{item}' is not a positive integer"))?;
        if out.last().is_some_and(|&last| n <= last) {
            return Err(format!("{flag}: the ladder must be ascending"));
        }
        out.push(n);
    }
    if out.is_empty() {
        return Err(format!("{flag}: no spp given"));
    }
    Ok(out)
}

/// The sequence stage's preset for the (already parsed) stills' settings,
/// with the `--seq-*` overrides; its `mis` budgets stop at `--max-spp`.
fn sequence_config(args: &BenchArgs, cfg: &BenchConfig) -> Result<SequenceConfig, String> {
    let mut seq = SequenceConfig::preset(args.quick, cfg.reference_spp);
    if let Some(f) = &args.seq_frames {
        seq.frames = parse_frames(f).map_err(|e| format!("--seq-frames: {e}"))?;
        if seq.frames.len() < 2 {
            return Err("--seq-frames: a sequence needs at least 2 frames".into());
        }
    }
    if let Some(r) = args.seq_ref_spp {
        if r == 0 {
            return Err("--seq-ref-spp must be at least 1".into());
        }
        seq.reference_spp = r;
    }
    let max = cfg.ladder.last().copied().unwrap_or(1);
    seq.mis_spp.retain(|&n| n <= max);
    if seq.mis_spp.is_empty() {
        seq.mis_spp.push(max);
    }
    Ok(seq)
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
    match pool.install(|| crate::run(&cfg)) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => fail(format!("bench: {e}")),
    }
}

#[cfg(test)]
mod tests {
    use super::parse_spp_list;

    #[test]
    fn mitsuba_ladders() {
        assert_eq!(
            parse_spp_list("--mitsuba-spp", "4,16, 64").unwrap(),
            vec![4, 16, 64]
        );
        assert!(parse_spp_list("--mitsuba-spp", "").is_err());
        assert!(parse_spp_list("--mitsuba-spp", "0,4").is_err());
        assert!(parse_spp_list("--mitsuba-spp", "16,4").is_err());
        assert!(parse_spp_list("--mitsuba-spp", "4,x").is_err());
        let e = parse_spp_list("--race-spp", "64,16").unwrap_err();
        assert!(e.starts_with("--race-spp:"), "{e}");
    }
}
