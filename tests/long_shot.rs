//! A long `cached` shot stays proportional to its image: helico_long (the
//! rotor spins for the whole shot under a still camera), frames 1-60 at
//! 96x54 through the command line, one process, its stats read back.
//!
//! The per-frame cost is checked on the work a frame does (rays traced,
//! points in the filter's reach), not its seconds: a timing is a benchmark
//! (README, "Long shots"), and the work is what grew with the cache before
//! it was thinned.

mod common;

use std::process::Command;

use common::*;
use serde_json::Value;

const FRAMES: usize = 60;

fn render(dir: &std::path::Path) -> Vec<Value> {
    let out = Command::new(env!("CARGO_BIN_EXE_fresco"))
        .args(["render", shot("helico_long.usda").to_str().unwrap()])
        .args([
            "--mode",
            "cached",
            "--res",
            "96x54",
            "--quiet",
            "--no-preview",
        ])
        .args(["--frames", &format!("1-{FRAMES}")])
        .arg("-o")
        .arg(dir.join("f.####.exr"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    (1..=FRAMES)
        .map(|f| {
            let text = std::fs::read_to_string(dir.join(format!("f.{f:04}.json"))).unwrap();
            serde_json::from_str(&text).unwrap()
        })
        .collect()
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = values.collect();
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn a_long_shot_keeps_its_cache_and_its_frame_cost_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let stats = render(dir.path());
    let cache = |s: &Value| s["sparse"]["cache"].clone();
    let number = |v: &Value| v.as_f64().unwrap();

    // the work of a frame does not grow: the last 24 frames within 1.1x of
    // frames 2-25 (rays traced, and the points the reconstruction reads)
    let early = |key: &dyn Fn(&Value) -> f64| mean(stats[1..25].iter().map(key));
    let late = |key: &dyn Fn(&Value) -> f64| mean(stats[FRAMES - 24..].iter().map(key));
    let rays = |s: &Value| number(&s["rays_total"]);
    let points = |s: &Value| {
        let sp = &s["sparse"];
        number(&sp["points_reused"]) + number(&sp["points_initial"]) + number(&sp["points_new"])
    };
    for (name, key) in [
        ("rays", &rays as &dyn Fn(&Value) -> f64),
        ("points", &points),
    ] {
        let (a, b) = (early(key), late(key));
        assert!(b <= 1.1 * a, "{name} per frame grew: {a} -> {b}");
    }

    // entries stay within twice the points the frame asks for, and the
    // thinning is what holds them there
    let mut thinned = 0.0;
    for s in &stats[10..] {
        let c = cache(s);
        let (entries, target) = (number(&c["entries"]), number(&c["target_points"]));
        assert!(
            entries <= 2.0 * target,
            "frame {}: {entries} entries for a target of {target}",
            s["frame"]
        );
        assert_eq!(
            number(&c["evicted_budget"]),
            0.0,
            "the default budget is ample"
        );
        thinned += number(&c["thinned"]);
    }
    assert!(thinned > 0.0, "nothing was thinned");

    // the rotor keeps moving: the cache is validated every frame, never held
    assert!(stats[1..]
        .iter()
        .all(|s| !cache(s)["unchanged_frame"].as_bool().unwrap()));

    // peak memory is reported and stops growing once the cache is full
    let peak = |s: &Value| number(&s["peak_rss_bytes"]);
    assert!(peak(&stats[0]) > 0.0);
    let (at_25, at_end) = (peak(&stats[24]), peak(&stats[FRAMES - 1]));
    assert!(
        at_end <= 1.05 * at_25,
        "peak memory grew from {at_25} to {at_end} bytes"
    );
}
