//! Bounded, streaming frame handling and the stated limits of a command:
//! frame lists are iterated lazily and parsed in one pass, arithmetic on
//! frame numbers is checked, and a request beyond a limit is refused by
//! name (exit 2, one line, nothing written) before any work starts.

mod common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::*;
use serde_json::json;

fn fresco() -> Command {
    Command::new(env!("CARGO_BIN_EXE_fresco"))
}

/// Runs `cmd` and returns (exit code, stderr), killing it after `limit`:
/// a command that should have refused its input must not run on.
fn run_within(mut cmd: Command, limit: Duration) -> (Option<i32>, String) {
    let mut child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
            return (status.code(), err);
        }
        if start.elapsed() > limit {
            child.kill().unwrap();
            child.wait().unwrap();
            panic!("{cmd:?} still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Asserts a refusal: exit 2, one `fresco: error:` line naming `what`.
fn assert_refused(cmd: Command, what: &[&str]) {
    let (code, err) = run_within(cmd, Duration::from_secs(30));
    assert_eq!(code, Some(2), "{err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(lines[0].starts_with("fresco: error: "), "{err}");
    for w in what {
        assert!(lines[0].contains(w), "no '{w}' in: {err}");
    }
}

fn scene_with(dir: &Path, edit: impl FnOnce(&mut serde_json::Value)) -> PathBuf {
    let (mut scene, bin) = minimal_scene();
    edit(&mut scene);
    write_scene(dir, &scene, &bin)
}

fn render(scene: &Path, out: &Path, args: &[&str]) -> Command {
    let mut cmd = fresco();
    cmd.arg("render")
        .arg(scene)
        .args(["--quiet", "-o"])
        .arg(out.join("f.####.exr"))
        .args(args);
    if !args.contains(&"--res") {
        cmd.args(["--res", "8x8"]);
    }
    cmd
}

fn assert_nothing_written(out: &Path) {
    assert!(!out.exists(), "{} was created", out.display());
}

#[test]
fn a_stage_range_beyond_the_limit_is_refused_without_allocating_it() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_with(dir.path(), |s| s["stage"]["endTimeCode"] = json!(1e12));
    let out = dir.path().join("out");
    let mut inspect = fresco();
    inspect.arg("inspect").arg(&scene);
    assert_refused(inspect, &["endTimeCode", "1000000", "--frames"]);
    assert_refused(render(&scene, &out, &[]), &["endTimeCode", "1000000"]);
    assert_nothing_written(&out);
}

#[test]
fn frame_numbers_that_would_wrap_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_with(dir.path(), |_| {});
    for frames in [
        "9223372036854775807",
        "-9223372036854775808-0",
        "1-9223372036854775807x2",
    ] {
        let mut inspect = fresco();
        inspect
            .arg("inspect")
            .arg(&scene)
            .arg(format!("--frames={frames}"));
        assert_refused(inspect, &["--frames", "2^53"]);
    }
    let mut inspect = fresco();
    inspect
        .arg("inspect")
        .arg(&scene)
        .args(["--frames", "1-2000000"]);
    assert_refused(inspect, &["--frames", "1000000"]);
}

#[test]
fn render_limits_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_with(dir.path(), |_| {});
    let out = dir.path().join("out");
    let cases: [(&[&str], &[&str]); 7] = [
        (
            &["--frames", "1", "--warmup", "100000000"],
            &["--warmup", "1000000"],
        ),
        (&["--frames", "1", "--warmup=-3"], &["--warmup"]),
        (&["--frames", "1", "--spp", "0"], &["--spp"]),
        (
            &["--frames", "1", "--spp", "2000000"],
            &["--spp", "1048576"],
        ),
        (&["--frames", "1", "--threads", "0"], &["--threads"]),
        (
            &["--frames", "1", "--threads", "100000"],
            &["--threads", "1024"],
        ),
        (
            &["--frames", "1", "--res", "32768x32768", "--spp", "128"],
            &["--res", "--spp"],
        ),
    ];
    for (args, what) in cases {
        assert_refused(render(&scene, &out, args), what);
        assert_nothing_written(&out);
    }
}

