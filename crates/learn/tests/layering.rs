//! The learn crate's layering, checked from its source: every module imports only from its own
//! layer or the layers below it (ARCHITECTURE.md, "Layers"), no modules import each other in a
//! circle, and the seams (the agent and the goal-proposer seam) import neither the config, the
//! registry, the checkpoint, the training loop nor any implementation behind them.
//!
//! What counts as an import: every `crate::`, `super::` and `self::` path in the code (in `use`
//! declarations and inline), and paths through a module's own child modules (`pub use
//! buffer::ReplayBuffer`). Test code (`#[cfg(test)]` modules, inline or in files) is left out:
//! a test may build whatever it needs. A private child module (`mod bf16;`) is part of its
//! parent's unit (the files of one component, such as the two halves of the AMX kernel, may use
//! each other); public modules are units of their own.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The layers, bottom first. A module belongs to the entry that is the longest prefix of its
/// path; a unit may import from its own layer (if no circle results) and from the layers below.
const LAYERS: &[&[&str]] = &[
    &[
        "nn",
        "normalizer",
        "replay",
        "tqc",
        "tensor_file",
        "metrics",
        "tensorboard",
        "fs",
        "state",
    ],
    &["policy"],
    &["agent", "curriculum", "progress", "evaluation", "coverage"],
    &["ddpg", "sac", "curriculum::mega", "curriculum::ddf"],
    &["checkpoint"],
    &["config"],
    &["registry"],
    &["train"],
];

/// The seams, and what they must never import (implementations sit above them and the layers
/// that name every implementation above those).
const SEAMS: &[&str] = &["agent", "curriculum"];
const NOT_FOR_SEAMS: &[&str] = &[
    "config",
    "registry",
    "checkpoint",
    "train",
    "ddpg",
    "sac",
    "curriculum::mega",
    "curriculum::ddf",
];

/// One source file: its module path (`curriculum::mega`; empty for the crate root) and text.
struct Source {
    module: String,
    text: String,
}

/// What the sources say: each module's unit and the imports between units.
#[derive(Debug, Default)]
struct Graph {
    /// Every non-test module, by path, with its unit.
    units: BTreeMap<String, String>,
    /// unit -> units it imports, with one example path for messages.
    edges: BTreeMap<String, BTreeMap<String, String>>,
}

/// Code with comments removed and string and char literals emptied, so that neither can look
/// like a path.
fn code_only(text: &str) -> String {
    let chars: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let next = chars.get(i + 1).copied();
        if c == '/' && next == Some('/') {
            while i < chars.len() && chars[i] != '\n' {
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            let mut depth = 0;
            while i < chars.len() {
                if chars[i] == '/' && chars.get(i + 1) == Some(&'*') {
                    depth += 1;
                    i += 2;
                } else if chars[i] == '*' && chars.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
            out.push(' ');
        } else if c == 'r'
            && (next == Some('"') || next == Some('#'))
            && !ident_char_before(&chars, i)
        {
            // A raw string: r"..." or r#"..."#.
            let mut j = i + 1;
            let mut hashes = 0;
            while chars.get(j) == Some(&'#') {
                hashes += 1;
                j += 1;
            }
            if chars.get(j) != Some(&'"') {
                out.push(c);
                i += 1;
                continue;
            }
            j += 1;
            loop {
                if j >= chars.len() {
                    break;
                }
                if chars[j] == '"' && (0..hashes).all(|k| chars.get(j + 1 + k) == Some(&'#')) {
                    j += 1 + hashes;
                    break;
                }
                j += 1;
            }
            out.push_str("\"\"");
            i = j;
        } else if c == '"' {
            i += 1;
            while i < chars.len() && chars[i] != '"' {
                i += if chars[i] == '\\' { 2 } else { 1 };
            }
            i += 1;
            out.push_str("\"\"");
        } else if c == '\'' {
            // A char literal ('x', '\n', '\u{..}'), or a lifetime, which is kept.
            if next == Some('\\') {
                i += 2;
                while i < chars.len() && chars[i] != '\'' {
                    i += 1;
                }
                i += 1;
                out.push_str("' '");
            } else if chars.get(i + 2) == Some(&'\'') {
                i += 3;
                out.push_str("' '");
            } else {
                out.push(c);
                i += 1;
            }
        } else {
            out.push(c);
            i += 1;
        }
    }
    out
}

fn ident_char_before(chars: &[char], i: usize) -> bool {
    i > 0 && (chars[i - 1].is_alphanumeric() || chars[i - 1] == '_')
}

#[derive(Debug, Clone, PartialEq)]
enum Token {
    Ident(String),
    PathSeparator,
    Open,
    Close,
    Comma,
    Semicolon,
    Other(char),
}

fn tokens(code: &str) -> Vec<Token> {
    let chars: Vec<char> = code.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        if c.is_alphabetic() || c == '_' {
            let start = i;
            while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                i += 1;
            }
            out.push(Token::Ident(chars[start..i].iter().collect()));
            continue;
        }
        match c {
            ':' if chars.get(i + 1) == Some(&':') => {
                out.push(Token::PathSeparator);
                i += 1;
            }
            '{' => out.push(Token::Open),
            '}' => out.push(Token::Close),
            ',' => out.push(Token::Comma),
            ';' => out.push(Token::Semicolon),
            c if c.is_whitespace() => {}
            c => out.push(Token::Other(c)),
        }
        i += 1;
    }
    out
}

