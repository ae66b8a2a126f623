//! The `fresco-bench` command line. `fresco bench ARGS` and `fresco mitsuba
//! ARGS` hand over to `fresco-bench run ARGS` and `fresco-bench mitsuba ARGS`.
//!
//! Exit codes as `fresco`'s: 0 success, 2 bad input or an error.

pub mod export;
pub mod run;

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use fresco::cli::handover;

#[derive(Parser)]
#[command(
    name = "fresco-bench",
    version,
    about = "Run time against error for fresco, and the Mitsuba 3 scenes it races"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Run time against error: references, tracer throughput, each mode's ladder, Mitsuba 3.
    Run(run::BenchArgs),
    /// Write one frame as a Mitsuba 3 scene (XML + PLY) for cross-checking.
    Mitsuba(export::MitsubaArgs),
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let expected = std::env::var(handover::EXPECTED_SOURCES_ENV).ok();
    if let Err(e) = handover::check_same_sources(expected.as_deref()) {
        eprintln!("fresco-bench: error: {e}");
        return ExitCode::from(2);
    }
    match cli.command {
        Command::Run(args) => run::run(args),
        Command::Mitsuba(args) => export::run(args),
    }
}
