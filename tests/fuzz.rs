//! A mutation fuzzer for the parsers of untrusted input: the scene JSON
//! loader, `--frames` lists and `--expect` rules. Starting from valid inputs,
//! proptest-drawn mutations (byte edits, extreme numbers, values of another
//! type, removed or repeated keys) are fed to each parser, which must answer
//! with a value or an error, never a panic, and keep its own invariants.
//!
//! It runs for `FRESCO_FUZZ_SECONDS` seconds per target (default 2) inside
//! `cargo test --release`; set it higher for a longer search. A failure
//! prints the input that caused it; such inputs become the regression cases
//! at the end of this file.

mod common;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;
use std::time::{Duration, Instant};

use common::*;
use fresco::cli::expect::Expect;
use fresco::cli::frames::{FrameList, MAX_FRAMES};
use fresco::scene::import::load_json;
use proptest::prelude::*;
use proptest::strategy::ValueTree;
use proptest::test_runner::TestRunner;
use serde_json::{json, Value};

fn budget() -> Duration {
    let seconds = std::env::var("FRESCO_FUZZ_SECONDS")
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .unwrap_or(2.0);
    Duration::from_secs_f64(seconds)
}

/// Draws values of `strategy` and hands them to `check` until the budget is
/// spent; returns how many inputs were tried.
fn fuzz<S: Strategy>(strategy: S, mut check: impl FnMut(S::Value)) -> u64 {
    let mut runner = TestRunner::deterministic();
    let deadline = Instant::now() + budget();
    let mut tried = 0;
    while Instant::now() < deadline {
        let value = strategy.new_tree(&mut runner).unwrap().current();
        check(value);
        tried += 1;
    }
    tried
}

/// Numbers a loader must survive: edges of every numeric type it reads.
fn extreme_number() -> impl Strategy<Value = Value> {
    prop_oneof![
        Just(json!(0)),
        Just(json!(-1)),
        Just(json!(1e300)),
        Just(json!(-1e300)),
        Just(json!(5e-324)),
        Just(json!(u64::MAX)),
        Just(json!(i64::MIN)),
        Just(json!(u32::MAX)),
        Just(json!(4294967296_u64)),
        Just(json!(0.5)),
        any::<i64>().prop_map(|v| json!(v)),
        any::<f64>()
            .prop_filter("JSON numbers are finite", |v| v.is_finite())
            .prop_map(|v| json!(v)),
    ]
}

/// A value of any JSON type (the ones a field did not expect).
fn other_value() -> impl Strategy<Value = Value> {
    prop_oneof![
        Just(Value::Null),
        Just(json!(true)),
        Just(json!("")),
        Just(json!("x")),
        Just(json!([])),
        Just(json!({})),
        Just(json!([1.0, 2.0])),
        extreme_number(),
    ]
}

/// One structural edit of a JSON value: which node (by a walk index) and what
/// to do to it.
#[derive(Clone, Debug)]
enum Edit {
    Replace(usize, Value),
    Remove(usize),
    Duplicate(usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), other_value()).prop_map(|(i, v)| Edit::Replace(i, v)),
        any::<usize>().prop_map(Edit::Remove),
        any::<usize>().prop_map(Edit::Duplicate),
    ]
}

/// Every node of `v` in a fixed walk order, as JSON pointers.
fn pointers(v: &Value, at: String, out: &mut Vec<String>) {
    out.push(at.clone());
    match v {
        Value::Object(m) => m
            .iter()
            .for_each(|(k, c)| pointers(c, format!("{at}/{k}"), out)),
        Value::Array(a) => a
            .iter()
            .enumerate()
            .for_each(|(i, c)| pointers(c, format!("{at}/{i}"), out)),
        _ => {}
    }
}

fn apply(v: &mut Value, e: &Edit) {
    let mut all = Vec::new();
    pointers(v, String::new(), &mut all);
    let pick = |i: usize| all[i % all.len()].clone();
    match e {
        Edit::Replace(i, new) => {
            if let Some(node) = v.pointer_mut(&pick(*i)) {
                *node = new.clone();
            }
        }
        Edit::Remove(i) | Edit::Duplicate(i) => {
            let p = pick(*i);
            let Some((parent, key)) = p.rsplit_once('/') else {
                return;
            };
            let Some(node) = v.pointer_mut(parent) else {
                return;
            };
            match (node, e) {
                (Value::Object(m), Edit::Remove(_)) => {
                    m.remove(key);
                }
                (Value::Array(a), Edit::Remove(_)) => {
                    if let Ok(k) = key.parse::<usize>() {
                        a.remove(k);
                    }
                }
                (Value::Array(a), Edit::Duplicate(_)) => {
                    if let Ok(k) = key.parse::<usize>() {
                        let c = a[k].clone();
                        a.push(c);
                    }
                }
                _ => {}
            }
        }
    }
}

/// Byte-level edits of a text: (position, replacement bytes).
fn byte_edits() -> impl Strategy<Value = Vec<(usize, Vec<u8>)>> {
    prop::collection::vec(
        (any::<usize>(), prop::collection::vec(any::<u8>(), 0..3)),
        0..4,
    )
}

fn apply_bytes(text: &[u8], edits: &[(usize, Vec<u8>)]) -> Vec<u8> {
    let mut out = text.to_vec();
    for (at, bytes) in edits {
        let at = at % (out.len() + 1);
        let end = (at + 1).min(out.len());
        out.splice(at..end, bytes.iter().copied());
    }
    out
}

