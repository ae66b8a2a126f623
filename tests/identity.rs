//! Every mode's outputs on static, helico and car, frames 1-4, against
//! digests recorded by an earlier build: images, AOVs, previews and stats
//! (less their timings) must come out bit for bit the same.
//!
//! This guards changes that claim not to alter what a render computes
//! (module moves, parameter regrouping, deduplication). A change that does
//! alter the output on purpose records new digests with
//! `FRESCO_BLESS=1 cargo test --release --test identity` and says why in its
//! commit message. Digests are of the decoded EXR channels (by name), the PNG
//! bytes and the stats JSON with every timing field and the code version
//! (the build's git commit, different at every commit) removed.
//!
//! Bit-exact digests hold on one CPU model: on another, the same build can
//! differ in the last bits of a ray's hit (seen between two machines of one
//! cloud, in 328 of 513 outputs, the G-buffer normals included; pinning
//! Embree's ISA did not remove it). The digests therefore carry the
//! features of the CPU that recorded them (`cpu`); on another CPU the test
//! says so and checks instead that two renders on this machine agree bit for
//! bit (run-to-run determinism).

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use common::*;
use serde_json::Value;

const SHOTS: [&str; 3] = ["static", "helico", "car"];
const MODES: [&str; 3] = ["mis", "adaptive", "cached"];

fn golden_path() -> std::path::PathBuf {
    repo().join("tests/golden/identity.json")
}

/// FNV-1a, 64 bits: stable across toolchains (std's hashers are not promised to be).
fn fnv1a(bytes: impl IntoIterator<Item = u8>) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// Removes every timing field and the memory high-water mark (they differ
/// from run to run).
fn strip_timings(v: &mut Value) {
    match v {
        Value::Object(map) => {
            map.retain(|k, _| {
                !(k.starts_with("seconds") || k == "rays_per_second" || k == "peak_rss_bytes")
            });
            map.values_mut().for_each(strip_timings);
        }
        Value::Array(items) => items.iter_mut().for_each(strip_timings),
        _ => {}
    }
}

/// Digests of everything one render wrote into `dir`, keyed by `prefix/file[:channel]`.
fn digest_outputs(dir: &Path, prefix: &str, out: &mut BTreeMap<String, String>) {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    for path in files {
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let key = format!("{prefix}/{name}");
        match path.extension().and_then(|e| e.to_str()) {
            Some("exr") => {
                let exr = fresco::output::exr::read_channels(&path).unwrap();
                out.insert(
                    format!("{key}:size"),
                    format!("{}x{}", exr.width, exr.height),
                );
                for (channel, data) in &exr.channels {
                    let bits = data.iter().flat_map(|v| v.to_bits().to_le_bytes());
                    out.insert(format!("{key}:{channel}"), fnv1a(bits));
                }
            }
            Some("json") => {
                let mut v: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
                strip_timings(&mut v);
                if let Some(stats) = v.as_object_mut() {
                    stats.remove("version");
                }
                if name.ends_with(".summary.json") {
                    // the summary's parameter block is laid out as the code
                    // groups its settings; the frames it holds are compared
                    v = v["per_frame"].take();
                }
                out.insert(key, fnv1a(v.to_string().into_bytes()));
            }
            Some("png") => {
                out.insert(key, fnv1a(std::fs::read(&path).unwrap()));
            }
            _ => panic!("unexpected output {}", path.display()),
        }
    }
}

fn render_all() -> BTreeMap<String, String> {
    let tmp = tempfile::tempdir().unwrap();
    let mut digests = BTreeMap::new();
    for shot_name in SHOTS {
        for mode in MODES {
            let dir = tmp.path().join(format!("{shot_name}-{mode}"));
            std::fs::create_dir_all(&dir).unwrap();
            let out = Command::new(env!("CARGO_BIN_EXE_fresco"))
                .arg("render")
                .arg(shot(&format!("{shot_name}.usda")))
                .args(["--mode", mode, "--frames", "1-4", "--res", "80x45"])
                .args(["--spp", "4", "--quiet"])
                .arg("-o")
                .arg(dir.join("f.####.exr"))
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{shot_name} {mode}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            digest_outputs(&dir, &format!("{shot_name}/{mode}"), &mut digests);
        }
    }
    digests
}

/// The CPU's model and feature flags, as a digest (Linux; empty elsewhere).
fn cpu_fingerprint() -> String {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |name: &str| {
        info.lines()
            .find(|l| l.starts_with(name))
            .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
            .unwrap_or_default()
    };
    fnv1a(format!("{}|{}", field("model name"), field("flags")).into_bytes())
}

const CPU_KEY: &str = "cpu";

#[test]
fn every_mode_matches_the_recorded_digests() {
    let mut digests = render_all();
    if std::env::var_os("FRESCO_BLESS").is_some() {
        digests.insert(CPU_KEY.into(), cpu_fingerprint());
        std::fs::create_dir_all(golden_path().parent().unwrap()).unwrap();
        let text = serde_json::to_string_pretty(&digests).unwrap();
        std::fs::write(golden_path(), text + "\n").unwrap();
        return;
    }
    let mut recorded: BTreeMap<String, String> =
        serde_json::from_slice(&std::fs::read(golden_path()).expect("tests/golden/identity.json"))
            .unwrap();
    let recorded_cpu = recorded.remove(CPU_KEY).unwrap_or_default();
    if recorded_cpu != cpu_fingerprint() {
        eprintln!(
            "identity: the digests were recorded on another CPU ({recorded_cpu}, this one {}); \
             checking run-to-run determinism on this machine instead",
            cpu_fingerprint()
        );
        recorded = render_all();
    }
    let differ: Vec<String> = recorded
        .keys()
        .chain(digests.keys())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .filter(|k| recorded.get(*k) != digests.get(*k))
        .map(|k| {
            format!(
                "{k}: recorded {:?}, now {:?}",
                recorded.get(k),
                digests.get(k)
            )
        })
        .collect();
    assert!(
        differ.is_empty(),
        "{} of {} outputs differ from the recorded digests:\n{}",
        differ.len(),
        recorded.len(),
        differ.join("\n")
    );
}
