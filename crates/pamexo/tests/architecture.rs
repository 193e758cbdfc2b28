//! docs/architecture.md stays true: its graph of the crates is each crate's `[dependencies]` on
//! the workspace's own crates, edge for edge.

use std::collections::BTreeSet;
use std::path::Path;

/// The workspace crates each crate's `Cargo.toml` depends on (normal dependencies only).
fn cargo_edges(root: &Path) -> BTreeSet<(String, String)> {
    let mut edges = BTreeSet::new();
    for entry in std::fs::read_dir(root.join("crates")).unwrap() {
        let dir = entry.unwrap().path();
        let Ok(text) = std::fs::read_to_string(dir.join("Cargo.toml")) else {
            continue;
        };
        let doc: toml::Value = toml::from_str(&text).unwrap();
        let name = doc["package"]["name"].as_str().unwrap().to_string();
        if let Some(deps) = doc.get("dependencies").and_then(|d| d.as_table()) {
            for dep in deps.keys().filter(|d| d.starts_with("pamexo")) {
                edges.insert((name.clone(), dep.clone()));
            }
        }
    }
    edges
}

/// The `A --> B` edges of the page's first mermaid block.
fn page_edges(root: &Path) -> BTreeSet<(String, String)> {
    let text = std::fs::read_to_string(root.join("docs/architecture.md")).unwrap();
    let block = text
        .split("```mermaid")
        .nth(1)
        .and_then(|b| b.split("```").next())
        .expect("a mermaid block");
    block
        .lines()
        .filter_map(|l| l.split_once("-->"))
        .map(|(a, b)| (a.trim().to_string(), b.trim().to_string()))
        .collect()
}

#[test]
fn the_architecture_page_draws_the_crates_as_cargo_has_them() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let (cargo, page) = (cargo_edges(&root), page_edges(&root));
    assert!(cargo.len() > 20, "{cargo:?}");
    let missing: Vec<_> = cargo.difference(&page).collect();
    let extra: Vec<_> = page.difference(&cargo).collect();
    assert!(
        missing.is_empty() && extra.is_empty(),
        "docs/architecture.md lacks {missing:?} and draws {extra:?}, which Cargo.toml does not have"
    );
}