/// Loads `json` text with `bin` as the sidecar; a panic fails with the input.
fn load_scene(dir: &Path, json: &[u8], bin: &[u8]) {
    let path = dir.join("scene.json");
    std::fs::write(&path, json).unwrap();
    std::fs::write(dir.join("scene.bin"), bin).unwrap();
    let result = catch_unwind(AssertUnwindSafe(|| load_json(&path, &path).map(|_| ())));
    assert!(
        result.is_ok(),
        "the scene loader panicked on:\n{}",
        String::from_utf8_lossy(json)
    );
}

#[test]
fn scene_loader_answers_every_mutation() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, bin) = minimal_scene();
    let strategy = (
        prop::collection::vec(edit(), 1..4),
        byte_edits(),
        prop::collection::vec((any::<usize>(), any::<u8>()), 0..3),
    );
    let tried = fuzz(strategy, |(edits, text_edits, bin_edits)| {
        let mut value = scene.clone();
        edits.iter().for_each(|e| apply(&mut value, e));
        let text = serde_json::to_vec(&value).unwrap();
        let text = apply_bytes(&text, &text_edits);
        let mut bin = bin.clone();
        for (at, b) in &bin_edits {
            let n = bin.len();
            bin[at % n] = *b;
        }
        load_scene(dir.path(), &text, &bin);
    });
    assert!(tried > 0);
    eprintln!("scene loader: {tried} inputs");
}

fn spec_text() -> impl Strategy<Value = String> {
    let item = prop_oneof![
        any::<i64>().prop_map(|v| v.to_string()),
        (-30_i64..30).prop_map(|v| v.to_string()),
        Just(String::new()),
        Just("-".to_string()),
        Just("x".to_string()),
        Just("9223372036854775807".to_string()),
        Just("-9223372036854775808".to_string()),
        Just("9007199254740992".to_string()),
        Just("1000000".to_string()),
        "[0-9x, -]{0,6}",
    ];
    prop::collection::vec(
        (
            item.clone(),
            prop::option::of(item.clone()),
            prop::option::of(item),
        ),
        1..5,
    )
    .prop_map(|parts| {
        parts
            .into_iter()
            .map(|(a, b, s)| {
                let mut p = a;
                if let Some(b) = b {
                    p = format!("{p}-{b}");
                }
                if let Some(s) = s {
                    p = format!("{p}x{s}");
                }
                p
            })
            .collect::<Vec<_>>()
            .join(",")
    })
}

/// What a parsed frame list promises: within the limit, each frame once and
/// in range, and `contains` agreeing with iteration.
fn check_frame_list(spec: &str) {
    let parsed = catch_unwind(|| FrameList::parse(spec));
    let Ok(result) = parsed else {
        panic!("the frame parser panicked on {spec:?}");
    };
    let Ok(list) = result else {
        return;
    };
    assert!(list.listed() <= MAX_FRAMES, "{spec:?}");
    let frames: Vec<i64> = list.iter().collect();
    let mut unique = frames.clone();
    unique.sort_unstable();
    unique.dedup();
    assert_eq!(unique.len(), frames.len(), "{spec:?}: a frame given twice");
    assert_eq!(list.len(), frames.len(), "{spec:?}");
    assert!(frames.len() as u64 <= list.listed(), "{spec:?}");
    for f in frames.iter().take(1000) {
        assert!(
            list.contains(*f),
            "{spec:?}: {f} iterated but not contained"
        );
    }
}

#[test]
fn frame_lists_answer_every_mutation() {
    let tried = fuzz(spec_text(), |spec| check_frame_list(&spec));
    let tried_bytes = fuzz(("[-0-9x,]{1,12}", byte_edits()), |(spec, edits)| {
        let text = apply_bytes(spec.as_bytes(), &edits);
        check_frame_list(&String::from_utf8_lossy(&text));
    });
    eprintln!("frame lists: {} inputs", tried + tried_bytes);
}

#[test]
fn expect_rules_answer_every_mutation() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("expect.json");
    let rules = json!({"rules": [
        {"frames": "2-24", "min_reuse_ratio": 0.6, "max_shaded_fraction": 0.25},
        {"max_nonfinite_pixels": 0}
    ]});
    let strategy = (
        prop::collection::vec(edit(), 1..4),
        byte_edits(),
        spec_text(),
    );
    let tried = fuzz(strategy, |(edits, text_edits, spec)| {
        let mut value = rules.clone();
        value["rules"][0]["frames"] = json!(spec);
        edits.iter().for_each(|e| apply(&mut value, e));
        let text = apply_bytes(&serde_json::to_vec(&value).unwrap(), &text_edits);
        std::fs::write(&path, &text).unwrap();
        let result = catch_unwind(|| Expect::load(&path).map(|_| ()));
        assert!(
            result.is_ok(),
            "the --expect loader panicked on:\n{}",
            String::from_utf8_lossy(&text)
        );
    });
    eprintln!("expect rules: {tried} inputs");
}

/// Regression cases: frame lists that wrapped past i64::MAX and never ended,
/// or took quadratic time, in the parser before frame lists were ranges.
#[test]
fn regressions_frame_lists_that_never_ended() {
    let (done, finished) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for spec in [
            "9223372036854775807",
            "9223372036854775806-9223372036854775807",
            "-9223372036854775808-9223372036854775807",
            "1-9223372036854775807x9223372036854775807",
            "1-1000000",
            "1-500000,1-500000",
        ] {
            check_frame_list(spec);
        }
        done.send(()).unwrap();
    });
    finished
        .recv_timeout(Duration::from_secs(60))
        .expect("the frame parser did not answer within 60 s");
}
