//! No import circle in the workspace: within every crate (`crates/*/src` and the root
//! package's `src/`), the top-level modules import each other without a circle.
//!
//! A module is a top-level file or folder of a crate's `src` (`load.rs`, `initialisation.rs`
//! with `initialisation/`, …). Module `a` imports `b` when `a`'s code outside its test modules
//! names `crate::b` (in a `use` line or inline) or an item that `lib.rs` re-exports from `b`
//! (`crate::load_scenario` is `load`). Test modules may use anything (a test of `streams` runs
//! the whole pipeline); production code may not go round in a circle: shared types live below
//! the modules that use them. The crates themselves cannot form a circle (cargo refuses one).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The module graph: module → the modules it imports.
type Graph = BTreeMap<String, BTreeSet<String>>;

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The top-level module of `file` under `src` (`src/a.rs` and `src/a/**/*.rs` → `a`); `None`
/// for `lib.rs`.
fn top_module(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).ok()?;
    let first = rel.components().next()?.as_os_str().to_str()?;
    let name = first.strip_suffix(".rs").unwrap_or(first);
    (name != "lib").then(|| name.to_string())
}

/// The code of a file without comments and without its test modules (from a `#[cfg(test)]`
/// followed by `mod` to the end; test-only files `tests.rs` and `*_tests.rs` are empty).
fn production_code(file: &Path, text: &str) -> String {
    let stem = file.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    if stem == "tests" || stem.ends_with("_tests") {
        return String::new();
    }
    let lines: Vec<&str> = text.lines().collect();
    let mut code = String::new();
    for (i, line) in lines.iter().enumerate() {
        let t = line.trim_start();
        if t.starts_with("#[cfg(test)]")
            && lines.get(i + 1).is_some_and(|n| n.trim_start().starts_with("mod "))
        {
            break;
        }
        let without_comment = t.find("//").map_or(t, |k| &t[..k]);
        code.push_str(without_comment);
        code.push('\n');
    }
    code
}

/// The first path segments after `crate::` in `code`: `crate::a::x` and `crate::{a, b::c}` give
/// `a` and `b`.
fn crate_refs(code: &str) -> BTreeSet<String> {
    let ident = |s: &str| s.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect::<String>();
    let mut refs = BTreeSet::new();
    for (k, _) in code.match_indices("crate::") {
        if k > 0 && code[..k].ends_with(|c: char| c.is_alphanumeric() || c == '_' || c == '$') {
            continue; // `scenarios_crate::`, not ours; `$crate::` resolves where a macro expands
        }
        let rest = &code[k + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let body = group.split('}').next().unwrap_or("");
            refs.extend(body.split(',').map(|p| ident(p.trim())).filter(|s| !s.is_empty()));
        } else {
            let s = ident(rest);
            if !s.is_empty() {
                refs.insert(s);
            }
        }
    }
    refs
}

/// Items `lib.rs` re-exports from its own modules: `pub use load::{load_scenario, X};` gives
/// `load_scenario → load` and `X → load`.
fn root_reexports(lib: &str, modules: &BTreeSet<String>) -> BTreeMap<String, String> {
    let mut map = BTreeMap::new();
    for line in lib.lines() {
        let Some(rest) = line.trim().strip_prefix("pub use ") else { continue };
        let Some((module, items)) = rest.trim_end_matches(';').split_once("::") else { continue };
        if !modules.contains(module) {
            continue;
        }
        let items = items.trim_start_matches('{').trim_end_matches('}');
        for item in items.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let name = item.rsplit(" as ").next().unwrap_or(item).trim();
            map.insert(name.to_string(), module.to_string());
        }
    }
    map
}