/// Removes `#[cfg(test)]` inline modules; returns the rest and the names of test-only child
/// modules declared as files (`#[cfg(test)] mod tests;`).
fn without_test_modules(tokens: Vec<Token>) -> (Vec<Token>, BTreeSet<String>) {
    let mut kept = Vec::with_capacity(tokens.len());
    let mut test_files = BTreeSet::new();
    let mut i = 0;
    let is = |i: usize, token: Token| tokens.get(i) == Some(&token);
    let ident = |i: usize, name: &str| tokens.get(i) == Some(&Token::Ident(name.into()));
    while i < tokens.len() {
        // `# [ cfg ( test ) ]`, then possibly `pub`, then `mod NAME` and `{` or `;`.
        let cfg_test = is(i, Token::Other('#'))
            && is(i + 1, Token::Other('['))
            && ident(i + 2, "cfg")
            && is(i + 3, Token::Other('('))
            && ident(i + 4, "test")
            && is(i + 5, Token::Other(')'))
            && is(i + 6, Token::Other(']'));
        if cfg_test {
            let mut j = i + 7;
            if ident(j, "pub") {
                j += 1;
            }
            if ident(j, "mod")
                && let Some(Token::Ident(name)) = tokens.get(j + 1)
            {
                if is(j + 2, Token::Semicolon) {
                    test_files.insert(name.clone());
                    i = j + 3;
                    continue;
                }
                if is(j + 2, Token::Open) {
                    let mut depth = 0;
                    let mut k = j + 2;
                    while k < tokens.len() {
                        match tokens[k] {
                            Token::Open => depth += 1,
                            Token::Close => {
                                depth -= 1;
                                if depth == 0 {
                                    break;
                                }
                            }
                            _ => {}
                        }
                        k += 1;
                    }
                    i = k + 1;
                    continue;
                }
            }
        }
        kept.push(tokens[i].clone());
        i += 1;
    }
    (kept, test_files)
}

/// Child modules declared in `tokens` (`mod x;`), each with whether it is public.
fn child_modules(tokens: &[Token]) -> BTreeMap<String, bool> {
    let mut children = BTreeMap::new();
    for (i, token) in tokens.iter().enumerate() {
        if *token == Token::Ident("mod".into())
            && let (Some(Token::Ident(name)), Some(Token::Semicolon)) =
                (tokens.get(i + 1), tokens.get(i + 2))
        {
            // `pub mod` or `pub(crate) mod`: public to the crate, a unit of its own.
            let public = (i >= 1 && tokens[i - 1] == Token::Ident("pub".into()))
                || (i >= 4
                    && tokens[i - 4] == Token::Ident("pub".into())
                    && tokens[i - 3] == Token::Other('('));
            children.insert(name.clone(), public);
        }
    }
    children
}

/// The paths starting at `tokens[start]` (an identifier): `a::b::c`, or every path of a group
/// `a::{b, c::{d, self}}`. Returns them and the index after the last token read.
fn paths_at(tokens: &[Token], start: usize) -> (Vec<Vec<String>>, usize) {
    let mut prefix = Vec::new();
    let mut i = start;
    loop {
        match tokens.get(i) {
            Some(Token::Ident(name)) => prefix.push(name.clone()),
            Some(Token::Other('*')) => return (vec![prefix], i + 1),
            _ => return (vec![prefix], i),
        }
        if tokens.get(i + 1) != Some(&Token::PathSeparator) {
            return (vec![prefix], i + 1);
        }
        i += 2;
        if tokens.get(i) == Some(&Token::Open) {
            let mut paths = Vec::new();
            i += 1;
            while i < tokens.len() && tokens[i] != Token::Close {
                if let Token::Ident(_) = tokens[i] {
                    let (inner, next) = paths_at(tokens, i);
                    for path in inner {
                        let mut full = prefix.clone();
                        if path.first().map(String::as_str) != Some("self") {
                            full.extend(path);
                        }
                        paths.push(full);
                    }
                    i = next;
                } else {
                    i += 1;
                }
            }
            return (paths, i + 1);
        }
    }
}

