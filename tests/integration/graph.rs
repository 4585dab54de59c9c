//! The crate graph keeps the README's promises: the controller and the
//! tracker cannot link the simulator, the tracker not the learner or the
//! planner, and no process depends on the tool or on another process. Read
//! from the workspace's `Cargo.toml` files (normal dependencies only, the
//! ones a binary links), so it needs no cargo and no network.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

struct Workspace {
    /// Package name → its directory, relative to the root.
    dirs: BTreeMap<String, String>,
    /// Package name → the names of its normal dependencies.
    deps: BTreeMap<String, BTreeSet<String>>,
}

fn root() -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).to_path_buf()
}

fn read(path: &Path) -> toml::Table {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.parse()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn workspace() -> Workspace {
    let top = read(&root().join("Cargo.toml"));
    let members = top["workspace"]["members"].as_array().expect("members");
    let mut dirs = BTreeMap::new();
    let mut deps = BTreeMap::new();
    for m in members {
        let dir = m.as_str().unwrap().to_string();
        let manifest = read(&root().join(&dir).join("Cargo.toml"));
        let name = manifest["package"]["name"].as_str().unwrap().to_string();
        let normal: BTreeSet<String> = manifest
            .get("dependencies")
            .and_then(|d| d.as_table())
            .map(|t| t.keys().cloned().collect())
            .unwrap_or_default();
        dirs.insert(name.clone(), dir);
        deps.insert(name, normal);
    }
    Workspace { dirs, deps }
}

impl Workspace {
    /// Every crate `name` links in normal builds, registry crates named by
    /// the workspace's own crates included.
    fn closure(&self, name: &str) -> BTreeSet<String> {
        let mut seen = BTreeSet::new();
        let mut todo = vec![name.to_string()];
        while let Some(n) = todo.pop() {
            for d in self.deps.get(&n).into_iter().flatten() {
                if seen.insert(d.clone()) {
                    todo.push(d.clone());
                }
            }
        }
        seen
    }

    fn under(&self, prefix: &str) -> Vec<String> {
        self.dirs
            .iter()
            .filter(|(_, d)| d.starts_with(prefix))
            .map(|(n, _)| n.clone())
            .collect()
    }
}

#[test]
fn the_controller_and_the_tracker_cannot_link_the_simulator() {
    let ws = workspace();
    for process in ["som_controller", "tracker"] {
        let links = ws.closure(process);
        for banned in ["vm-world", "parry3d-f64", "vm-sim", "vm-render"] {
            assert!(
                !links.contains(banned),
                "{process} links {banned} (normal dependencies: {links:?})"
            );
        }
    }
    let tracker = ws.closure("tracker");
    for banned in [
        "vm-som",
        "vm-control",
        "vm-planner",
        "vm-mapfile",
        "nalgebra",
    ] {
        assert!(
            !tracker.contains(banned),
            "the tracker links {banned}: {tracker:?}"
        );
    }
}

#[test]
fn no_process_depends_on_the_tool_or_another_process() {
    let ws = workspace();
    let processes = ws.under("processes/");
    let tools = ws.under("tools/");
    assert!(
        processes.len() >= 5 && !tools.is_empty(),
        "{processes:?} {tools:?}"
    );
    for p in &processes {
        for d in &ws.deps[p] {
            assert!(
                !processes.contains(d) && !tools.contains(d),
                "{p} depends on {d}"
            );
        }
    }
    // Nor does any shared library crate.
    for s in ws.under("shared/") {
        for d in &ws.deps[&s] {
            assert!(
                !processes.contains(d) && !tools.contains(d),
                "{s} depends on {d}"
            );
        }
    }
}

#[test]
fn only_the_bridge_links_zenoh() {
    let ws = workspace();
    let linking: Vec<&String> = ws
        .deps
        .iter()
        .filter(|(_, d)| d.contains("zenoh"))
        .map(|(n, _)| n)
        .collect();
    assert_eq!(linking, [&"zenoh_bridge".to_string()], "{linking:?}");
}

#[test]
fn the_check_sees_a_banned_link_when_there_is_one() {
    // The check itself: a graph in which the tracker reaches parry3d through
    // the config crate, as it did before the config was split by owner.
    let mut ws = workspace();
    ws.deps
        .get_mut("vm-config")
        .unwrap()
        .insert("vm-world".into());
    assert!(ws.closure("tracker").contains("parry3d-f64"));
}
