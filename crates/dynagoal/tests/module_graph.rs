//! The binary's modules import each other in no circle (ARCHITECTURE.md, "Layers"): a command
//! that two others need lives below both (`commands/cells.rs`, `numbers.rs`), so that each
//! module can be read with only what is below it. The learn crate has the full layering check
//! (crates/learn/tests/layering.rs); here every top-level module and every `commands/` module is
//! one node, and an edge is any `crate::x` or (in `commands/`) `super::x` path outside test code.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The text before the first `#[cfg(test)]`: test modules sit at the end of our files and may
/// import whatever they need.
fn without_tests(text: &str) -> &str {
    text.split("#[cfg(test)]").next().unwrap_or(text)
}

/// Identifiers following `prefix` in `code` (`crate::commands::train` with prefix `crate::`
/// gives `commands`).
fn names_after<'a>(code: &'a str, prefix: &str) -> Vec<&'a str> {
    code.match_indices(prefix)
        .filter(|(at, _)| {
            // `super::` inside `crate::a::super::` does not occur; but skip `xsuper::`.
            code[..*at]
                .chars()
                .last()
                .is_none_or(|c| !(c.is_alphanumeric() || c == '_'))
        })
        .map(|(at, _)| {
            let rest = &code[at + prefix.len()..];
            let end = rest
                .find(|c: char| !(c.is_alphanumeric() || c == '_'))
                .unwrap_or(rest.len());
            &rest[..end]
        })
        .filter(|name| !name.is_empty())
        .collect()
}

/// Node -> the nodes it imports.
fn graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut visit = |path: &Path, node: String, in_commands: bool| {
        let text = std::fs::read_to_string(path).unwrap();
        let code: String = without_tests(&text)
            .lines()
            .filter(|line| !line.trim_start().starts_with("//"))
            .collect::<Vec<_>>()
            .join("\n");
        let mut targets = BTreeSet::new();
        for name in names_after(&code, "crate::") {
            if name == "commands" {
                for command in names_after(&code, "crate::commands::") {
                    targets.insert(format!("commands::{command}"));
                }
            } else {
                targets.insert(name.to_string());
            }
        }
        if in_commands {
            for name in names_after(&code, "super::") {
                targets.insert(format!("commands::{name}"));
            }
        }
        targets.remove(&node);
        edges.entry(node).or_default().extend(targets);
    };
    for entry in std::fs::read_dir(src).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "rs") {
            let stem = path.file_stem().unwrap().to_string_lossy().to_string();
            if stem != "main" {
                visit(&path, stem, false);
            }
        }
    }
    for entry in std::fs::read_dir(src.join("commands")).unwrap() {
        let path = entry.unwrap().path();
        let stem = path.file_stem().unwrap().to_string_lossy().to_string();
        if path.extension().is_some_and(|e| e == "rs") && stem != "mod" {
            visit(&path, format!("commands::{stem}"), true);
        }
    }
    edges
}

/// A circle through the graph, if there is one (depth-first search).
fn find_circle(edges: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        edges: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(at) = path.iter().position(|n| n == node) {
            let mut circle = path[at..].to_vec();
            circle.push(node.to_string());
            return Some(circle);
        }
        if done.contains(node) {
            return None;
        }
        path.push(node.to_string());
        for next in edges.get(node).into_iter().flatten() {
            if let Some(circle) = visit(next, edges, path, done) {
                return Some(circle);
            }
        }
        path.pop();
        done.insert(node.to_string());
        None
    }
    let mut done = BTreeSet::new();
    edges
        .keys()
        .find_map(|node| visit(node, edges, &mut Vec::new(), &mut done))
}

#[test]
fn the_binary_modules_import_each_other_in_no_circle() {
    let edges = graph(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src"));
    assert!(
        edges.contains_key("commands::sweep")
            && edges["commands::sweep"].contains("commands::slurm"),
        "the graph reads the sources: {edges:?}"
    );
    if let Some(circle) = find_circle(&edges) {
        panic!(
            "modules import each other in a circle: {}; move what both need below them",
            circle.join(" -> ")
        );
    }
}

#[test]
fn a_circle_is_found() {
    let edges: BTreeMap<String, BTreeSet<String>> = [
        ("a", vec!["b"]),
        ("b", vec!["c"]),
        ("c", vec!["a"]),
        ("d", vec!["a"]),
    ]
    .into_iter()
    .map(|(node, to)| (node.to_string(), to.into_iter().map(String::from).collect()))
    .collect();
    let circle = find_circle(&edges).unwrap();
    assert_eq!(circle.first(), circle.last());
    assert_eq!(circle.len(), 4, "{circle:?}");
    let mut acyclic = edges.clone();
    acyclic.get_mut("c").unwrap().clear();
    assert_eq!(find_circle(&acyclic), None);
}
