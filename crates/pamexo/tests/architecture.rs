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

/// The features `cargo tree` resolves for each package when it builds `args` (normal and build
/// dependencies; with `-e dev` in `args` the dev-dependencies too).
fn resolved_features(
    root: &Path,
    args: &[&str],
) -> std::collections::BTreeMap<String, BTreeSet<String>> {
    let out = std::process::Command::new(env!("CARGO"))
        .args(["tree", "--offline", "-e", "features,normal,build"])
        .args(args)
        .args(["--prefix", "none", "-f", "{p} {f}"])
        .current_dir(root)
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut map: std::collections::BTreeMap<String, BTreeSet<String>> = Default::default();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let line = line.replace(" (*)", "");
        let mut parts = line.split_whitespace();
        // package lines are `NAME vVERSION [(PATH)] FEATURES`; the feature nodes are not
        let (Some(name), Some(version)) = (parts.next(), parts.next()) else {
            continue;
        };
        if !version.starts_with('v') {
            continue;
        }
        let features = parts.rfind(|p| !p.starts_with('(')).unwrap_or("");
        map.entry(format!("{name} {version}")).or_default().extend(
            features
                .split(',')
                .filter(|f| !f.is_empty())
                .map(String::from),
        );
    }
    map
}

/// The packages whose features differ when `args` is built alone from the workspace's test
/// build, in words.
fn differ_from_the_workspace(root: &Path, args: &[&str]) -> Vec<String> {
    let alone = resolved_features(root, args);
    let all = resolved_features(root, &["--workspace", "-e", "dev"]);
    assert!(alone.len() > 50, "{alone:?}");
    alone
        .iter()
        .filter(|(k, f)| all.get(*k) != Some(f))
        .map(|(k, f)| format!("{k}: alone {f:?}, in the workspace {:?}", all.get(k)))
        .collect()
}

#[test]
fn the_python_extension_alone_resolves_the_features_of_the_whole_workspace() {
    // maturin builds `-p pamexo-py` alone; with the workspace's features it reuses the
    // workspace build's artifacts (docs/decisions.md, D91)
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let differ = differ_from_the_workspace(&root, &["-p", "pamexo-py"]);
    assert!(differ.is_empty(), "{}", differ.join("\n"));
}