/// The import graph of the crate whose sources are in `src`.
fn graph_of(src: &Path) -> Graph {
    let mut files = Vec::new();
    rs_files(src, &mut files);
    files.sort();
    let modules: BTreeSet<String> = files.iter().filter_map(|f| top_module(src, f)).collect();
    let lib = std::fs::read_to_string(src.join("lib.rs")).unwrap_or_default();
    let reexports = root_reexports(&lib, &modules);
    let mut graph: Graph = modules.iter().map(|m| (m.clone(), BTreeSet::new())).collect();
    for f in &files {
        let Some(m) = top_module(src, f) else { continue };
        let text = std::fs::read_to_string(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        for r in crate_refs(&production_code(f, &text)) {
            let target = if modules.contains(&r) { Some(r) } else { reexports.get(&r).cloned() };
            if let Some(t) = target.filter(|t| *t != m) {
                graph.entry(m.clone()).or_default().insert(t);
            }
        }
    }
    graph
}

/// A circle of `graph` (its modules in order, the first repeated at the end), if any.
fn find_cycle(graph: &Graph) -> Option<Vec<String>> {
    fn visit<'a>(
        n: &'a str,
        graph: &'a Graph,
        state: &mut BTreeMap<&'a str, u8>,
        path: &mut Vec<&'a str>,
    ) -> Option<Vec<String>> {
        match state.get(n) {
            Some(2) => return None,
            Some(1) => {
                let start = path.iter().position(|p| *p == n).unwrap_or(0);
                let mut c: Vec<String> = path[start..].iter().map(|s| s.to_string()).collect();
                c.push(n.to_string());
                return Some(c);
            }
            _ => {}
        }
        state.insert(n, 1);
        path.push(n);
        for d in graph.get(n).into_iter().flatten() {
            if let Some(c) = visit(d, graph, state, path) {
                return Some(c);
            }
        }
        path.pop();
        state.insert(n, 2);
        None
    }
    let mut state = BTreeMap::new();
    graph.keys().find_map(|n| visit(n, graph, &mut state, &mut Vec::new()))
}

/// The source folders of the workspace: `src/` of the root package and `crates/*/src`.
fn crate_sources(root: &Path) -> Vec<PathBuf> {
    let mut dirs = vec![root.join("src")];
    let crates = std::fs::read_dir(root.join("crates")).unwrap_or_else(|e| panic!("crates/: {e}"));
    dirs.extend(crates.flatten().map(|e| e.path().join("src")).filter(|p| p.is_dir()));
    dirs.sort();
    dirs
}

#[test]
fn no_crate_of_the_workspace_has_an_import_circle() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dirs = crate_sources(root);
    // Every crate is there, and the graph sees real imports.
    for c in ["estimator-core", "ins-models", "measurements", "scenarios", "smoother", "study"] {
        assert!(dirs.contains(&root.join("crates").join(c).join("src")), "crate {c} not found: {dirs:?}");
    }
    let scenarios = graph_of(&root.join("crates/scenarios/src"));
    for m in ["run", "initialisation", "load", "outages", "schema", "streams"] {
        assert!(scenarios.contains_key(m), "module {m} not found in scenarios");
    }
    assert!(
        scenarios["run"].contains("load") && scenarios["run"].contains("pipeline"),
        "{:?}",
        scenarios["run"]
    );
    let core = graph_of(&root.join("crates/estimator-core/src"));
    assert!(core["filter"].contains("layout"), "{:?}", core["filter"]);
    let mut circles = Vec::new();
    for src in &dirs {
        if let Some(c) = find_cycle(&graph_of(src)) {
            circles.push(format!("{}: {}", src.strip_prefix(root).unwrap_or(src).display(), c.join(" → ")));
        }
    }
    assert!(circles.is_empty(), "import circles:\n{}", circles.join("\n"));
}

#[test]
fn the_circle_finder_finds_a_circle_and_reads_grouped_imports() {
    let refs =
        crate_refs("use crate::{load::LoadedScenario, run};\nlet x = crate::schema::Scenario::default();");
    assert_eq!(refs.into_iter().collect::<Vec<_>>(), ["load", "run", "schema"]);
    let code = production_code(
        Path::new("a.rs"),
        "use crate::a; // crate::b\n#[cfg(test)]\nmod tests {\n use crate::c;\n}\n",
    );
    assert_eq!(crate_refs(&code).into_iter().collect::<Vec<_>>(), ["a"]);
    let g = |edges: &[(&str, &str)]| {
        let mut g = Graph::new();
        for (a, b) in edges {
            g.entry(a.to_string()).or_default().insert(b.to_string());
            g.entry(b.to_string()).or_default();
        }
        g
    };
    let c = find_cycle(&g(&[("run", "load"), ("load", "initialisation"), ("initialisation", "run")]));
    assert_eq!(c.map(|c| c.join(" ")), Some("initialisation run load initialisation".to_string()));
    assert_eq!(find_cycle(&g(&[("run", "load"), ("load", "schema"), ("run", "schema")])), None);
}