/// Peak resident memory of a running process, in kB.
fn peak_kb(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

#[test]
fn a_million_frames_stream_out_of_inspect_in_constant_memory() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_with(dir.path(), |_| {});
    let mut child = fresco()
        .arg("inspect")
        .arg(&scene)
        .args(["--frames", "1-1000000"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    // a watchdog: a run that never answers is killed, and then falls short
    let (done, watch) = std::sync::mpsc::channel::<()>();
    let watchdog = std::thread::spawn(move || {
        if watch.recv_timeout(Duration::from_secs(120)).is_err() {
            let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
        }
    });
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut frame_lines = 0_u64;
    let mut peak = 0;
    for line in lines.by_ref() {
        let line = line.unwrap();
        if line.trim_start().starts_with("frame ") {
            frame_lines += 1;
            // halfway through, the process is still writing: its peak so
            // far covers everything it allocated for the list
            if frame_lines == 500_000 {
                peak = peak_kb(pid);
            }
        }
    }
    let status = child.wait().unwrap();
    let _ = done.send(());
    watchdog.join().unwrap();
    assert!(status.success(), "inspect of 10^6 frames: {status}");
    assert_eq!(frame_lines, 1_000_000);
    // the scene is a few kB; a frame list held in memory is ~1 kB a frame
    assert!(peak > 0 && peak < 64 * 1024, "peak resident {peak} kB");
}

/// A PNG of a few dozen bytes whose header claims `w x h` RGB texels.
fn png_claiming(path: &Path, w: u32, h: u32) {
    let file = std::fs::File::create(path).unwrap();
    let mut enc = png::Encoder::new(file, 1, 1);
    enc.set_color(png::ColorType::Rgb);
    let mut header = enc.write_header().unwrap();
    header.write_image_data(&[0, 0, 0]).unwrap();
    header.finish().unwrap();
    // rewrite IHDR's width and height and its CRC (IHDR data at bytes 16..29)
    let mut bytes = std::fs::read(path).unwrap();
    bytes[16..20].copy_from_slice(&w.to_be_bytes());
    bytes[20..24].copy_from_slice(&h.to_be_bytes());
    let crc = crc32(&bytes[12..29]);
    bytes[29..33].copy_from_slice(&crc.to_be_bytes());
    std::fs::write(path, bytes).unwrap();
}

fn crc32(data: &[u8]) -> u32 {
    let mut crc = 0xffff_ffff_u32;
    for &b in data {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0xedb8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

#[test]
fn a_texture_whose_header_claims_a_huge_size_is_refused_before_decoding() {
    let dir = tempfile::tempdir().unwrap();
    let texture = dir.path().join("huge.png");
    png_claiming(&texture, 60000, 60000);
    assert!(std::fs::metadata(&texture).unwrap().len() < 200);
    let scene = scene_with(dir.path(), |s| {
        s["materials"][0]["diffuseTexture"] = json!({"file": "huge.png"});
    });
    let out = dir.path().join("out");
    assert_refused(
        render(&scene, &out, &["--frames", "1"]),
        &["huge.png", "60000x60000", "32768"],
    );
    assert_nothing_written(&out);
}

#[test]
fn expect_rules_over_a_long_frame_list_are_parsed_once_in_one_pass() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_with(dir.path(), |_| {});
    let expect = dir.path().join("expect.json");
    let rules = json!({"rules": [{"frames": "1-1000000", "max_nonfinite_pixels": 0}]});
    std::fs::write(&expect, rules.to_string()).unwrap();
    let out = dir.path().join("out");
    let mut cmd = render(&scene, &out, &["--frames", "1-3", "--no-preview"]);
    cmd.arg("--expect").arg(&expect);
    let (code, err) = run_within(cmd, Duration::from_secs(60));
    assert_eq!(code, Some(0), "{err}");
    assert!(out.join("f.0003.exr").is_file());
}
