//! `fresco render --resume`: an interrupted render picks up where it stopped.
//! Finished frames (EXR and stats JSON both present) are not written again;
//! the missing ones come out bit for bit as an uninterrupted render gives
//! them, also in `cached` mode, whose cache must be warmed by re-rendering
//! the finished frames before them.

mod common;

use std::path::Path;
use std::process::Command;

use common::*;

fn fresco() -> Command {
    Command::new(env!("CARGO_BIN_EXE_fresco"))
}

/// Renders frames 1-4 of helico at 48x27 into `dir/h.####.exr`; returns stdout.
fn render(dir: &Path, mode: &str, resume: bool) -> String {
    let mut cmd = fresco();
    cmd.args(["render", shot("helico.usda").to_str().unwrap()])
        .args([
            "--mode", mode, "--frames", "1-4", "--res", "48x27", "--spp", "2",
        ])
        .args(["--quiet", "--no-preview"])
        .args(["-o", dir.join("h.####.exr").to_str().unwrap()]);
    if resume {
        cmd.arg("--resume");
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

struct Written {
    exr: Vec<u8>,
    json: Vec<u8>,
    modified: std::time::SystemTime,
}

fn written(dir: &Path, frame: i64) -> Written {
    let exr = dir.join(format!("h.{frame:04}.exr"));
    Written {
        exr: std::fs::read(&exr).unwrap(),
        json: std::fs::read(exr.with_extension("json")).unwrap(),
        modified: std::fs::metadata(&exr).unwrap().modified().unwrap(),
    }
}

/// Renders 1-4, simulates an interruption during frame 3 (its EXR written,
/// its stats JSON not) and before frame 4, resumes, and checks frames 1-2
/// were left alone and frames 3-4 equal the uninterrupted ones.
fn interrupt_and_resume(mode: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    render(d, mode, false);
    let before: Vec<Written> = (1..=2).map(|f| written(d, f)).collect();
    let uninterrupted: Vec<_> = (3..=4)
        .map(|f| channels(&d.join(format!("h.{f:04}.exr"))))
        .collect();
    std::fs::remove_file(d.join("h.0003.json")).unwrap();
    std::fs::remove_file(d.join("h.0004.exr")).unwrap();
    std::fs::remove_file(d.join("h.0004.json")).unwrap();
    // the mtime check needs the clock to move past the first run's writes
    std::thread::sleep(std::time::Duration::from_millis(20));
    let stdout = render(d, mode, true);
    for (f, b) in (1..=2).zip(&before) {
        let now = written(d, f);
        assert_eq!(now.modified, b.modified, "{mode}: frame {f} rewritten");
        assert!(now.exr == b.exr, "{mode}: frame {f} EXR changed");
        // the stats hold the frame's timings: equal bytes mean not rewritten
        assert!(now.json == b.json, "{mode}: frame {f} stats changed");
    }
    for (f, expected) in (3..=4).zip(&uninterrupted) {
        let p = d.join(format!("h.{f:04}.exr"));
        assert!(
            p.with_extension("json").exists(),
            "{mode}: frame {f} stats missing"
        );
        assert!(
            &channels(&p) == expected,
            "{mode}: resumed frame {f} differs from the uninterrupted render"
        );
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("h.summary.json")).unwrap()).unwrap();
    assert_eq!(
        summary["frames_skipped"],
        serde_json::json!([1, 2]),
        "{mode}"
    );
    let frames: Vec<i64> = summary["per_frame"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["frame"].as_i64().unwrap())
        .collect();
    assert_eq!(
        frames,
        [3, 4],
        "{mode}: the summary holds the frames written"
    );
    assert!(
        stdout.contains("resume: 2 of 4 frames already written, skipped"),
        "{mode}: {stdout}"
    );
    // resuming a finished render renders nothing, also in cached mode
    let again = render(d, mode, true);
    assert!(
        again.contains("resume: 4 of 4 frames already written, skipped\n"),
        "{mode}: {again}"
    );
    stdout
}

#[test]
fn resume_in_cached_mode_rewarms_the_cache_and_matches_the_uninterrupted_render() {
    let stdout = interrupt_and_resume("cached");
    assert!(stdout.contains("warm the cache"), "{stdout}");
}

#[test]
fn resume_in_mis_mode_skips_finished_frames() {
    let stdout = interrupt_and_resume("mis");
    assert!(!stdout.contains("warm the cache"), "{stdout}");
}

/// Without the cache warmed up, frame 3 of a cold start differs: the cached
/// test above would pass vacuously if this did not hold.
#[test]
fn a_cold_cache_gives_a_different_frame() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    render(d, "cached", false);
    let warm = channels(&d.join("h.0003.exr"));
    let out = fresco()
        .args(["render", shot("helico.usda").to_str().unwrap()])
        .args([
            "--mode", "cached", "--frames", "3", "--res", "48x27", "--spp", "2",
        ])
        .args(["--quiet", "--no-preview"])
        .args(["-o", d.join("cold.####.exr").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(channels(&d.join("cold.0003.exr")) != warm);
}