fn parent(module: &str) -> String {
    module
        .rsplit_once("::")
        .map_or(String::new(), |(parent, _)| parent.to_string())
}

fn join(base: &str, rest: &[String]) -> Vec<String> {
    base.split("::")
        .filter(|segment| !segment.is_empty())
        .map(String::from)
        .chain(rest.iter().cloned())
        .collect()
}

/// Every import of `module` (already freed of test code), as absolute paths.
fn imports(module: &str, tokens: &[Token], children: &BTreeMap<String, bool>) -> Vec<Vec<String>> {
    let mut found = Vec::new();
    let mut i = 0;
    while i < tokens.len() {
        let after_separator = i > 0 && tokens[i - 1] == Token::PathSeparator;
        let starts_path = tokens.get(i + 1) == Some(&Token::PathSeparator) && !after_separator;
        if let (Token::Ident(first), true) = (&tokens[i], starts_path) {
            let base = match first.as_str() {
                "crate" => Some(String::new()),
                "super" => Some(parent(module)),
                "self" => Some(module.to_string()),
                child if children.contains_key(child) => Some(module.to_string()),
                _ => None,
            };
            if let Some(base) = base {
                let (paths, next) = paths_at(tokens, i);
                for path in paths {
                    let relative = match first.as_str() {
                        "crate" | "super" | "self" => &path[1..],
                        _ => &path[..],
                    };
                    found.push(join(&base, relative));
                }
                i = next;
                continue;
            }
        }
        i += 1;
    }
    found
}

impl Graph {
    fn build(sources: &[Source]) -> Self {
        let mut parsed = BTreeMap::new();
        let mut visibility: BTreeMap<String, bool> = BTreeMap::new();
        let mut test_modules = BTreeSet::new();
        for source in sources {
            let (tokens, test_files) = without_test_modules(tokens(&code_only(&source.text)));
            let children = child_modules(&tokens);
            let child_path = |name: &str| {
                if source.module.is_empty() {
                    name.to_string()
                } else {
                    format!("{}::{name}", source.module)
                }
            };
            for name in test_files {
                test_modules.insert(child_path(&name));
            }
            for (name, &public) in &children {
                visibility.insert(child_path(name), public);
            }
            parsed.insert(source.module.clone(), (tokens, children));
        }
        let is_test = |module: &str| {
            test_modules
                .iter()
                .any(|test| module == test || module.starts_with(&format!("{test}::")))
        };
        let mut graph = Graph::default();
        for module in parsed.keys().filter(|module| !is_test(module)) {
            // A private module belongs to its parent's unit; a public one (or a top-level one)
            // is a unit of its own.
            let mut unit = module.clone();
            while !parent(&unit).is_empty() && !visibility.get(&unit).copied().unwrap_or(true) {
                unit = parent(&unit);
            }
            graph.units.insert(module.clone(), unit);
        }
        for (module, (tokens, children)) in &parsed {
            let Some(from) = graph.units.get(module).cloned() else {
                continue;
            };
            for path in imports(module, tokens, children) {
                // The longest prefix of the path that is a module.
                let target = (1..=path.len())
                    .rev()
                    .map(|length| path[..length].join("::"))
                    .find(|candidate| graph.units.contains_key(candidate));
                let Some(to) = target.map(|target| graph.units[&target].clone()) else {
                    continue;
                };
                if to != from {
                    graph
                        .edges
                        .entry(from.clone())
                        .or_default()
                        .entry(to)
                        .or_insert_with(|| path.join("::"));
                }
            }
        }
        graph
    }

