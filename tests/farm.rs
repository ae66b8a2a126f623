//! `fresco farm`: a shot rendered in chunks on Dask distributed gives the
//! images of one uninterrupted render, survives a worker killed mid-chunk,
//! refuses bad input before writing anything; the OpenJD template passes
//! `openjd check` and runs chunks with `openjd run`.
//!
//! The clusters are real: a `dask scheduler` and `dask worker` processes from
//! the venv on free localhost ports, killed when the test ends.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::*;

const RES: &str = "32x18";

fn fresco() -> Command {
    Command::new(env!("CARGO_BIN_EXE_fresco"))
}

/// `fresco farm` over helico's frames 1-4 in chunks of 2 on the local
/// cluster, warmed by 4 frames; the caller adds the output and the rest.
fn farm_four_frames() -> Command {
    let mut cmd = fresco();
    cmd.args(["farm", shot("helico.usda").to_str().unwrap()])
        .args(["--frames", "1-4", "--res", RES, "--no-preview"])
        .args(["--chunk", "2", "--warmup", "4"]);
    cmd
}

fn venv_bin(name: &str) -> PathBuf {
    repo().join(".venv/bin").join(name)
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn text(out: &Output) -> String {
    format!(
        "exit {:?}\nstdout: {}\nstderr: {}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// A scheduler and workers on localhost; every process is killed on drop,
/// also when an assertion fails.
struct Cluster {
    address: String,
    scheduler: Child,
    workers: Vec<Child>,
}

impl Cluster {
    fn start(workers: usize, logs: &Path) -> Cluster {
        let port = free_port();
        let address = format!("tcp://127.0.0.1:{port}");
        let log = |name: &str| Stdio::from(std::fs::File::create(logs.join(name)).unwrap());
        let scheduler = Command::new(venv_bin("dask"))
            .args([
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                &port.to_string(),
            ])
            .arg("--no-dashboard")
            .stdout(log("scheduler.out"))
            .stderr(log("scheduler.err"))
            .spawn()
            .unwrap();
        let mut cluster = Cluster {
            address,
            scheduler,
            workers: Vec::new(),
        };
        for i in 0..workers {
            // no nanny: the worker is this process, so killing it loses the worker
            let w = Command::new(venv_bin("dask"))
                .args(["worker", &cluster.address, "--nthreads", "1", "--no-nanny"])
                .args([
                    "--host",
                    "127.0.0.1",
                    "--no-dashboard",
                    "--name",
                    &format!("w{i}"),
                ])
                .stdout(log(&format!("worker{i}.out")))
                .stderr(log(&format!("worker{i}.err")))
                .spawn()
                .unwrap();
            cluster.workers.push(w);
        }
        let ready = Command::new(venv_bin("python"))
            .args(["-c", "import sys; from distributed import Client; c = Client(sys.argv[1], timeout=60); c.wait_for_workers(int(sys.argv[2]), timeout=60); c.close()"])
            .args([&cluster.address, &workers.to_string()])
            .output()
            .unwrap();
        assert!(
            ready.status.success(),
            "cluster did not come up: {}",
            text(&ready)
        );
        cluster
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for c in self.workers.iter_mut().chain([&mut self.scheduler]) {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn frame(dir: &Path, name: &str, f: i64) -> PathBuf {
    dir.join(format!("{name}.{f:04}.exr"))
}

/// One uninterrupted `fresco render` of helico's `frames` into `dir/ref.####.exr`.
fn reference(dir: &Path, frames: &str) {
    let out = fresco()
        .args([
            "render",
            shot("helico.usda").to_str().unwrap(),
            "--frames",
            frames,
        ])
        .args(["--res", RES, "--quiet", "--no-preview", "--threads", "1"])
        .args(["-o", dir.join("ref.####.exr").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out));
}

fn farm(dir: &Path, name: &str, extra: &[&str]) -> Command {
    let mut cmd = fresco();
    cmd.args([
        "farm",
        shot("helico.usda").to_str().unwrap(),
        "--frames",
        "1-24",
    ])
    .args([
        "--res",
        RES,
        "--no-preview",
        "--chunk",
        "6",
        "--warmup",
        "24",
    ])
    .args(["-o", dir.join(format!("{name}.####.exr")).to_str().unwrap()])
    .args(extra);
    cmd
}

fn assert_frames_match_reference(dir: &Path, name: &str, frames: std::ops::RangeInclusive<i64>) {
    for f in frames {
        let p = frame(dir, name, f);
        assert!(
            p.with_extension("json").is_file(),
            "frame {f}: stats missing"
        );
        assert!(
            channels(&p) == channels(&frame(dir, "ref", f)),
            "frame {f} differs from the uninterrupted render"
        );
    }
}

fn summary(dir: &Path, name: &str) -> serde_json::Value {
    let p = dir.join(format!("{name}.summary.json"));
    serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap()
}

fn per_frame(s: &serde_json::Value) -> Vec<i64> {
    s["per_frame"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["frame"].as_i64().unwrap())
        .collect()
}

#[test]
fn four_chunks_on_two_workers_match_one_render_and_a_rerun_skips_them() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cluster = Cluster::start(2, d);
    reference(d, "1-24");
    let out = farm(d, "h", &["--scheduler", &cluster.address])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out));
    assert_frames_match_reference(d, "h", 1..=24);

    let s = summary(d, "h");
    assert_eq!(per_frame(&s), (1..=24).collect::<Vec<_>>());
    let rays: u64 = s["per_frame"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["rays_total"].as_u64().unwrap())
        .sum();
    assert_eq!(s["rays_total"].as_u64(), Some(rays));
    let chunks = s["farm"]["chunks"].as_array().unwrap();
    let frames: Vec<&str> = chunks
        .iter()
        .map(|c| c["frames"].as_str().unwrap())
        .collect();
    assert_eq!(frames, ["1-6", "7-12", "13-18", "19-24"]);
    let warmups: Vec<i64> = chunks
        .iter()
        .map(|c| c["warmup"].as_i64().unwrap())
        .collect();
    assert_eq!(
        warmups,
        [0, 6, 12, 18],
        "a warm-up never reaches before frame 1"
    );
    for c in chunks {
        assert_eq!(c["status"], "rendered", "{c}");
        assert_eq!(c["attempts"], 1, "{c}");
        let worker = c["worker"].as_str().unwrap();
        assert!(worker.starts_with("tcp://127.0.0.1:"), "{c}");
        assert_ne!(worker, cluster.address, "the scheduler rendered nothing");
    }
    // each chunk kept its own summary, none overwrote another's
    for c in ["0001-0006", "0007-0012", "0013-0018", "0019-0024"] {
        let p = d.join(format!("h.chunks/{c}.summary.json"));
        let chunk: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        assert_eq!(chunk["frames"], 6, "{}", p.display());
    }
    assert_eq!(s["params"]["width"], 32);

    // a second run finds every chunk written and renders nothing
    let modified = std::fs::metadata(frame(d, "h", 9))
        .unwrap()
        .modified()
        .unwrap();
    let again = farm(d, "h", &["--scheduler", &cluster.address])
        .output()
        .unwrap();
    assert!(again.status.success(), "{}", text(&again));
    assert!(
        String::from_utf8_lossy(&again.stderr).contains("4 of 4 chunks already written, skipped"),
        "{}",
        text(&again)
    );
    let s = summary(d, "h");
    assert_eq!(s["frames_skipped"].as_array().unwrap().len(), 24);
    assert!(per_frame(&s).is_empty());
    assert!(s["farm"]["chunks"]
        .as_array()
        .unwrap()
        .iter()
        .all(|c| c["status"] == "skipped"));
    assert_eq!(
        std::fs::metadata(frame(d, "h", 9))
            .unwrap()
            .modified()
            .unwrap(),
        modified
    );
}

#[test]
fn a_worker_killed_during_a_chunk_is_replaced_by_a_retry() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut cluster = Cluster::start(2, d);
    reference(d, "1-24");
    // the first attempt of chunk 7-12 stalls and names its process
    let mut run = farm(d, "h", &["--scheduler", &cluster.address])
        .env("FRESCO_FARM_TEST_STALL", "7")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stalled = d.join("h.chunks/0007-0012.stalled");
    let start = Instant::now();
    let pid = loop {
        if let Some(pid) = std::fs::read_to_string(&stalled)
            .ok()
            .and_then(|s| s.trim().parse::<u32>().ok())
        {
            break pid;
        }
        if start.elapsed() > Duration::from_secs(90) || run.try_wait().unwrap().is_some() {
            let _ = run.kill();
            panic!(
                "chunk 7-12 never stalled: {}",
                text(&run.wait_with_output().unwrap())
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let victim = cluster
        .workers
        .iter_mut()
        .find(|w| w.id() == pid)
        .expect("the stalled attempt runs in one of our workers");
    victim.kill().unwrap(); // SIGKILL: the worker is lost mid-chunk
    victim.wait().unwrap();
    let out = run.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", text(&out));
    assert_frames_match_reference(d, "h", 1..=24);

    let s = summary(d, "h");
    assert_eq!(per_frame(&s), (1..=24).collect::<Vec<_>>());
    let chunk = &s["farm"]["chunks"][1];
    assert_eq!(chunk["frames"], "7-12");
    assert_eq!(chunk["attempts"], 2, "{chunk}");
    assert_eq!(chunk["retries"], 1, "{chunk}");
    assert_eq!(chunk["attempt_log"][0]["outcome"], "lost", "{chunk}");
    assert_eq!(chunk["attempt_log"][1]["outcome"], "ok", "{chunk}");
    assert_ne!(
        chunk["attempt_log"][0]["worker"], chunk["attempt_log"][1]["worker"],
        "the retry ran on the surviving worker"
    );
    assert_eq!(s["farm"]["retries_total"], 1);
}

#[test]
fn the_openjd_template_checks_and_runs_two_chunks() {
    let template = repo().join("farm/fresco.openjd.yaml");
    let check = Command::new(venv_bin("openjd"))
        .arg("check")
        .arg(&template)
        .output()
        .unwrap();
    assert!(check.status.success(), "{}", text(&check));

    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    reference(d, "1-8");
    let param = |k: &str, v: &str| ["-p".to_string(), format!("{k}={v}")];
    let out = Command::new(venv_bin("openjd"))
        .arg("run")
        .arg(&template)
        .args(param("Shot", shot("helico.usda").to_str().unwrap()))
        .args(param("FirstFrame", "1"))
        .args(param("LastFrame", "8"))
        .args(param("ChunkSize", "4"))
        .args(param("Warmup", "4"))
        .args(param("Resolution", RES))
        .args(param("Threads", "1"))
        // the same pixels whatever the compression
        .args(param("ExrCompression", "rle"))
        .args(param(
            "OutputPattern",
            d.join("o.####.exr").to_str().unwrap(),
        ))
        .args(param("Fresco", env!("CARGO_BIN_EXE_fresco")))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out));
    let log = String::from_utf8_lossy(&out.stdout);
    assert!(log.contains("frames 1-4, warm-up 0"), "{log}");
    assert!(log.contains("frames 5-8, warm-up 4"), "{log}");
    assert_frames_match_reference(d, "o", 1..=8);
    for c in ["0001-0004", "0005-0008"] {
        assert!(
            d.join(format!("o.chunks/{c}.summary.json")).is_file(),
            "{c}"
        );
    }
    // the last step merged the shot's summary, every frame in it
    let s = summary(d, "o");
    assert_eq!(per_frame(&s), (1..=8).collect::<Vec<_>>());
    assert_eq!(s["frames_skipped"], serde_json::json!([]));
    let chunks: Vec<&str> = s["farm"]["chunks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["frames"].as_str().unwrap())
        .collect();
    assert_eq!(chunks, ["1-4", "5-8"]);
    assert_eq!(s["params"]["width"], 32);
}

/// Runs a farm command expected to fail on bad input: exit 2, one
/// `fresco farm: error:` line naming `what`, and `dir` as it was.
fn refused(dir: &Path, mut cmd: Command, what: &str) {
    let before = listing(dir);
    let start = Instant::now();
    let out = cmd.output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out));
    assert!(stderr.contains(what), "expected '{what}' in: {stderr}");
    assert!(!stderr.contains("Traceback"), "{stderr}");
    assert!(
        start.elapsed() < Duration::from_secs(60),
        "took {:?}",
        start.elapsed()
    );
    assert_eq!(listing(dir), before, "something was left behind: {stderr}");
}

fn listing(dir: &Path) -> Vec<PathBuf> {
    let mut all = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p.clone());
            }
            all.push(p);
        }
    }
    all.sort();
    all
}

