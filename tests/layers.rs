//! The layering of docs/architecture.md, checked on the sources: the algorithm libraries know
//! nothing of iceoryx2, the schema or the runtime; each crate depends only on the layers below
//! it; and no two modules of one crate import each other, directly or round a loop (cargo
//! refuses cycles between crates, not between the files of one).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The `mpl-*` crates (and iceoryx2) a manifest lists under `[dependencies]`.
fn dependencies(manifest: &Path) -> BTreeSet<String> {
    let text = std::fs::read_to_string(manifest).unwrap();
    let mut out = BTreeSet::new();
    let mut in_deps = false;
    for line in text.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            in_deps = line == "[dependencies]";
            continue;
        }
        let name = line.split(['.', ' ', '=']).next().unwrap_or("");
        if in_deps && (name.starts_with("mpl-") || name == "iceoryx2") {
            out.insert(name.to_string());
        }
    }
    out
}

#[test]
fn the_algorithm_libraries_know_no_transport_and_each_layer_only_those_below() {
    let libs = ["physics", "planner", "flocking", "learner", "oracle"]
        .map(|lib| (lib, repo().join("services").join(lib)));
    // The console's web side knows no transport either (its service wires it to the topics).
    let console = ("console", repo().join("crates").join("console"));
    for (lib, dir) in libs.into_iter().chain([console]) {
        let deps = dependencies(&dir.join("Cargo.toml"));
        for forbidden in [
            "iceoryx2",
            "mpl-schema",
            "mpl-runtime",
            "mpl-nodes",
            "mpl-config",
        ] {
            assert!(
                !deps.contains(forbidden),
                "mpl-{lib} depends on {forbidden}"
            );
        }
    }
    // docs/architecture.md's rows, bottom up: a crate may use only crates of earlier rows.
    let layers: [(&str, &str); 8] = [
        ("mpl-runtime", "services/runtime"),
        ("mpl-nodes", "crates/nodes"),
        ("mpl-config", "crates/config"),
        ("mpl-record", "crates/record"),
        ("mpl-train", "crates/train"),
        ("mpl-launcher", "crates/launcher"),
        ("mpl-eval", "crates/eval"),
        ("mpl-tools", "tools"),
    ];
    for (i, (name, dir)) in layers.iter().enumerate() {
        let above: Vec<&str> = layers[i..].iter().map(|(n, _)| *n).collect();
        let deps = dependencies(&repo().join(dir).join("Cargo.toml"));
        for d in &deps {
            assert!(
                !above.contains(&d.as_str()),
                "{name} depends on {d}, a layer above it"
            );
        }
    }
}

/// The module path of a source file below `src` (`a/b.rs` and `a/b/mod.rs` are `a::b`).
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        parts.pop();
    }
    parts
}

/// The file of the longest prefix of `path` that is a module below `src`.
fn file_of(src: &Path, path: &[String]) -> Option<PathBuf> {
    (1..=path.len()).rev().find_map(|n| {
        let base = path[..n].iter().fold(src.to_path_buf(), |p, s| p.join(s));
        [base.with_extension("rs"), base.join("mod.rs")]
            .into_iter()
            .find(|f| f.exists())
    })
}

