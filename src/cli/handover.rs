//! `fresco bench` and `fresco mitsuba`: the benchmark harness and the
//! Mitsuba export live in the `fresco-bench` crate (so that the renderer a
//! pipeline links carries neither), built beside `fresco` by `cargo build
//! --release`; these subcommands run its binary from the same folder.

use std::ffi::OsString;
use std::process::{Command, ExitCode};

use super::fail;

/// A digest of the sources this build was made from (`build.rs`).
pub const SOURCE_DIGEST: &str = env!("FRESCO_SOURCE_DIGEST");

/// The environment variable that hands [`SOURCE_DIGEST`] to `fresco-bench`,
/// which refuses to run when its own differs: a benchmark timing other
/// code than the renderer beside it is not a measurement of it.
pub const EXPECTED_SOURCES_ENV: &str = "FRESCO_EXPECTED_SOURCE_DIGEST";

/// Whether `fresco-bench` (linking this library) may run for the `fresco`
/// that set `expected` (None: started by hand, nothing to compare): an
/// error naming the fix when the two were built from different sources.
pub fn check_same_sources(expected: Option<&str>) -> Result<(), String> {
    match expected {
        Some(e) if e != SOURCE_DIGEST => Err(format!(
            "fresco-bench was built from other sources than the fresco that started it \
             (source digest {SOURCE_DIGEST}, fresco's {e}); rebuild both with \
             `cargo build --release` (`cargo build -p fresco` leaves fresco-bench stale)"
        )),
        _ => Ok(()),
    }
}

/// Runs `fresco-bench SUBCOMMAND ARGS` from the folder of this executable
/// and passes its exit code on (it refuses to run if built from other
/// sources, [`check_same_sources`]).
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
    let status = Command::new(&binary)
        .arg(subcommand)
        .args(args)
        .env(EXPECTED_SOURCES_ENV, SOURCE_DIGEST)
        .status();
    match status {
        Ok(status) => match status.code() {
            Some(code) => ExitCode::from(code.clamp(0, 255) as u8),
            None => fail(format!("{} was stopped by a signal", binary.display())),
        },
        Err(e) => fail(format!("{}: {e}", binary.display())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bench_built_from_other_sources_is_refused() {
        assert!(check_same_sources(None).is_ok());
        assert!(check_same_sources(Some(SOURCE_DIGEST)).is_ok());
        let e = check_same_sources(Some("0123456789abcdef")).unwrap_err();
        assert!(e.contains("cargo build --release"), "{e}");
    }
}
