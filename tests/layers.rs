//! The crate's layers: every top-level module of `src/` sits in one layer
//! of the table in docs/architecture.md ("Layers") and names only modules of
//! lower layers (`crate::MODULE` anywhere in its code, `use crate::{A, B}`
//! included; comments aside). A module missing from the table fails too, so
//! a new module must be placed.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Module -> layer, from the table under `## Layers` in the architecture
/// doc: rows `| N | `a`, `b` | ... |`.
fn layers(doc: &str) -> BTreeMap<String, usize> {
    let mut out = BTreeMap::new();
    let mut inside = false;
    for line in doc.lines() {
        if line.starts_with("## ") {
            inside = line.trim() == "## Layers";
            continue;
        }
        if !inside {
            continue;
        }
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        if cells.len() < 4 {
            continue;
        }
        let Ok(n) = cells[1].parse::<usize>() else {
            continue;
        };
        for m in cells[2].split(',') {
            let m = m.trim().trim_matches('`');
            if !m.is_empty() {
                out.insert(m.to_string(), n);
            }
        }
    }
    out
}

/// Every `.rs` file under `dir`.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The modules a line names through `crate::` (`crate::a::b`, `crate::{a,
/// b::c}`), its comment cut off.
fn named_modules(line: &str) -> Vec<String> {
    let code = line.split("//").next().unwrap_or("");
    let mut out = Vec::new();
    for (i, _) in code.match_indices("crate::") {
        let rest = &code[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            // The group's top-level items (nested groups skipped), each
            // named by its first path segment.
            let mut depth = 0;
            let mut items = vec![String::new()];
            for c in group.chars() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => items.push(String::new()),
                    _ if depth == 0 => items.last_mut().unwrap().push(c),
                    _ => {}
                }
            }
            for item in items {
                let name: String = item
                    .trim()
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                if !name.is_empty() {
                    out.push(name);
                }
            }
        } else {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty() {
                out.push(name);
            }
        }
    }
    out
}

/// Every import against the layers: `file:line: a (layer N) names b
/// (layer M)` for each that does not go down, and each module of `src`
/// without a layer.
fn violations(src: &Path, layer: &BTreeMap<String, usize>) -> Vec<String> {
    let mut files = Vec::new();
    sources(src, &mut files);
    files.sort();
    let mut out = Vec::new();
    for f in files {
        let rel = f.strip_prefix(src).unwrap();
        let top = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy()
            .trim_end_matches(".rs")
            .to_string();
        if top == "lib" || top == "main" {
            continue; // the crate root and the binary sit above everything
        }
        let Some(&mine) = layer.get(&top) else {
            out.push(format!(
                "module `{top}` ({}) has no layer in docs/architecture.md",
                rel.display()
            ));
            continue;
        };
        let text = std::fs::read_to_string(&f).unwrap();
        for (no, line) in text.lines().enumerate() {
            let t = line.trim_start();
            if t.starts_with("//") {
                continue;
            }
            for m in named_modules(line) {
                if m == top || m == "self" {
                    continue;
                }
                match layer.get(&m) {
                    Some(&theirs) if theirs < mine => {}
                    Some(&theirs) => out.push(format!(
                        "{}:{}: `{top}` (layer {mine}) names `{m}` (layer {theirs}): {}",
                        rel.display(),
                        no + 1,
                        line.trim()
                    )),
                    None => out.push(format!(
                        "{}:{}: `{top}` names `{m}`, which has no layer",
                        rel.display(),
                        no + 1
                    )),
                }
            }
        }
    }
    out
}

fn doc_layers() -> BTreeMap<String, usize> {
    let doc = std::fs::read_to_string(common::root().join("docs/architecture.md")).unwrap();
    let l = layers(&doc);
    assert!(
        l.len() >= 10,
        "the Layers table of docs/architecture.md lists {l:?}"
    );
    l
}

#[test]
fn every_module_names_only_lower_layers() {
    let v = violations(&common::root().join("src"), &doc_layers());
    assert!(
        v.is_empty(),
        "imports against the layers:\n{}",
        v.join("\n")
    );
}

#[test]
fn the_check_catches_a_back_import_and_a_module_without_a_layer() {
    // A copy of src/ with sim naming log (a layer above it), a grouped
    // import of the same, and a module the table lacks.
    let dir = common::temp_dir("layers");
    let src = dir.join("src");
    copy_dir(&common::root().join("src"), &src);
    let twin = src.join("sim/twin.rs");
    let text = std::fs::read_to_string(&twin).unwrap();
    std::fs::write(
        &twin,
        format!("use crate::log::Trace;\nuse crate::{{control, log::report}};\n{text}"),
    )
    .unwrap();
    std::fs::write(src.join("newmod.rs"), "use crate::sim::Twin;\n").unwrap();
    let v = violations(&src, &doc_layers());
    let back: Vec<&String> = v
        .iter()
        .filter(|l| l.starts_with("sim/twin.rs:1:") || l.starts_with("sim/twin.rs:2:"))
        .collect();
    assert_eq!(back.len(), 2, "{v:#?}");
    assert!(back.iter().all(|l| l.contains("names `log`")), "{back:?}");
    assert!(v.iter().any(|l| l.contains("module `newmod`")), "{v:#?}");
    assert_eq!(v.len(), 3, "{v:#?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn grouped_and_nested_paths_are_read() {
    assert_eq!(
        named_modules("use crate::{a, b::{c, d}, e};"),
        ["a", "b", "e"]
    );
    assert_eq!(
        named_modules("    let x = crate::sim::Twin::new(); // crate::log"),
        ["sim"]
    );
    assert!(named_modules("/// [`crate::log`]").is_empty());
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let dest = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &dest);
        } else {
            std::fs::copy(&p, &dest).unwrap();
        }
    }
}
