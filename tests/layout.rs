//! The module structure of both crates, read from the source: every import
//! of the library points down the layers of `docs/ARCHITECTURE.md`, no two
//! files of a folder import each other (directly or round a circle), the
//! bench crate has no circle either, and the library does not depend on the
//! bench's plotting.
//!
//! Imports are read as text (`crate::a::b`, `super::b`, and the first level
//! of `use ...::{a, b}` groups), outside comments. A folder's `mod.rs` is the
//! folder's face: its children may use what it declares, and it may use
//! theirs, without that counting as a circle.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The library's top-level modules, top layer first. A module may import
/// only modules of layers below its own (not its peers).
const LAYERS: &[&[&str]] = &[
    &["cli"],
    &["render"],
    &["cache", "reconstruct"],
    &["integrate"],
    &["sampling", "shading"],
    &["camera", "light", "material", "texture"],
    &["frequency", "math", "metrics", "output", "scene", "trace"],
];

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every `.rs` file below `dir`, as (module path, file), `mod.rs` and
/// `lib.rs`/`main.rs` standing for their folder.
fn modules(root: &Path) -> Vec<(Vec<String>, PathBuf)> {
    fn walk(dir: &Path, prefix: &[String], out: &mut Vec<(Vec<String>, PathBuf)>) {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        for path in entries {
            let name = path.file_stem().unwrap().to_string_lossy().to_string();
            if path.is_dir() {
                let mut p = prefix.to_vec();
                p.push(name);
                walk(&path, &p, out);
            } else if path.extension().is_some_and(|e| e == "rs") {
                let mut p = prefix.to_vec();
                if !matches!(name.as_str(), "mod" | "lib" | "main") {
                    p.push(name);
                }
                out.push((p, path));
            }
        }
    }
    let mut out = Vec::new();
    walk(root, &[], &mut out);
    out
}

/// Removes `#[cfg(test)] mod NAME { ... }` blocks (tests may reach across
/// the layers to build their inputs) and returns the names of test-only
/// child modules declared `#[cfg(test)] mod NAME;`.
fn without_tests(code: &str) -> (String, Vec<String>) {
    let mut out = String::with_capacity(code.len());
    let mut test_children = Vec::new();
    let mut rest = code;
    while let Some(k) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..k]);
        let after = rest[k + "#[cfg(test)]".len()..].trim_start();
        let decl = after.strip_prefix("pub ").unwrap_or(after);
        let Some(m) = decl.strip_prefix("mod ") else {
            rest = after;
            continue;
        };
        let name = ident_at(m.trim_start()).unwrap_or("").to_string();
        let tail = &m[m.find(|c| c == ';' || c == '{').unwrap_or(m.len())..];
        if let Some(t) = tail.strip_prefix(';') {
            test_children.push(name);
            rest = t;
        } else {
            let mut depth = 0;
            let mut end = tail.len();
            for (i, c) in tail.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' => {
                        depth -= 1;
                        if depth == 0 {
                            end = i + 1;
                            break;
                        }
                    }
                    _ => {}
                }
            }
            rest = &tail[end..];
        }
    }
    out.push_str(rest);
    (out, test_children)
}

/// The source without comments and string literals.
fn code_of(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let b = text.as_bytes();
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
            i += 2;
            while i + 1 < b.len() && !(b[i] == b'*' && b[i + 1] == b'/') {
                i += 1;
            }
            i += 2;
        } else if b[i] == b'"' {
            i += 1;
            while i < b.len() && b[i] != b'"' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            i += 1;
        } else {
            out.push(b[i] as char);
            i += 1;
        }
    }
    out
}

fn ident_at(s: &str) -> Option<&str> {
    let end = s
        .find(|c: char| !(c.is_alphanumeric() || c == '_'))
        .unwrap_or(s.len());
    (end > 0).then(|| &s[..end])
}

