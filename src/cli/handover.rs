//! `fresco bench` and `fresco mitsuba`: the benchmark harness and the
//! Mitsuba export live in the `fresco-bench` crate (so that the renderer a
//! pipeline links carries neither), built beside `fresco` by `cargo build
//! --release`; these subcommands run its binary from the same folder.

use std::ffi::OsString;
use std::process::{Command, ExitCode};

use super::fail;

/// Runs `fresco-bench SUBCOMMAND ARGS` from the folder of this executable
/// and passes its exit code on.
pub fn bench_crate(subcommand: &str, args: &[OsString]) -> ExitCode {
    let name = format!("fresco-bench{}", std::env::consts::EXE_SUFFIX);
    let Some(binary) = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(|dir| dir.join(&name)))
        .filter(|p| p.is_file())
    else {
        return fail(format!(
            "{name} is not beside this executable; build it with `cargo build --release` \
             (the workspace builds both)"
        ));
    };
    match Command::new(&binary).arg(subcommand).args(args).status() {
        Ok(status) => match status.code() {
            Some(code) => ExitCode::from(code.clamp(0, 255) as u8),
            None => fail(format!("{} was stopped by a signal", binary.display())),
        },
        Err(e) => fail(format!("{}: {e}", binary.display())),
    }
}