/// The module paths `text` names through `crate::` (None: from the crate's root) or
/// `super::` (Some(n): n levels up), unit tests left out (they may use anything of their
/// module's parent).
fn referenced_paths(text: &str) -> Vec<(Option<usize>, Vec<String>)> {
    let text = text.split("#[cfg(test)]\nmod tests").next().unwrap_or(text);
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || *c == '_')
            .collect()
    };
    let mut out = Vec::new();
    for (at, _) in text
        .match_indices("crate::")
        .chain(text.match_indices("super::"))
    {
        let before = &text[..at];
        if before.ends_with("::") || before.ends_with(|c: char| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let mut segments = text[at..]
            .split("::")
            .map(ident)
            .take_while(|s| !s.is_empty());
        let up = match segments.next().as_deref() {
            Some("crate") => None,
            _ => Some(1),
        };
        let mut ups = up;
        let mut path = Vec::new();
        for seg in segments {
            match (seg.as_str(), path.is_empty(), &mut ups) {
                ("super", true, Some(n)) => *n += 1,
                _ => path.push(seg),
            }
        }
        out.push((ups, path));
    }
    out
}

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The import graph between the files of the crate whose sources are in `src`.
fn import_graph(src: &Path) -> BTreeMap<PathBuf, BTreeSet<PathBuf>> {
    let mut files = Vec::new();
    sources(src, &mut files);
    let mut graph = BTreeMap::new();
    for f in &files {
        let module = module_of(src, f);
        let text = std::fs::read_to_string(f).unwrap();
        let mut to = BTreeSet::new();
        for (ups, path) in referenced_paths(&text) {
            let mut full: Vec<String> = match ups {
                None => Vec::new(),
                Some(n) => module[..module.len().saturating_sub(n)].to_vec(),
            };
            full.extend(path);
            if let Some(t) = file_of(src, &full).filter(|t| t != f) {
                to.insert(t);
            }
        }
        graph.insert(f.clone(), to);
    }
    graph
}

/// A cycle of `graph`, if it has one.
fn cycle(graph: &BTreeMap<PathBuf, BTreeSet<PathBuf>>) -> Option<Vec<PathBuf>> {
    fn visit(
        v: &PathBuf,
        graph: &BTreeMap<PathBuf, BTreeSet<PathBuf>>,
        done: &mut BTreeSet<PathBuf>,
        stack: &mut Vec<PathBuf>,
    ) -> Option<Vec<PathBuf>> {
        if let Some(i) = stack.iter().position(|s| s == v) {
            return Some(stack[i..].to_vec());
        }
        if !done.insert(v.clone()) {
            return None;
        }
        stack.push(v.clone());
        for w in graph.get(v).into_iter().flatten() {
            if let Some(c) = visit(w, graph, done, stack) {
                return Some(c);
            }
        }
        stack.pop();
        None
    }
    let mut done = BTreeSet::new();
    graph
        .keys()
        .find_map(|v| visit(v, graph, &mut done, &mut Vec::new()))
}

#[test]
fn no_module_of_a_layer_crate_imports_another_that_imports_it_back() {
    for dir in [
        "crates/nodes",
        "crates/config",
        "crates/record",
        "crates/train",
        "crates/launcher",
        "crates/eval",
        "tools",
    ] {
        let src = repo().join(dir).join("src");
        let graph = import_graph(&src);
        assert!(graph.len() > 1, "{dir}: no sources found");
        if let Some(c) = cycle(&graph) {
            let names: Vec<String> = c
                .iter()
                .map(|f| f.strip_prefix(&src).unwrap().display().to_string())
                .collect();
            panic!("{dir}: import cycle {}", names.join(" -> "));
        }
    }
}

#[test]
fn the_cycle_finder_finds_a_cycle() {
    let dir = std::env::temp_dir().join(format!("mpl-layers-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("a")).unwrap();
    std::fs::write(dir.join("lib.rs"), "mod a;\nmod b;\n").unwrap();
    std::fs::write(dir.join("a/mod.rs"), "use crate::b::B;\nmod c;\n").unwrap();
    std::fs::write(dir.join("a/c.rs"), "pub struct C;\n").unwrap();
    std::fs::write(dir.join("b.rs"), "use crate::a::c::C;\npub struct B;\n").unwrap();
    assert!(
        cycle(&import_graph(&dir)).is_none(),
        "a -> b -> a::c is no cycle"
    );
    std::fs::write(
        dir.join("a/c.rs"),
        "use super::super::b::B;\npub struct C;\n",
    )
    .unwrap();
    let found = cycle(&import_graph(&dir)).expect("b -> a::c -> b");
    assert_eq!(found.len(), 2, "{found:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}