#[test]
fn bad_input_is_refused_by_name_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("out");

    // nothing listens on a fresh free port
    let silent = format!("tcp://127.0.0.1:{}", free_port());
    let mut cmd = farm(
        &out,
        "h",
        &["--scheduler", &silent, "--connect-timeout", "3"],
    );
    refused(
        d,
        cmd,
        &format!("fresco farm: error: --scheduler {silent}: no scheduler answered within 3 s"),
    );

    cmd = fresco();
    cmd.args([
        "farm",
        shot("helico.usda").to_str().unwrap(),
        "--chunk",
        "0",
    ])
    .args(["-o", out.join("h.####.exr").to_str().unwrap()]);
    refused(
        d,
        cmd,
        "invalid value '0' for '--chunk <N>': a chunk is a whole number of frames, at least 1",
    );

    cmd = fresco();
    cmd.args([
        "farm",
        shot("helico.usda").to_str().unwrap(),
        "--frames",
        "20-30",
    ])
    .args([
        "--chunk",
        "4",
        "-o",
        out.join("h.####.exr").to_str().unwrap(),
    ]);
    refused(
        d,
        cmd,
        "--frames 20-30: outside the shot's frame range 1-24",
    );

    cmd = fresco();
    cmd.args([
        "farm",
        shot("helico.usda").to_str().unwrap(),
        "--frames",
        "1-24x2",
    ])
    .args([
        "--chunk",
        "4",
        "-o",
        out.join("h.####.exr").to_str().unwrap(),
    ]);
    refused(d, cmd, "needs one range A-B");

    // nothing to summarize yet
    cmd = farm(&out, "h", &["--summarize"]);
    refused(
        d,
        cmd,
        "--summarize: 24 frames are not written yet (1, 2, 3, 4, 5, 6, 7, 8, ...)",
    );

    // a file where the output folder should be
    let file = d.join("not_a_folder");
    std::fs::write(&file, "").unwrap();
    cmd = farm(&file.join("sub"), "h", &[]);
    refused(d, cmd, &format!("{} is not a folder", file.display()));

    // a Python without Dask (the system's, where it has none); a scene JSON
    // needs no usd-core to load
    let has_dask = Command::new("python3")
        .args(["-c", "import distributed"])
        .stderr(Stdio::null())
        .status()
        .map_or(true, |s| s.success());
    if !has_dask {
        let (scene, bin) = minimal_scene();
        let scenes = tempfile::tempdir().unwrap();
        let json = write_scene(scenes.path(), &scene, &bin);
        cmd = fresco();
        cmd.args(["farm", json.to_str().unwrap(), "--chunk", "2", "--res", RES])
            .args(["-o", out.join("m.####.exr").to_str().unwrap()])
            .env("FRESCO_PYTHON", "python3");
        refused(
            d,
            cmd,
            "has no 'distributed' (Dask); run tools/bootstrap.sh",
        );
    }

    // a read-only folder (root writes anywhere, so only where the test is not root)
    let locked = d.join("locked");
    std::fs::create_dir(&locked).unwrap();
    let mut perms = std::fs::metadata(&locked).unwrap().permissions();
    std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o555);
    std::fs::set_permissions(&locked, perms).unwrap();
    if std::fs::write(locked.join("probe"), "").is_err() {
        cmd = farm(&locked, "h", &[]);
        refused(d, cmd, "not writable");
    }
}

