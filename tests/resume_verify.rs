//! `--resume` verifies what it skips: a frame counts as finished only when
//! its EXR reads back at the command's size with its mode's channels and its
//! stats JSON was written with the command's parameters. A render killed
//! while writing an EXR, or while exporting its USD stage, is finished by
//! `--resume` with every frame equal bit for bit to an uninterrupted render
//! and nothing left behind.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::*;

fn fresco(tmp: &Path) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_fresco"));
    // a private temporary folder, to see what a run leaves in it
    cmd.env("TMPDIR", tmp);
    cmd
}

/// `render SHOT --mode cached --frames 1-4` at `res` into `out/f.####.exr`.
fn render_cmd(tmp: &Path, shot: &Path, out: &Path, res: &str, resume: bool) -> Command {
    let mut cmd = fresco(tmp);
    cmd.arg("render")
        .arg(shot)
        .args([
            "--mode", "cached", "--frames", "1-4", "--spp", "1", "--seed", "5",
        ])
        .args(["--res", res, "--quiet", "--no-preview", "-o"])
        .arg(out.join("f.####.exr"));
    if resume {
        cmd.arg("--resume");
    }
    cmd.stdout(Stdio::piped()).stderr(Stdio::piped());
    cmd
}

fn run(mut cmd: Command) -> String {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

fn names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map(|d| {
            d.map(|e| e.unwrap().file_name().to_string_lossy().to_string())
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

/// Frames 1-4 of `reference` and `out` are equal bit for bit, every stats
/// JSON parses, and `out` holds nothing else.
fn assert_complete_and_identical(out: &Path, reference: &Path) {
    for f in 1..=4 {
        let exr = format!("f.{f:04}.exr");
        assert_eq!(
            channels(&out.join(&exr)),
            channels(&reference.join(&exr)),
            "frame {f} differs from the uninterrupted render"
        );
        let stats = std::fs::read_to_string(out.join(format!("f.{f:04}.json"))).unwrap();
        serde_json::from_str::<serde_json::Value>(&stats).unwrap();
    }
    let mut expected: Vec<String> = (1..=4)
        .flat_map(|f| [format!("f.{f:04}.exr"), format!("f.{f:04}.json")])
        .chain(["f.summary.json".to_string()])
        .collect();
    expected.sort();
    assert_eq!(names(out), expected, "left behind in {}", out.display());
}

struct Setup {
    _dir: tempfile::TempDir,
    tmp: PathBuf,
    shot: PathBuf,
    reference: PathBuf,
    out: PathBuf,
}

fn setup(shot: Option<PathBuf>) -> Setup {
    let dir = tempfile::tempdir().unwrap();
    let tmp = dir.path().join("tmp");
    std::fs::create_dir(&tmp).unwrap();
    let shot = shot.unwrap_or_else(|| {
        let (scene, bin) = minimal_scene();
        write_scene(dir.path(), &scene, &bin)
    });
    let reference = dir.path().join("reference");
    run(render_cmd(&tmp, &shot, &reference, "320x180", false));
    Setup {
        tmp,
        shot,
        reference,
        out: dir.path().join("out"),
        _dir: dir,
    }
}

#[test]
fn damaged_or_foreign_frames_are_rendered_again() {
    let s = setup(None);
    run(render_cmd(&s.tmp, &s.shot, &s.out, "320x180", false));
    // frame 1: an empty EXR; frame 2: garbage stats; frame 3: another --res
    std::fs::write(s.out.join("f.0001.exr"), b"").unwrap();
    std::fs::write(s.out.join("f.0002.json"), b"{ not json").unwrap();
    let other = s.out.parent().unwrap().join("other");
    run(render_cmd(&s.tmp, &s.shot, &other, "64x36", false));
    for ext in ["exr", "json"] {
        std::fs::copy(
            other.join(format!("f.0003.{ext}")),
            s.out.join(format!("f.0003.{ext}")),
        )
        .unwrap();
    }
    // a temporary file of a writer that no longer runs
    let stale = s.out.join(".f.0004.exr.tmp-999999999");
    std::fs::write(&stale, b"partial").unwrap();
    let stdout = run(render_cmd(&s.tmp, &s.shot, &s.out, "320x180", true));
    assert!(
        stdout.contains("resume: 1 of 4 frames already written"),
        "{stdout}"
    );
    assert_complete_and_identical(&s.out, &s.reference);
}

#[test]
fn frames_of_other_settings_are_rendered_again() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, bin) = minimal_scene();
    let shot = write_scene(dir.path(), &scene, &bin);
    let out = dir.path().join("out");
    let render = |extra: &[&str], resume: bool| {
        let mut cmd = fresco(dir.path());
        cmd.arg("render").arg(&shot).args([
            "--mode", "adaptive", "--frames", "1-2", "--res", "32x18", "--quiet",
        ]);
        cmd.args(extra).arg("-o").arg(out.join("f.####.exr"));
        if resume {
            cmd.arg("--resume");
        }
        cmd.stdout(Stdio::piped()).stderr(Stdio::piped());
        run(cmd)
    };
    render(&["--nmax", "16"], false);
    // the same settings: both frames are finished
    let same = render(&["--nmax", "16"], true);
    assert!(
        same.contains("resume: 2 of 2 frames already written"),
        "{same}"
    );
    // another --nmax (spp, seed and resolution unchanged): rendered again
    let other = render(&["--nmax", "32"], true);
    assert!(
        other.contains("resume: 0 of 2 frames already written"),
        "{other}"
    );
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("f.0001.json")).unwrap()).unwrap();
    assert_eq!(
        stats["sparse"]["samples_per_point_max"]
            .as_u64()
            .map(|n| n <= 32),
        Some(true)
    );
}

