//! The library's modules form layers without cycles (ARCHITECTURE.md, "Layout"): each
//! top-level module of `src/` may use only modules below it, and nothing that a build for real
//! data needs uses the simulator (`world`, behind the `sim` feature) or the benchmarks.
//! Read from the sources: `crate::NAME` paths outside tests.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The top-level modules each module's non-test code names.
fn dependencies() -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut deps: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut stack = vec![src.clone()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let rel = path
                .strip_prefix(&src)
                .unwrap()
                .to_string_lossy()
                .to_string();
            if rel.starts_with("bin") {
                continue;
            }
            if path.is_dir() {
                stack.push(path);
                continue;
            }
            let name = path.file_name().unwrap().to_string_lossy().to_string();
            if !name.ends_with(".rs") || name == "tests.rs" || name.ends_with("_tests.rs") {
                continue;
            }
            let top = rel
                .split('/')
                .next()
                .unwrap()
                .trim_end_matches(".rs")
                .to_string();
            let text = std::fs::read_to_string(&path).unwrap();
            // the unit tests sit at the end of a file, after `#[cfg(test)]`
            let code = text.split("#[cfg(test)]\nmod ").next().unwrap();
            let used = deps.entry(top.clone()).or_default();
            for (i, _) in code.match_indices("crate::") {
                let rest = &code[i + "crate::".len()..];
                let module: String = rest
                    .chars()
                    .take_while(|c| c.is_ascii_lowercase() || *c == '_')
                    .collect();
                if !module.is_empty() && module != top {
                    used.insert(module);
                }
            }
        }
    }
    deps
}

#[test]
fn modules_form_layers_without_cycles() {
    let deps = dependencies();
    // depth-first search for a back edge
    fn visit(
        m: &str,
        deps: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) {
        if done.contains(m) {
            return;
        }
        if let Some(start) = path.iter().position(|p| p == m) {
            panic!("a cycle: {} -> {m}", path[start..].join(" -> "));
        }
        path.push(m.to_string());
        for d in deps.get(m).into_iter().flatten() {
            visit(d, deps, path, done);
        }
        path.pop();
        done.insert(m.to_string());
    }
    let mut done = BTreeSet::new();
    for m in deps.keys() {
        visit(m, &deps, &mut Vec::new(), &mut done);
    }
    assert!(
        deps.contains_key("field") && deps.contains_key("pipeline"),
        "{deps:?}"
    );
}

#[test]
fn what_real_data_needs_uses_no_simulator() {
    let deps = dependencies();
    let simulator = ["world", "bench"];
    for (module, used) in &deps {
        if simulator.contains(&module.as_str()) || module == "robot" || module == "pipeline" {
            continue; // robot::world_update and pipeline::simulated_world are behind `sim`
        }
        for s in simulator {
            assert!(!used.contains(s), "{module} uses {s}");
        }
    }
    // the foundation uses nothing of the crate
    assert!(deps["base"].is_empty(), "base uses {:?}", deps["base"]);
    for low in ["base", "data"] {
        assert!(!deps[low].contains("field"), "{low} uses field");
    }
}