/// The paths a file refers to, each as written after `crate::` or
/// `super::` (segments), with how many `super` levels it climbs (None:
/// from the crate root).
fn references(code: &str) -> Vec<(Option<usize>, Vec<String>)> {
    let mut out = Vec::new();
    for anchor in ["crate::", "super::"] {
        let mut from = 0;
        while let Some(k) = code[from..].find(anchor) {
            let start = from + k;
            from = start + anchor.len();
            let before = code[..start].chars().last();
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                continue;
            }
            let mut rest = &code[from..];
            let mut ups = None;
            if anchor == "super::" {
                let mut n = 1;
                while let Some(r) = rest.strip_prefix("super::") {
                    n += 1;
                    rest = r;
                }
                ups = Some(n);
            }
            for path in expand(rest) {
                out.push((ups, path));
            }
        }
    }
    out
}

/// `a::b::{c, d::e}` -> [a, b, c], [a, b, d] (the first segment of each
/// group member is enough to name a file).
fn expand(rest: &str) -> Vec<Vec<String>> {
    let mut segs = Vec::new();
    let mut s = rest;
    loop {
        if let Some(inner) = s.strip_prefix('{') {
            let mut depth = 1;
            let mut end = 0;
            for (i, c) in inner.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    _ => {}
                }
                if depth == 0 {
                    end = i;
                    break;
                }
            }
            let group = &inner[..end];
            let mut items = Vec::new();
            let (mut depth, mut last) = (0, 0);
            for (i, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        items.push(&group[last..i]);
                        last = i + 1;
                    }
                    _ => {}
                }
            }
            items.push(&group[last..]);
            let mut out = Vec::new();
            for item in items {
                let item = item.trim();
                for tail in expand(item) {
                    let mut p = segs.clone();
                    p.extend(tail);
                    out.push(p);
                }
            }
            return out;
        }
        let Some(id) = ident_at(s) else {
            return vec![segs];
        };
        if id == "self" {
            return vec![segs];
        }
        segs.push(id.to_string());
        s = &s[id.len()..];
        match s.strip_prefix("::") {
            Some(r) => s = r,
            None => return vec![segs],
        }
    }
}

/// Import edges between modules of one crate: (from, to), both module paths.
fn edges(src: &Path) -> Vec<(Vec<String>, Vec<String>)> {
    let mut mods = modules(src);
    // test-only modules are left out with the tests they serve
    let mut test_only = BTreeSet::new();
    for (module, file) in &mods {
        let (_, children) = without_tests(&code_of(&std::fs::read_to_string(file).unwrap()));
        let is_face = file
            .file_name()
            .is_some_and(|n| n == "mod.rs" || n == "lib.rs" || n == "main.rs");
        let parent = if is_face {
            module.clone()
        } else {
            module[..module.len() - 1].to_vec()
        };
        for c in children {
            let mut m = parent.clone();
            m.push(c);
            test_only.insert(m);
        }
    }
    mods.retain(|(m, _)| !test_only.iter().any(|t| m.starts_with(t)));
    let known: BTreeSet<Vec<String>> = mods.iter().map(|(m, _)| m.clone()).collect();
    let mut out = Vec::new();
    for (module, file) in &mods {
        let is_face = file
            .file_name()
            .is_some_and(|n| n == "mod.rs" || n == "lib.rs" || n == "main.rs");
        // the module `super` is relative to
        let base: Vec<String> = if is_face {
            module.clone()
        } else {
            module[..module.len() - 1].to_vec()
        };
        let (code, _) = without_tests(&code_of(&std::fs::read_to_string(file).unwrap()));
        for (ups, path) in references(&code) {
            let mut target = match ups {
                None => Vec::new(),
                Some(n) => base[..base.len().saturating_sub(n - 1)].to_vec(),
            };
            // the longest prefix of the path that is a module of its own
            let mut best = target.clone();
            for seg in path {
                target.push(seg);
                if known.contains(&target) {
                    best = target.clone();
                } else {
                    break;
                }
            }
            if &best != module {
                out.push((module.clone(), best));
            }
        }
    }
    out
}

