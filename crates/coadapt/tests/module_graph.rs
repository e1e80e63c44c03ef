//! The crate's modules import each other without a circle (rapier's downward-only layout): a
//! module may use the ones below it, never one that uses it back. Read from the sources: every
//! `crate::name` outside test code is an edge to the module that defines `name` (a module of
//! `src/`, or the one `lib.rs` re-exports it from).

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::Path;

/// Top-level module → the modules it uses.
type Graph = BTreeMap<String, BTreeSet<String>>;

/// Regression: `guard` used `run::EpisodeLosses` while `run` used `guard`, and `config` and
/// `guard` used each other for `ConfigError`; eight modules were on one circle.
#[test]
fn coadapt_modules_form_no_circle() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let lib = fs::read_to_string(src.join("lib.rs")).unwrap();
    let modules = top_level_modules(&lib);
    let reexports = reexports(&lib, &modules);
    let mut graph = Graph::new();
    for module in &modules {
        let mut text = String::new();
        read_module(&src, module, &mut text);
        let uses = graph.entry(module.clone()).or_default();
        for name in crate_paths(&text) {
            let target = if modules.contains(&name) { Some(name) } else { reexports.get(&name).cloned() };
            uses.extend(target.filter(|t| t != module));
        }
    }
    assert!(graph.values().any(|uses| !uses.is_empty()), "the parser found no edge at all: {graph:?}");
    if let Some(circle) = find_circle(&graph) {
        panic!("modules of crates/coadapt import each other in a circle: {}", circle.join(" → "));
    }
}

/// Test code may reach anywhere: a file's source without its `#[cfg(test)]` items.
fn without_test_code(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(at) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..at]);
        let item = &rest[at..];
        let end = match (item.find(';'), item.find('{')) {
            (Some(semi), Some(brace)) if brace < semi => matching_brace(item, brace),
            (Some(semi), _) => semi + 1,
            (None, Some(brace)) => matching_brace(item, brace),
            (None, None) => item.len(),
        };
        rest = &item[end..];
    }
    out.push_str(rest);
    out
}

/// Index just past the brace that closes the one at `open`.
fn matching_brace(text: &str, open: usize) -> usize {
    let mut depth = 0;
    for (i, c) in text[open..].char_indices() {
        match c {
            '{' => depth += 1,
            '}' if depth == 1 => return open + i + 1,
            '}' => depth -= 1,
            _ => {}
        }
    }
    text.len()
}

/// Appends the module's own source and that of its submodules (not the test-only ones).
fn read_module(src: &Path, module: &str, out: &mut String) {
    let file = [src.join(format!("{module}.rs")), src.join(module).join("mod.rs")].into_iter().find(|p| p.is_file()).unwrap();
    let text = without_test_code(&fs::read_to_string(&file).unwrap());
    let dir = src.join(module);
    for sub in declared_modules(&text) {
        let path = dir.join(format!("{sub}.rs"));
        if path.is_file() {
            out.push_str(&without_test_code(&fs::read_to_string(path).unwrap()));
        }
    }
    out.push_str(&text);
}

/// The `mod name;` declarations of a file.
fn declared_modules(text: &str) -> Vec<String> {
    text.lines()
        .map(str::trim)
        .filter_map(|l| l.strip_prefix("pub mod ").or_else(|| l.strip_prefix("mod ")).or_else(|| l.strip_prefix("pub(crate) mod ")))
        .filter_map(|l| l.strip_suffix(';'))
        .map(str::to_string)
        .collect()
}

fn top_level_modules(lib: &str) -> BTreeSet<String> {
    declared_modules(lib).into_iter().collect()
}

/// Names `lib.rs` re-exports (`pub use module::{a, b};`) → their module.
fn reexports(lib: &str, modules: &BTreeSet<String>) -> BTreeMap<String, String> {
    let mut map = BTreeMap::new();
    for line in lib.lines().filter_map(|l| l.trim().strip_prefix("pub use ")) {
        let Some((module, names)) = line.trim_end_matches(';').split_once("::") else { continue };
        if modules.contains(module) {
            for name in names.trim_matches(|c| c == '{' || c == '}').split(',') {
                map.insert(name.trim().to_string(), module.to_string());
            }
        }
    }
    // Items defined in lib.rs itself are the root's; the root uses everything, so none may be
    // defined there without making a circle with every module that reads it.
    map
}

/// Every `crate::name` in code (comments and doc comments left out).
fn crate_paths(text: &str) -> Vec<String> {
    let code: String = text.lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n");
    let mut names = Vec::new();
    for (at, _) in code.match_indices("crate::") {
        let before = code[..at].chars().last();
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue; // e.g. `coadapt_crate::`
        }
        let rest = &code[at + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let inner = &group[..group.find('}').unwrap_or(group.len())];
            names.extend(inner.split(',').map(|p| head(p.trim())));
        } else {
            names.push(head(rest));
        }
    }
    names.into_iter().filter(|n| !n.is_empty()).collect()
}

/// The first path segment of `path`.
fn head(path: &str) -> String {
    path.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect()
}

/// A circle of the graph, if it has one (depth-first search with a path stack).
fn find_circle(graph: &Graph) -> Option<Vec<String>> {
    fn visit(node: &str, graph: &Graph, path: &mut Vec<String>, done: &mut BTreeSet<String>) -> Option<Vec<String>> {
        if let Some(at) = path.iter().position(|n| n == node) {
            let mut circle = path[at..].to_vec();
            circle.push(node.to_string());
            return Some(circle);
        }
        if done.contains(node) {
            return None;
        }
        path.push(node.to_string());
        for next in graph.get(node).into_iter().flatten() {
            if let Some(circle) = visit(next, graph, path, done) {
                return Some(circle);
            }
        }
        path.pop();
        done.insert(node.to_string());
        None
    }
    let mut done = BTreeSet::new();
    graph.keys().find_map(|node| visit(node, graph, &mut Vec::new(), &mut done))
}

/// The checker finds a circle where there is one, and only then.
#[test]
fn the_circle_finder_finds_circles() {
    let graph = |edges: &[(&str, &str)]| {
        let mut g = Graph::new();
        for (a, b) in edges {
            g.entry(a.to_string()).or_default().insert(b.to_string());
            g.entry(b.to_string()).or_default();
        }
        g
    };
    assert_eq!(find_circle(&graph(&[("run", "guard"), ("guard", "losses"), ("run", "losses")])), None);
    let circle = find_circle(&graph(&[("run", "guard"), ("guard", "run")])).unwrap();
    assert_eq!(circle.first(), circle.last());
    assert_eq!(crate_paths("use crate::{a::X, b};\n// crate::c\nlet x = crate::d::f();"), ["a", "b", "d"]);
    assert_eq!(without_test_code("a\n#[cfg(test)]\nmod tests { fn f() { crate::x } }\nb"), "a\n\nb");
}
