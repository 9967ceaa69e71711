//! The catalogue built into the binary: every vehicle file, its tables, the autopilots'
//! parameter files, the scenarios, campaigns and worlds (`params/`, `scenarios/`, `campaigns/`,
//! `worlds/`; `build.rs` lists them), so that
//! a bare name (`bluerov2`, `sea_state_3_boats`) works from any directory and from an
//! installed binary.
//!
//! A built-in file has a path under [`ROOT`] (`builtin:/params/vehicles/otter.toml`), so that
//! a vehicle file's relative paths to its tables resolve as they do on disk. [`read`] is how
//! every file is read: from disk first — a path on disk always wins — and from the catalogue
//! only when there is no such file.

use std::io;
use std::path::{Component, Path, PathBuf};

mod files {
    include!(concat!(env!("OUT_DIR"), "/catalogue_files.rs"));
}

/// Where built-in files appear to be.
pub const ROOT: &str = "builtin:";

/// The git description of the tree the binary was built from ("unknown" outside a checkout).
pub const GIT_DESCRIPTION: &str = env!("MARINE_SITL_GIT");

/// Reads a file from disk, or from the catalogue if the path is a built-in one that is not on
/// disk.
pub fn read(path: &Path) -> io::Result<String> {
    match std::fs::read_to_string(path) {
        Err(e) if e.kind() == io::ErrorKind::NotFound => builtin(path).map(str::to_string).ok_or(e),
        other => other,
    }
}

/// The built-in text at this path (`builtin:/…`), if there is one.
pub fn builtin(path: &Path) -> Option<&'static str> {
    let rel = normalise(path.strip_prefix(ROOT).ok()?)?;
    files::FILES
        .iter()
        .find(|(p, _)| Path::new(p) == rel)
        .map(|(_, text)| *text)
}

/// `a/b/../c` as `a/c`, lexically (the catalogue has no links); `None` above the root.
fn normalise(path: &Path) -> Option<PathBuf> {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::Normal(p) => out.push(p),
            Component::ParentDir => {
                if !out.pop() {
                    return None;
                }
            }
            Component::CurDir | Component::RootDir | Component::Prefix(_) => {}
        }
    }
    Some(out)
}

/// `file`, relative to the file `beside` (a vehicle file's tables), as a path: an absolute or
/// built-in one as it is; beside a built-in file, a built-in path without `..` (`builtin:/params/actuators/
/// t200.csv`, not `builtin:/params/vehicles/../actuators/t200.csv`).
pub fn beside(beside: &Path, file: &str) -> PathBuf {
    let p = Path::new(file);
    if p.is_absolute() || p.starts_with(ROOT) {
        return p.to_path_buf();
    }
    let joined = beside.parent().unwrap_or(Path::new(".")).join(p);
    match joined.strip_prefix(ROOT).ok().and_then(normalise) {
        Some(rel) => Path::new(ROOT).join(rel),
        None => joined,
    }
}

/// The built-in path of a repository-relative one (`params/vehicles/otter.toml`).
pub fn path(rel: &str) -> PathBuf {
    Path::new(ROOT).join(rel)
}

/// Whether a path is a built-in one.
pub fn is_builtin(path: &Path) -> bool {
    path.starts_with(ROOT)
}

/// The catalogue's vehicle names (`params/vehicles/<name>.toml`), sorted.
pub fn vehicles() -> Vec<&'static str> {
    names_in("params/vehicles/")
}

/// The catalogue's scenario names (`scenarios/<name>.toml`), sorted.
pub fn scenarios() -> Vec<&'static str> {
    names_in("scenarios/")
}

fn names_in(dir: &str) -> Vec<&'static str> {
    files::FILES
        .iter()
        .filter_map(|(p, _)| p.strip_prefix(dir)?.strip_suffix(".toml"))
        .filter(|n| !n.contains('/'))
        .collect()
}

/// A vehicle argument as a path: the file on disk if there is one, else the catalogue's vehicle
/// of that name (`bluerov2`, `bluerov2.toml`); otherwise the argument as given, so that
/// reading it says it does not exist.
pub fn vehicle(arg: &Path) -> PathBuf {
    resolve(arg, "params/vehicles/")
}

/// A scenario argument as a path, as [`vehicle`] (`sea_state_3_boats` → `scenarios/…`).
pub fn scenario(arg: &Path) -> PathBuf {
    resolve(arg, "scenarios/")
}

/// A world argument as a path, as [`vehicle`] (`ship_and_rov` → `worlds/…`).
pub fn world(arg: &Path) -> PathBuf {
    resolve(arg, "worlds/")
}

/// The catalogue's world names (`worlds/<name>.toml`), sorted.
pub fn worlds() -> Vec<&'static str> {
    names_in("worlds/")
}

fn resolve(arg: &Path, dir: &str) -> PathBuf {
    if arg.is_file() || arg.components().count() != 1 {
        return arg.to_path_buf();
    }
    let Some(name) = arg.to_str() else {
        return arg.to_path_buf();
    };
    let name = name.strip_suffix(".toml").unwrap_or(name);
    let rel = format!("{dir}{name}.toml");
    if files::FILES.iter().any(|(p, _)| *p == rel) {
        path(&rel)
    } else {
        arg.to_path_buf()
    }
}

/// What to say when a bare name is neither a file nor a catalogue entry.
pub fn unknown_vehicle_hint(arg: &Path) -> Option<String> {
    (!arg.is_file() && arg.components().count() == 1).then(|| {
        format!(
            "`{}` is neither a file nor a vehicle of the catalogue ({})",
            arg.display(),
            vehicles().join(", ")
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths_resolve_inside_the_catalogue() {
        let table = path("params/vehicles/../actuators/t200.csv");
        assert!(builtin(&table).is_some_and(|t| t.contains("pwm")));
        assert!(builtin(&path("../outside.toml")).is_none());
        assert!(builtin(Path::new("params/vehicles/otter.toml")).is_none());
        assert_eq!(
            beside(&path("params/vehicles/otter.toml"), "../actuators/t200.csv"),
            path("params/actuators/t200.csv")
        );
        assert_eq!(
            beside(Path::new("my/boat.toml"), "../t200.csv"),
            Path::new("my/../t200.csv")
        );
    }

    #[test]
    fn names_find_the_catalogue_and_files_win() {
        assert_eq!(
            vehicle(Path::new("otter")),
            path("params/vehicles/otter.toml")
        );
        assert_eq!(
            vehicle(Path::new("otter.toml")),
            path("params/vehicles/otter.toml")
        );
        assert_eq!(scenario(Path::new("calm")), path("scenarios/calm.toml"));
        assert_eq!(
            vehicle(Path::new("no_such_boat")),
            Path::new("no_such_boat")
        );
        // A path with a folder is never looked up in the catalogue.
        let here = Path::new("src/lib.rs");
        assert_eq!(vehicle(here), here);
        assert!(vehicles().contains(&"bluerov2_heavy"));
        assert!(scenarios().contains(&"sea_state_3_boats"));
    }
}