/// The circles among the children of each folder (a folder's own items,
/// its face, take part in none).
fn circles(edges: &[(Vec<String>, Vec<String>)]) -> Vec<String> {
    let mut graph: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    for (a, b) in edges {
        let common = a.iter().zip(b).take_while(|(x, y)| x == y).count();
        if common == a.len() || common == b.len() {
            continue; // one contains the other: a face
        }
        let node = |m: &[String]| m[..common + 1].to_vec();
        graph.entry(node(a)).or_default().insert(node(b));
    }
    let mut found = Vec::new();
    let nodes: Vec<Vec<String>> = graph.keys().cloned().collect();
    for start in &nodes {
        // a path back to `start`
        let mut stack = vec![(start.clone(), vec![start.clone()])];
        let mut seen = BTreeSet::new();
        while let Some((n, path)) = stack.pop() {
            for next in graph.get(&n).into_iter().flatten() {
                if next == start {
                    let names: Vec<String> = path.iter().map(|m| m.join("::")).collect();
                    found.push(format!("{} -> {}", names.join(" -> "), start.join("::")));
                } else if seen.insert(next.clone()) {
                    let mut p = path.clone();
                    p.push(next.clone());
                    stack.push((next.clone(), p));
                }
            }
        }
    }
    found.sort();
    found.dedup();
    found
}

#[test]
fn library_imports_point_down_the_layers() {
    let rank = |m: &str| LAYERS.iter().position(|layer| layer.contains(&m));
    let mut wrong = BTreeSet::new();
    let mut unlisted = BTreeSet::new();
    for (a, b) in edges(&repo().join("src")) {
        let (Some(top_a), Some(top_b)) = (a.first(), b.first()) else {
            continue;
        };
        if top_a == top_b {
            continue;
        }
        match (rank(top_a), rank(top_b)) {
            (Some(ra), Some(rb)) if rb > ra => {}
            (Some(_), Some(_)) => {
                wrong.insert(format!("{} imports {}", a.join("::"), b.join("::")));
            }
            _ => {
                unlisted.insert(format!("{top_a} or {top_b}"));
            }
        }
    }
    assert!(
        unlisted.is_empty(),
        "modules missing from LAYERS (and docs/ARCHITECTURE.md): {unlisted:?}"
    );
    assert!(
        wrong.is_empty(),
        "imports that run sideways or up the layers:\n{}",
        wrong.into_iter().collect::<Vec<_>>().join("\n")
    );
}

#[test]
fn no_two_files_of_a_folder_import_each_other() {
    let found = circles(&edges(&repo().join("src")));
    assert!(
        found.is_empty(),
        "circles in the library:\n{}",
        found.join("\n")
    );
}

#[test]
fn the_bench_crate_has_no_circle() {
    let found = circles(&edges(&repo().join("fresco-bench/src")));
    assert!(
        found.is_empty(),
        "circles in the bench:\n{}",
        found.join("\n")
    );
}

#[test]
fn the_library_does_not_build_the_plotting() {
    let out = std::process::Command::new(env!("CARGO"))
        .args(["tree", "--offline", "-p", "fresco", "-e", "normal,build"])
        .args(["--prefix", "none", "--format", "{p}"])
        .current_dir(repo())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let tree = String::from_utf8_lossy(&out.stdout);
    assert!(
        tree.contains("embree4-sys"),
        "unexpected cargo tree:\n{tree}"
    );
    let plotting: Vec<&str> = tree.lines().filter(|l| l.starts_with("plotters")).collect();
    assert!(plotting.is_empty(), "the library depends on {plotting:?}");
}

#[test]
fn the_reader_sees_the_checks_work() {
    // the circle finder finds a planted circle, and a face is not one
    let e = |a: &str, b: &str| {
        (
            a.split("::").map(String::from).collect::<Vec<_>>(),
            b.split("::").map(String::from).collect::<Vec<_>>(),
        )
    };
    assert_eq!(
        circles(&[e("render::a", "render::b"), e("render::b", "render::a")]).len(),
        2
    );
    assert!(circles(&[e("render", "render::a"), e("render::a", "render")]).is_empty());
    let refs = references("use super::{gbuffer::{self, GBuffer}, world::World};");
    let path = |p: &[&str]| (Some(1), p.iter().map(|s| s.to_string()).collect::<Vec<_>>());
    assert_eq!(
        refs,
        vec![
            path(&["gbuffer"]),
            path(&["gbuffer", "GBuffer"]),
            path(&["world", "World"])
        ]
    );
    let (code, children) = without_tests(
        "use a;\n#[cfg(test)]\nmod tests { use crate::x; }\n#[cfg(test)] pub mod chi2;",
    );
    assert_eq!(code.trim(), "use a;");
    assert_eq!(children, vec!["chi2".to_string()]);
}