/// The embedded local cluster (no `--scheduler`), and `--expect` checked on
/// the merged summary: exit 1 naming every frame that breaks a rule, and
/// only those.
#[test]
fn expect_rules_are_checked_on_the_merged_summary_of_a_local_cluster() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let expect = d.join("expect.json");
    // no frame reuses more than all of its points: frames 3 and 4 must fail
    std::fs::write(
        &expect,
        r#"{ "rules": [ { "frames": "3-4", "min_reuse_ratio": 1.01 }, { "max_nonfinite_pixels": 0 } ] }"#,
    )
    .unwrap();
    let run = |name: &str, expect: &Path| {
        farm_four_frames()
            .args(["-o", d.join(format!("{name}.####.exr")).to_str().unwrap()])
            .arg("--expect")
            .arg(expect)
            .output()
            .unwrap()
    };
    let out = run("strict", &expect);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let failed: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("fresco farm: expectation failed: "))
        .collect();
    assert_eq!(failed.len(), 2, "{stderr}");
    assert!(failed[0].contains("frame 3: reuse ratio"), "{stderr}");
    assert!(failed[1].contains("frame 4: reuse ratio"), "{stderr}");
    let s = summary(d, "strict");
    assert_eq!(per_frame(&s), [1, 2, 3, 4]);
    assert_eq!(s["farm"]["scheduler"], "local");

    std::fs::write(&expect, r#"{ "rules": [ { "max_nonfinite_pixels": 0 } ] }"#).unwrap();
    let out = run("lenient", &expect);
    assert!(out.status.success(), "{}", text(&out));
}

