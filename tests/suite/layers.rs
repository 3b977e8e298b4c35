//! The layer check: no module imports from a layer above its own, and no
//! two sibling modules import each other (directly or around a cycle).
//!
//! The layers are the table in src/lib.rs's crate doc (rows `//! | N |
//! `module`, ... |`), low to high. Every `crate::` / `$crate::` path in
//! src/ (in `use` lines and inline), and every `super::` path that names a
//! sibling module, is read as text and checked:
//! - a file of top-level module `a` may name `crate::b` only if `b`'s layer
//!   is at most `a`'s;
//! - among the second-level modules of one top-level module (say
//!   `render::tracer` and `render::motion`), the "names" graph has no cycle.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// The layer of each top-level module, from lib.rs's table.
fn layers() -> BTreeMap<String, usize> {
    let lib = std::fs::read_to_string(src().join("lib.rs")).unwrap();
    let mut out = BTreeMap::new();
    for line in lib.lines() {
        let Some(row) = line.strip_prefix("//! |") else {
            continue;
        };
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        let Ok(layer) = cells[0].parse::<usize>() else {
            continue;
        };
        for m in cells[1].split(',') {
            let m = m.trim().trim_matches('`');
            assert!(!m.is_empty(), "empty module name in lib.rs's layer table");
            out.insert(m.to_string(), layer);
        }
    }
    assert!(
        out.len() >= 10,
        "lib.rs's crate doc must hold the layer table (found {out:?})"
    );
    out
}

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The module path of a file below src/: `render/tracer.rs` ->
/// `["render", "tracer"]`, `accel/bvh/mod.rs` -> `["accel", "bvh"]`.
fn module_of(path: &Path) -> Vec<String> {
    let rel = path.strip_prefix(src()).unwrap();
    let mut parts: Vec<String> = rel
        .iter()
        .map(|c| c.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    if parts.last().is_some_and(|l| l == "mod") {
        parts.pop();
    }
    parts
}

/// The identifiers after each occurrence of `prefix` (`crate::` say) in
/// `code`: the first path segment and the second (or `""`), with `{a, b}`
/// groups after the prefix expanded.
fn paths_after(code: &str, prefix: &str) -> Vec<(String, String)> {
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect()
    };
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find(prefix) {
        let before = rest[..i].chars().last();
        rest = &rest[i + prefix.len()..];
        // `$crate::` counts, `foo_crate::` does not.
        if prefix == "crate::" && before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let first = ident(rest);
        if first.is_empty() {
            // `crate::{a, b::c}`
            if let Some(body) = rest.strip_prefix('{') {
                let end = body.find('}').unwrap_or(body.len());
                for item in body[..end].split(',') {
                    let item = item.trim();
                    let f = ident(item);
                    let s = item
                        .strip_prefix(f.as_str())
                        .and_then(|r| r.strip_prefix("::"))
                        .map(ident)
                        .unwrap_or_default();
                    if !f.is_empty() {
                        out.push((f, s));
                    }
                }
            }
            continue;
        }
        let after = &rest[first.len()..];
        let second = after.strip_prefix("::").map(ident).unwrap_or_default();
        out.push((first, second));
    }
    out
}

