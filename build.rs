//! Build script: the catalogue (every file under `params/`, `scenarios/`, `campaigns/` and `worlds/`) built into the
//! binary, so that `marine-sitl launch bluerov2` works from any directory and from a binary
//! installed with `cargo install --path .`; and the git description `run.json` records.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The folders whose files make up the catalogue (vehicle files, their tables, the autopilots'
/// parameter files, scenarios, campaigns, worlds).
const CATALOGUE: &[&str] = &["params", "scenarios", "campaigns", "worlds"];

fn main() {
    let root = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let mut files = Vec::new();
    for dir in CATALOGUE {
        println!("cargo:rerun-if-changed={dir}");
        collect(&root, &root.join(dir), &mut files);
    }
    files.sort();
    let mut code = String::from(
        "/// Every catalogue file: its path in the repository and its text.\n\
         pub static FILES: &[(&str, &str)] = &[\n",
    );
    for rel in &files {
        let _ = writeln!(
            code,
            "    ({rel:?}, include_str!(concat!(env!(\"CARGO_MANIFEST_DIR\"), \"/\", {rel:?}))),"
        );
    }
    code.push_str("];\n");
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("set by cargo"));
    std::fs::write(out.join("catalogue_files.rs"), code).expect("OUT_DIR is writable");

    // `git describe` of the tree being built, for run.json; "unknown" outside a checkout.
    // Rebuilt when HEAD moves (a commit, a checkout).
    let git = root.join(".git");
    if git.is_dir() {
        println!("cargo:rerun-if-changed=.git/HEAD");
        if let Ok(head) = std::fs::read_to_string(git.join("HEAD")) {
            if let Some(r) = head.trim().strip_prefix("ref: ") {
                println!("cargo:rerun-if-changed=.git/{r}");
            }
        }
    }
    let described = std::process::Command::new("git")
        .args(["describe", "--always", "--tags"])
        .current_dir(&root)
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".to_string());
    println!("cargo:rustc-env=MARINE_SITL_GIT={described}");
}

/// Text files under `dir`, as paths relative to `root` with `/` separators.
fn collect(root: &Path, dir: &Path, files: &mut Vec<String>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            collect(root, &path, files);
            continue;
        }
        let keep = matches!(
            path.extension().and_then(|e| e.to_str()),
            Some("toml" | "csv" | "parm" | "env" | "plan" | "waypoints")
        );
        if keep {
            let rel = path.strip_prefix(root).expect("under the root");
            let parts: Vec<String> = rel
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect();
            files.push(parts.join("/"));
        }
    }
}
