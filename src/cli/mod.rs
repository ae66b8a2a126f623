//! The `fresco` command line: clap commands over the library.
//!
//! Exit codes: 0 success; 1 the work ran but failed a check (e.g. `--expect`);
//! 2 bad input or an error (the message names the file, prim and field).

pub mod compare;
mod cpu;
pub mod expect;
pub mod farm;
pub mod frames;
pub mod handover;
pub mod inspect;
pub mod limits;
pub mod outputs;
pub mod render;
pub mod resume;
mod writer;

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::scene::Scene;

#[derive(Parser)]
#[command(
    name = "fresco",
    version,
    about = "Frequency-based radiance-cache renderer for animated USD shots"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Print a shot's frame range, camera, dome, materials and prims with their motion per frame.
    Inspect {
        /// A `.usd/.usda/.usdc/.usdz` stage or a scene JSON.
        shot: PathBuf,
        /// Frames to evaluate (default: the stage's range), e.g. `1-24`, `1-24x2`, `1,5,9`.
        #[arg(long)]
        frames: Option<String>,
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
        /// USD stages: what the exporter would warn about (unsupported lights,
        /// subdivision surfaces, emission, an open camera shutter) is an error (exit 2).
        #[arg(long)]
        strict: bool,
        /// The camera prim to report (default: the render settings' `camera`,
        /// else the stage's first camera).
        #[arg(long, value_name = "PATH")]
        camera: Option<String>,
    },
    /// Render frames of a shot to EXR (+ AOVs), PNG previews and stats JSON.
    Render(render::RenderArgs),
    /// Compare an EXR against a reference: RMSE, display RMSE, relative MSE, mean difference.
    Compare(compare::CompareArgs),
    /// Write one frame as a Mitsuba 3 scene (XML + PLY) for cross-checking
    /// (runs `fresco-bench mitsuba`; `fresco mitsuba --help` for its flags).
    #[command(disable_help_flag = true)]
    Mitsuba {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<std::ffi::OsString>,
    },
    /// Run time against error: references, tracer throughput, each mode's
    /// ladder, Mitsuba 3 (runs `fresco-bench run`; `fresco bench --help` for its flags).
    #[command(disable_help_flag = true)]
    Bench {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<std::ffi::OsString>,
    },
    /// Render a shot in chunks on Dask distributed (a local cluster or `--scheduler`), merged into one summary.
    Farm(farm::FarmArgs),
}

/// An error for the exit code 2 path.
pub fn fail(message: impl std::fmt::Display) -> ExitCode {
    eprintln!("fresco: error: {message}");
    ExitCode::from(2)
}

/// Loads a shot for `render`, `inspect` and `farm`: `strict` makes the
/// exporter's warnings errors; `camera` picks the camera prim (a scene JSON
/// holds one camera, so there it must be that one).
pub fn load_shot(
    shot: &std::path::Path,
    strict: bool,
    camera: Option<&str>,
) -> Result<Scene, crate::scene::SceneError> {
    crate::scene::import::usd::set_strict(strict);
    crate::scene::import::usd::set_camera(camera);
    let scene = Scene::load(shot)?;
    match camera {
        Some(path) if scene.camera.path != path => Err(crate::scene::SceneError::invalid(
            shot,
            path,
            "--camera",
            format!(
                "no camera at this path (the scene's is {})",
                scene.camera.path
            ),
        )),
        _ => Ok(scene),
    }
}

pub fn main() -> ExitCode {
    let missing = cpu::missing_features();
    if !missing.is_empty() {
        return fail(format!(
            "this fresco binary was built for a CPU with {}, which this one lacks: \
             rebuild it here, or build one for both with RUSTFLAGS=\"-C target-cpu=x86-64-v3\"",
            missing.join(", ")
        ));
    }
    let cli = Cli::parse();
    match cli.command {
        Command::Render(args) => render::run(args),
        Command::Compare(args) => compare::run(args),
        Command::Mitsuba { args } => handover::bench_crate("mitsuba", &args),
        Command::Bench { args } => handover::bench_crate("run", &args),
        Command::Farm(args) => farm::run(args),
        Command::Inspect {
            shot,
            frames,
            json,
            strict,
            camera,
        } => {
            let scene = match load_shot(&shot, strict, camera.as_deref()) {
                Ok(s) => s,
                Err(e) => return fail(e),
            };
            let frames = match frames::requested(frames.as_deref(), &scene) {
                Ok(f) => f,
                Err(e) => return fail(e),
            };
            let report = inspect::report(&scene, &frames);
            let mut out = std::io::BufWriter::new(std::io::stdout().lock());
            let written = if json {
                serde_json::to_writer_pretty(&mut out, &report)
                    .map_err(std::io::Error::from)
                    .and_then(|()| writeln!(out))
            } else {
                inspect::print_human(&report, &mut out)
            };
            if let Err(e) = written.and_then(|()| out.flush()) {
                return fail(format!("stdout: {e}"));
            }
            ExitCode::SUCCESS
        }
    }
}