/// Code without `//` comments (doc links name modules freely).
fn strip_comments(s: &str) -> String {
    s.lines()
        .map(|l| match l.find("//") {
            Some(i) if !l[..i].contains('"') => &l[..i],
            _ => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn no_module_imports_from_a_layer_above_it() {
    let layers = layers();
    let mut files = Vec::new();
    rs_files(&src(), &mut files);
    files.sort();
    let mut bad = Vec::new();
    let mut checked = 0;
    for f in &files {
        let m = module_of(f);
        let top = &m[0];
        if top == "lib" || top == "main" {
            continue;
        }
        let Some(&own) = layers.get(top) else {
            bad.push(format!(
                "{}: top-level module `{top}` is not in lib.rs's layer table",
                f.display()
            ));
            continue;
        };
        let code = strip_comments(&std::fs::read_to_string(f).unwrap());
        for (first, _) in paths_after(&code, "crate::") {
            checked += 1;
            match layers.get(&first) {
                Some(&l) if l > own => bad.push(format!(
                    "{}: `{top}` (layer {own}) uses `crate::{first}` (layer {l})",
                    f.display()
                )),
                // Crate-root items: the error type, exported macros.
                None if ![
                    "Error",
                    "Result",
                    "dispatch",
                    "dispatch_built",
                    "named_enum",
                ]
                .contains(&first.as_str()) =>
                {
                    bad.push(format!(
                        "{}: `crate::{first}` is neither a layered module nor a root item",
                        f.display()
                    ))
                }
                _ => {}
            }
        }
    }
    assert!(
        checked > 100,
        "only {checked} crate paths found: is the parser broken?"
    );
    assert!(bad.is_empty(), "upward imports:\n{}", bad.join("\n"));
}

#[test]
fn sibling_modules_import_without_cycles() {
    let mut files = Vec::new();
    rs_files(&src(), &mut files);
    // (top, sub) -> the siblings it names
    let mut graph: BTreeMap<(String, String), BTreeSet<String>> = BTreeMap::new();
    let mut siblings: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in &files {
        let m = module_of(f);
        if m.len() >= 2 {
            siblings
                .entry(m[0].clone())
                .or_default()
                .insert(m[1].clone());
        }
    }
    for f in &files {
        let m = module_of(f);
        if m.len() < 2 {
            continue;
        }
        let (top, sub) = (m[0].clone(), m[1].clone());
        let code = strip_comments(&std::fs::read_to_string(f).unwrap());
        let sibs = &siblings[&top];
        let mut names: Vec<String> = paths_after(&code, "crate::")
            .into_iter()
            .filter(|(a, _)| *a == top)
            .map(|(_, b)| b)
            .collect();
        // `super::x` from a file directly under `top` names sibling `x`.
        if m.len() == 2 && !f.ends_with("mod.rs") {
            names.extend(paths_after(&code, "super::").into_iter().map(|(a, _)| a));
        }
        let e = graph.entry((top.clone(), sub.clone())).or_default();
        for n in names {
            if n != sub && sibs.contains(&n) {
                e.insert(n);
            }
        }
    }
    // Depth-first search for a cycle per top-level module.
    let mut cycles = Vec::new();
    for (top, subs) in &siblings {
        let next = |s: &String| -> Vec<String> {
            graph
                .get(&(top.clone(), s.clone()))
                .map(|x| x.iter().cloned().collect())
                .unwrap_or_default()
        };
        for start in subs {
            let mut stack = vec![(start.clone(), vec![start.clone()])];
            let mut seen = BTreeSet::new();
            while let Some((s, path)) = stack.pop() {
                for n in next(&s) {
                    if n == *start {
                        let mut c = path.clone();
                        c.push(n.clone());
                        cycles.push(format!("{top}: {}", c.join(" -> ")));
                    } else if seen.insert(n.clone()) {
                        let mut p = path.clone();
                        p.push(n.clone());
                        stack.push((n, p));
                    }
                }
            }
        }
    }
    assert!(
        cycles.is_empty(),
        "import cycles between sibling modules:\n{}",
        cycles.join("\n")
    );
}

/// clap is the command line's business: no module below `cli` derives or
/// names a clap type.
#[test]
fn clap_lives_in_cli_only() {
    let mut files = Vec::new();
    rs_files(&src(), &mut files);
    let bad: Vec<String> = files
        .iter()
        .filter(|f| {
            let m = module_of(f);
            m[0] != "cli" && m[0] != "main"
        })
        .filter(|f| strip_comments(&std::fs::read_to_string(f).unwrap()).contains("clap::"))
        .map(|f| f.display().to_string())
        .collect();
    assert!(bad.is_empty(), "clap outside src/cli: {bad:?}");
}

#[test]
fn the_parser_reads_paths_and_groups() {
    let p = paths_after(
        "use crate::{math::Ray, io};\nlet x = $crate::accel::registry::Built::Brute; not_crate::x",
        "crate::",
    );
    assert_eq!(
        p,
        vec![
            ("math".to_string(), "Ray".to_string()),
            ("io".to_string(), String::new()),
            ("accel".to_string(), "registry".to_string()),
        ]
    );
}