    /// The groups of units that import each other in a circle (strongly connected components
    /// with more than one unit), each sorted.
    fn circles(&self) -> Vec<Vec<String>> {
        let units: BTreeSet<&String> = self.units.values().collect();
        let reaches = |from: &String| {
            let mut seen = BTreeSet::new();
            let mut stack = vec![from.clone()];
            while let Some(unit) = stack.pop() {
                for next in self.edges.get(&unit).into_iter().flat_map(BTreeMap::keys) {
                    if seen.insert(next.clone()) {
                        stack.push(next.clone());
                    }
                }
            }
            seen
        };
        let reach: BTreeMap<&String, BTreeSet<String>> =
            units.iter().map(|unit| (*unit, reaches(unit))).collect();
        let mut circles: BTreeSet<Vec<String>> = BTreeSet::new();
        for unit in &units {
            let mut circle: Vec<String> = units
                .iter()
                .filter(|other| reach[*unit].contains(**other) && reach[**other].contains(*unit))
                .map(|other| other.to_string())
                .collect();
            circle.sort();
            if circle.len() > 1 {
                circles.insert(circle);
            }
        }
        circles.into_iter().collect()
    }

    /// `(from, to, example path)` for every import a seam must not make.
    fn seam_violations(&self) -> Vec<(String, String, String)> {
        let mut violations = Vec::new();
        for seam in SEAMS {
            for (to, example) in self.edges.get(*seam).into_iter().flatten() {
                if NOT_FOR_SEAMS
                    .iter()
                    .any(|banned| to == banned || to.starts_with(&format!("{banned}::")))
                {
                    violations.push((seam.to_string(), to.clone(), example.clone()));
                }
            }
        }
        violations
    }

    /// Units in no layer, and `(from, to, example)` for every import of a higher layer.
    fn layer_violations(&self) -> (Vec<String>, Vec<(String, String, String)>) {
        let layer = |unit: &str| {
            LAYERS
                .iter()
                .enumerate()
                .flat_map(|(index, names)| names.iter().map(move |name| (index, *name)))
                .filter(|(_, name)| unit == *name || unit.starts_with(&format!("{name}::")))
                .max_by_key(|(_, name)| name.len())
                .map(|(index, _)| index)
        };
        let mut unplaced = Vec::new();
        for unit in self.units.values().collect::<BTreeSet<_>>() {
            if !unit.is_empty() && layer(unit).is_none() {
                unplaced.push(unit.clone());
            }
        }
        let mut upward = Vec::new();
        for (from, targets) in &self.edges {
            for (to, example) in targets {
                if let (Some(low), Some(high)) = (layer(from), layer(to))
                    && high > low
                {
                    upward.push((from.clone(), to.clone(), example.clone()));
                }
            }
        }
        (unplaced, upward)
    }
}

/// The crate's sources, each with its module path.
fn learn_sources() -> Vec<Source> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut sources = Vec::new();
    let mut pending = vec![root.clone()];
    while let Some(directory) = pending.pop() {
        for entry in std::fs::read_dir(&directory).expect("src is readable") {
            let path = entry.expect("src is readable").path();
            if path.is_dir() {
                pending.push(path);
                continue;
            }
            if path.extension().is_none_or(|extension| extension != "rs") {
                continue;
            }
            let relative = path.strip_prefix(&root).unwrap().with_extension("");
            let mut segments: Vec<String> = relative
                .components()
                .map(|part| part.as_os_str().to_string_lossy().into_owned())
                .collect();
            if matches!(segments.last().map(String::as_str), Some("mod" | "lib")) {
                segments.pop();
            }
            sources.push(Source {
                module: segments.join("::"),
                text: std::fs::read_to_string(&path).expect("a source file is readable"),
            });
        }
    }
    sources
}

fn describe(edges: &[(String, String, String)]) -> String {
    edges
        .iter()
        .map(|(from, to, example)| format!("  {from} imports {to} ({example})\n"))
        .collect()
}

#[test]
fn no_module_of_the_learn_crate_imports_another_in_a_circle() {
    let graph = Graph::build(&learn_sources());
    assert!(graph.units.len() > 20, "the sources were found");
    let circles = graph.circles();
    assert!(
        circles.is_empty(),
        "modules that import each other in a circle (break it by moving what both need into a \
         lower layer; see ARCHITECTURE.md, Layers):\n{circles:#?}\nimports: {:#?}",
        graph.edges
    );
}

#[test]
fn the_seams_import_neither_the_config_the_registry_the_checkpoint_the_loop_nor_an_implementation()
{
    let graph = Graph::build(&learn_sources());
    assert!(graph.edges.contains_key("curriculum"), "the seam was read");
    let violations = graph.seam_violations();
    assert!(
        violations.is_empty(),
        "a seam imports what sits above it (move the code that needs it into the registry or \
         the implementation):\n{}",
        describe(&violations)
    );
}