/// The temporary files of atomic writes in `dir`.
fn temporaries(dir: &Path) -> Vec<String> {
    names(dir)
        .into_iter()
        .filter(|n| n.contains(".tmp-"))
        .collect()
}

#[test]
fn a_render_killed_while_writing_an_exr_is_finished_by_resume() {
    let s = setup(None);
    // kill the render the moment a temporary EXR shows; retry until a kill
    // lands inside a write (the file is still there after the process died)
    let mut caught = false;
    for _ in 0..20 {
        let _ = std::fs::remove_dir_all(&s.out);
        let mut child = render_cmd(&s.tmp, &s.shot, &s.out, "320x180", false)
            .spawn()
            .unwrap();
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(60) {
            if temporaries(&s.out)
                .iter()
                .any(|n| n.ends_with(&format!(".tmp-{}", child.id())))
            {
                child.kill().unwrap();
                break;
            }
            if child.try_wait().unwrap().is_some() {
                break;
            }
        }
        let _ = child.kill();
        child.wait().unwrap();
        if !temporaries(&s.out).is_empty() {
            caught = true;
            break;
        }
    }
    assert!(caught, "no kill landed inside an EXR write in 20 tries");
    run(render_cmd(&s.tmp, &s.shot, &s.out, "320x180", true));
    assert_complete_and_identical(&s.out, &s.reference);
}

#[test]
fn a_render_killed_while_exporting_leaves_no_export_folder() {
    let s = setup(Some(shot("helico.usda")));
    assert_eq!(
        names(&s.tmp),
        Vec::<String>::new(),
        "a finished run left its export"
    );
    for signal in ["-KILL", "-TERM"] {
        let mut child = render_cmd(&s.tmp, &s.shot, &s.out, "320x180", false)
            .spawn()
            .unwrap();
        // this run's own folder (the folder of a run killed before may still be there)
        let pid = child.id().to_string();
        let own = format!("fresco-export-{pid}-");
        let exporting = || names(&s.tmp).iter().any(|n| n.starts_with(&own));
        let start = Instant::now();
        while !exporting() && start.elapsed() < Duration::from_secs(60) {
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(exporting(), "no export folder appeared");
        Command::new("kill").args([signal, &pid]).status().unwrap();
        let status = child.wait().unwrap();
        assert!(!status.success());
        if signal == "-TERM" {
            // the handler removes the folder before the signal ends the process
            assert_eq!(
                names(&s.tmp),
                Vec::<String>::new(),
                "SIGTERM left its export"
            );
        }
    }
    run(render_cmd(&s.tmp, &s.shot, &s.out, "320x180", true));
    assert_complete_and_identical(&s.out, &s.reference);
    assert_eq!(
        names(&s.tmp),
        Vec::<String>::new(),
        "an export folder was left behind"
    );
}

#[test]
fn a_frame_written_by_other_code_is_rendered_again() {
    let s = setup(None);
    run(render_cmd(&s.tmp, &s.shot, &s.out, "320x180", false));
    let stats_path = s.out.join("f.0002.json");
    let mut stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats_path).unwrap()).unwrap();
    let ours = stats["version"].as_str().unwrap().to_string();
    // the code version is the build's git commit when built from a checkout
    let head = Command::new("git")
        .args(["rev-parse", "HEAD"])
        .current_dir(repo())
        .output()
        .ok()
        .filter(|o| o.status.success());
    if let Some(head) = head {
        let head = String::from_utf8_lossy(&head.stdout).trim().to_string();
        assert!(
            ours == head || ours == format!("{head}-dirty"),
            "stats version {ours}, HEAD {head}"
        );
    }
    // frame 2 as another build of the code wrote it: same parameters, same files
    stats["version"] = serde_json::json!(format!("{ours}-other"));
    std::fs::write(&stats_path, stats.to_string()).unwrap();
    let stdout = run(render_cmd(&s.tmp, &s.shot, &s.out, "320x180", true));
    assert!(
        stdout.contains("resume: 3 of 4 frames already written"),
        "{stdout}"
    );
    let rewritten: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats_path).unwrap()).unwrap();
    assert_eq!(
        rewritten["version"],
        serde_json::json!(ours),
        "frame 2 kept"
    );
    assert_complete_and_identical(&s.out, &s.reference);
}