/// A render that crashes is tried again (and the retry's frames are the
/// right ones); a render that exits 2, bad input, is not: retrying cannot
/// change its answer. The workers run a wrapper around fresco.
#[test]
fn a_crashed_chunk_is_retried_and_a_refused_one_is_not() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    reference(d, "1-4");
    let wrapper = |name: &str, body: &str| {
        let p = d.join(name);
        std::fs::write(&p, format!("#!/bin/sh\n{body}\n")).unwrap();
        let mut perms = std::fs::metadata(&p).unwrap().permissions();
        std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o755);
        std::fs::set_permissions(&p, perms).unwrap();
        p
    };
    // each chunk's first attempt crashes (exit 101, as a Rust panic does)
    let crash_once = wrapper(
        "crash_once",
        &format!(
            "marker=\"{}/crashed-$(echo \"$*\" | md5sum | cut -c1-8)\"\n\
             if [ ! -e \"$marker\" ]; then touch \"$marker\"; echo 'thread main panicked' >&2; exit 101; fi\n\
             exec '{}' \"$@\"",
            d.display(),
            env!("CARGO_BIN_EXE_fresco")
        ),
    );
    let refuse = wrapper(
        "refuse",
        "echo 'fresco: error: refused on purpose' >&2\nexit 2",
    );
    let run = |name: &str, binary: &Path| {
        farm_four_frames()
            .args([
                "--retries",
                "1",
                "--worker-binary",
                binary.to_str().unwrap(),
            ])
            .args(["-o", d.join(format!("{name}.####.exr")).to_str().unwrap()])
            .output()
            .unwrap()
    };
    let out = run("c", &crash_once);
    assert!(out.status.success(), "{}", text(&out));
    assert_frames_match_reference(d, "c", 1..=4);
    let s = summary(d, "c");
    for c in s["farm"]["chunks"].as_array().unwrap() {
        assert_eq!(c["attempts"], 2, "{c}");
        assert_eq!(c["attempt_log"][0]["outcome"], "failed", "{c}");
        assert_eq!(c["attempt_log"][0]["exit"], 101, "{c}");
        assert_eq!(c["attempt_log"][1]["outcome"], "ok", "{c}");
    }
    assert_eq!(s["farm"]["retries_total"], 2);

    let out = run("r", &refuse);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("fresco farm: error: frames 1-2: fresco: error: refused on purpose"),
        "{stderr}"
    );
    let s = summary(d, "r");
    for c in s["farm"]["chunks"].as_array().unwrap() {
        assert_eq!(c["attempts"], 1, "bad input is not retried: {c}");
        assert_eq!(c["status"], "failed", "{c}");
    }
}