#[test]
fn every_module_has_a_layer_and_imports_only_its_own_or_lower_ones() {
    let graph = Graph::build(&learn_sources());
    let (unplaced, upward) = graph.layer_violations();
    assert!(
        unplaced.is_empty(),
        "modules in no layer (add them to LAYERS here and to ARCHITECTURE.md's Layers): \
         {unplaced:?}"
    );
    assert!(
        upward.is_empty(),
        "imports of a higher layer:\n{}",
        describe(&upward)
    );
}

/// The checks above, on sources written to break them: they do fail.
#[test]
fn a_circle_an_upward_import_and_a_seam_importing_an_implementation_are_each_found() {
    let source = |module: &str, text: &str| Source {
        module: module.into(),
        text: text.into(),
    };
    let graph = Graph::build(&[
        source(
            "",
            "pub mod agent;\npub mod ddpg;\npub mod nn;\npub mod curriculum;\n",
        ),
        // Inline paths count; comments, strings and tests do not.
        source(
            "agent",
            "use crate::nn::Mlp;\nfn f() { crate::ddpg::Ddpg::new(); }\n\
             // crate::config::TrainConfig\nconst S: &str = \"crate::train::train\";\n\
             #[cfg(test)]\nmod tests { use crate::checkpoint::TrainState; }\n",
        ),
        source(
            "ddpg",
            "use crate::{agent::{Agent, self}, nn::{self, Adam}};\n",
        ),
        source("nn", "mod amx;\nmod bf16;\npub use amx::Kernel;\n"),
        source("nn::amx", "use super::bf16::Pack;\n"),
        source(
            "nn::bf16",
            "use super::amx::Tile;\nuse crate::curriculum::Goal;\n",
        ),
        source("curriculum", "pub mod mega;\nuse self::mega::MegaGoals;\n"),
        source("curriculum::mega", "use crate::curriculum::GoalProposer;\n"),
    ]);
    // nn's private halves are one unit with nn; agent <-> ddpg is a circle.
    assert_eq!(graph.units["nn::bf16"], "nn");
    let pair = |a: &str, b: &str| vec![a.to_string(), b.to_string()];
    assert_eq!(
        graph.circles(),
        vec![
            pair("agent", "ddpg"),
            pair("curriculum", "curriculum::mega")
        ]
    );
    let seam = graph.seam_violations();
    assert_eq!(
        seam.iter()
            .map(|(from, to, _)| (from.as_str(), to.as_str()))
            .collect::<Vec<_>>(),
        [("agent", "ddpg"), ("curriculum", "curriculum::mega")]
    );
    let (unplaced, upward) = graph.layer_violations();
    assert!(unplaced.is_empty());
    let upward: BTreeSet<(&str, &str)> = upward
        .iter()
        .map(|(from, to, _)| (from.as_str(), to.as_str()))
        .collect();
    assert_eq!(
        upward,
        BTreeSet::from([
            ("agent", "ddpg"),
            ("curriculum", "curriculum::mega"),
            ("nn", "curriculum")
        ])
    );
    let unknown = Graph::build(&[source("", "pub mod unplaced;\n"), source("unplaced", "")]);
    assert_eq!(unknown.layer_violations().0, ["unplaced"]);
}

/// The modules (outside tests) that name a variant of `enum_name`.
fn modules_naming_variants_of(enum_name: &str) -> BTreeSet<String> {
    let sources = learn_sources();
    let not_tests = Graph::build(&sources).units;
    let mut modules = BTreeSet::new();
    for source in sources
        .into_iter()
        .filter(|source| not_tests.contains_key(&source.module))
    {
        let (tokens, _) = without_test_modules(tokens(&code_only(&source.text)));
        let names_a_variant = tokens.windows(3).any(|window| {
            window[0] == Token::Ident(enum_name.into())
                && window[1] == Token::PathSeparator
                && matches!(&window[2], Token::Ident(variant)
                    if variant.starts_with(|c: char| c.is_uppercase()) && variant != "ALL")
        });
        if names_a_variant {
            modules.insert(source.module);
        }
    }
    modules
}

/// What extending costs (ARCHITECTURE.md, "Extending"): a goal source or a backbone is named,
/// inside this crate, only by the config (its variant, name and validation) and the registry
/// (its constructor), so a new one is its own module plus edits to those two files (and a
/// `mod` line). A match on the enums anywhere else would make every addition touch that file
/// too; this fails then.
#[test]
fn goal_sources_and_backbones_are_named_only_by_the_config_and_the_registry() {
    let expected = BTreeSet::from(["config".to_string(), "registry".to_string()]);
    assert_eq!(modules_naming_variants_of("GoalSource"), expected);
    assert_eq!(modules_naming_variants_of("Algorithm"), expected);
}
