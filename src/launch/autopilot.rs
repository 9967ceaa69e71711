//! The autopilot a vehicle is launched with: where its build is (a flag, an environment
//! variable, or what `marine-sitl setup` remembered), the parameter files it boots with, and
//! its command line — what the interop matrix proved for each vehicle and frame.

use super::process::ProcessSpec;
use crate::config::schema::ArduPilotBinary;
use crate::math::GeoPoint;
use crate::vehicle::{ArduPilotSetup, Px4Setup};
use std::path::{Path, PathBuf};

/// ArduPilot's own default parameter files, inside its tree.
const ARDUPILOT_DEFAULTS: &str = "Tools/autotest/default_params";

/// An ArduPilot SITL build: the binary, and the tree its default parameter files come from.
#[derive(Debug, Clone, PartialEq)]
pub struct ArduPilotBuild {
    pub binary: PathBuf,
    pub tree: Option<PathBuf>,
}

/// A PX4 SITL build (`…/build/px4_sitl_default`): `bin/px4` and its `etc/`.
#[derive(Debug, Clone, PartialEq)]
pub struct Px4Build {
    pub binary: PathBuf,
    pub build: PathBuf,
}

/// Where to look for a build, first found wins: `--autopilot-bin`, the `--ardupilot`/`--px4`
/// flag, the environment variable, what `setup` remembered.
#[derive(Debug, Clone, Default)]
pub struct Search {
    pub binary: Option<PathBuf>,
    pub flag: Option<PathBuf>,
    pub env: Option<PathBuf>,
    pub remembered: Option<PathBuf>,
}

impl Search {
    /// The directories to try, each with where it came from.
    fn dirs(&self, flag: &str, env: &str) -> Vec<(PathBuf, String)> {
        let mut out = Vec::new();
        if let Some(d) = &self.flag {
            out.push((d.clone(), flag.to_string()));
        }
        if let Some(d) = &self.env {
            out.push((d.clone(), env.to_string()));
        }
        if let Some(d) = &self.remembered {
            out.push((
                d.clone(),
                format!("{} (marine-sitl setup)", remembered_file().display()),
            ));
        }
        out
    }
}

/// Finds ArduPilot's `binary` (ardusub, ardurover).
pub fn find_ardupilot(binary: ArduPilotBinary, search: &Search) -> Result<ArduPilotBuild, String> {
    if let Some(b) = &search.binary {
        return if b.is_file() {
            // build/sitl/bin/ardusub → the tree three levels up, if it is one.
            let tree = b
                .ancestors()
                .nth(4)
                .filter(|t| t.join(ARDUPILOT_DEFAULTS).is_dir())
                .map(Path::to_path_buf);
            Ok(ArduPilotBuild {
                binary: b.clone(),
                tree,
            })
        } else {
            Err(format!("--autopilot-bin {}: no such file", b.display()))
        };
    }
    let mut tried = Vec::new();
    for (dir, from) in search.dirs("--ardupilot", "ARDUPILOT_DIR") {
        let bin = dir.join("build/sitl/bin").join(binary.as_str());
        if bin.is_file() {
            return Ok(ArduPilotBuild {
                binary: bin,
                tree: Some(dir),
            });
        }
        tried.push(format!("{} ({from}): no {}", dir.display(), bin.display()));
    }
    Err(not_found(
        &format!("ArduPilot's {}", binary.as_str()),
        &tried,
        "--ardupilot DIR (an ArduPilot tree with build/sitl/bin/ardusub and ardurover), or ARDUPILOT_DIR",
        "marine-sitl setup ardupilot --dir DIR",
        "docs/ardupilot.md, \"Getting ArduPilot SITL\"",
    ))
}

/// Finds PX4's `bin/px4`: the flag or variable may name the build (`…/build/px4_sitl_default`)
/// or the PX4 tree it is in.
pub fn find_px4(search: &Search) -> Result<Px4Build, String> {
    if let Some(b) = &search.binary {
        let build = b.parent().and_then(Path::parent).map(Path::to_path_buf);
        return match build {
            Some(build) if b.is_file() && build.join("etc").is_dir() => Ok(Px4Build {
                binary: b.clone(),
                build,
            }),
            _ => Err(format!(
                "--autopilot-bin {}: not a PX4 build's bin/px4 (with etc/ beside bin/)",
                b.display()
            )),
        };
    }
    let mut tried = Vec::new();
    for (dir, from) in search.dirs("--px4", "PX4_BUILD_DIR") {
        for build in [dir.clone(), dir.join("build/px4_sitl_default")] {
            let bin = build.join("bin/px4");
            if bin.is_file() && build.join("etc").is_dir() {
                return Ok(Px4Build { binary: bin, build });
            }
        }
        tried.push(format!("{} ({from}): no bin/px4", dir.display()));
    }
    Err(not_found(
        "PX4 SITL",
        &tried,
        "--px4 DIR (PX4's build/px4_sitl_default), or PX4_BUILD_DIR",
        "marine-sitl setup px4 --dir DIR",
        "docs/px4.md, \"Getting PX4 SITL\"",
    ))
}

fn not_found(what: &str, tried: &[String], give: &str, setup: &str, docs: &str) -> String {
    let mut text = format!("{what} was not found");
    if tried.is_empty() {
        text.push_str(" (no place to look was given).");
    } else {
        text.push_str(". Looked in:");
        for t in tried {
            text.push_str("\n    ");
            text.push_str(t);
        }
    }
    text.push_str(&format!(
        "\n  Give {give}; or remember one with `{setup}`.\n  \
         To build one: {docs}. Or `--autopilot none` runs the simulator alone."
    ));
    text
}

/// `setup`'s memory: `$XDG_CONFIG_HOME/marine-sitl/autopilots.toml` (or `~/.config/…`).
pub fn remembered_file() -> PathBuf {
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))
        .unwrap_or_else(|| PathBuf::from("."));
    base.join("marine-sitl").join("autopilots.toml")
}

/// What `setup` remembered.
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Remembered {
    /// The ArduPilot tree.
    pub ardupilot: Option<PathBuf>,
    /// The PX4 build (`…/build/px4_sitl_default`).
    pub px4: Option<PathBuf>,
}

impl Remembered {
    /// Reads the file (nothing remembered if there is none); a file that does not parse is an
    /// error that names it.
    pub fn load(path: &Path) -> Result<Remembered, String> {
        match std::fs::read_to_string(path) {
            Ok(text) => toml::from_str(&text)
                .map_err(|e| format!("{}: {}", path.display(), e.to_string().trim_end())),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Remembered::default()),
            Err(e) => Err(format!("{}: {e}", path.display())),
        }
    }

    pub fn save(&self, path: &Path) -> Result<(), String> {
        let io = |e: std::io::Error| format!("{}: {e}", path.display());
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let mut text = String::from(
            "# Where `marine-sitl launch` finds the autopilots (written by `marine-sitl setup`).\n",
        );
        for (key, value) in [("ardupilot", &self.ardupilot), ("px4", &self.px4)] {
            if let Some(v) = value {
                // A JSON string is a TOML basic string (the same escapes).
                let quoted =
                    serde_json::to_string(&v.display().to_string()).map_err(|e| e.to_string())?;
                text.push_str(&format!("{key} = {quoted}\n"));
            }
        }
        std::fs::write(path, text).map_err(io)
    }
}

/// `NAME=VALUE` from `--param`: an autopilot parameter's name (letters, digits, `_`; at most
/// 16, as both autopilots store them) and a number.
pub fn parse_param(text: &str) -> Result<(String, String), String> {
    let Some((name, value)) = text.split_once('=') else {
        return Err(format!("--param {text}: expected NAME=VALUE"));
    };
    let (name, value) = (name.trim(), value.trim());
    let good_name = !name.is_empty()
        && name.len() <= 16
        && name
            .chars()
            .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_');
    if !good_name {
        return Err(format!(
            "--param {text}: `{name}` is not a parameter name (upper-case letters, digits and _, at most 16)"
        ));
    }
    if !value.parse::<f64>().is_ok_and(f64::is_finite) {
        return Err(format!("--param {text}: `{value}` is not a number"));
    }
    Ok((name.to_string(), value.to_string()))
}

/// A parameter file to hand to the autopilot: its name in the run directory and its text.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamFile {
    pub name: String,
    /// Where it came from (ArduPilot's tree, our file on disk or built in, or the flags).
    pub source: String,
    pub text: String,
}

/// ArduPilot's `--defaults` files, in order: its own default files, ours, the launcher's own
/// additions (`extra`: the DVL set-up, the ground-station port), then `--param` overrides.
/// Numbered so that the run directory lists them in the order they apply.
pub fn ardupilot_param_files(
    setup: &ArduPilotSetup,
    build: &ArduPilotBuild,
    extra: &[PathBuf],
    own_lines: &[String],
    overrides: &[(String, String)],
) -> Result<Vec<ParamFile>, String> {
    let mut files = Vec::new();
    for d in &setup.defaults {
        let Some(tree) = &build.tree else {
            return Err(format!(
                "ArduPilot's own {d} is in its tree's {ARDUPILOT_DEFAULTS}/, and {} is not in one: give --ardupilot DIR",
                build.binary.display()
            ));
        };
        let path = tree.join(ARDUPILOT_DEFAULTS).join(d);
        let text =
            std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        files.push((d.clone(), path.display().to_string(), text));
    }
    for p in setup.params.iter().chain(extra) {
        let text = crate::catalogue::read(p).map_err(|e| {
            format!(
                "{}: cannot read: {e} (a parameter file the vehicle file's [ardupilot] params names)",
                p.display()
            )
        })?;
        let name = p
            .file_name()
            .map_or("params.parm".into(), |n| n.to_string_lossy().into_owned());
        files.push((name, p.display().to_string(), text));
    }
    if !own_lines.is_empty() {
        let mut text = String::from("# marine-sitl launch: the ports it set up\n");
        for l in own_lines {
            text.push_str(l);
            text.push('\n');
        }
        files.push(("launch.parm".into(), "marine-sitl launch".into(), text));
    }
    if !overrides.is_empty() {
        let mut text = String::from("# marine-sitl launch --param\n");
        for (k, v) in overrides {
            text.push_str(&format!("{k} {v}\n"));
        }
        files.push(("overrides.parm".into(), "--param".into(), text));
    }
    Ok(files
        .into_iter()
        .enumerate()
        .map(|(i, (name, source, text))| ParamFile {
            name: format!("{}-{name}", i + 1),
            source,
            text,
        })
        .collect())
}

/// PX4's parameter overrides as its environment: our `export PX4_PARAM_NAME=VALUE` files, then
/// `--param` (PX4 reads `PX4_PARAM_*` at boot, over the airframe's defaults).
pub fn px4_param_env(
    setup: &Px4Setup,
    extra: &[PathBuf],
    overrides: &[(String, String)],
) -> Result<Vec<(String, String)>, String> {
    let mut env = Vec::new();
    for p in setup.params.iter().chain(extra) {
        let text = crate::catalogue::read(p).map_err(|e| {
            format!(
                "{}: cannot read: {e} (a parameter file the vehicle file's [px4] params names)",
                p.display()
            )
        })?;
        for (n, raw) in text.lines().enumerate() {
            let line = raw.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let parsed = line
                .strip_prefix("export ")
                .and_then(|l| l.split_once('='))
                .filter(|(k, v)| k.starts_with("PX4_PARAM_") && !v.trim().is_empty());
            let Some((k, v)) = parsed else {
                return Err(format!(
                    "{}:{}: expected `export PX4_PARAM_NAME=VALUE`, got `{line}`",
                    p.display(),
                    n + 1
                ));
            };
            set(&mut env, k.trim(), v.trim());
        }
    }
    for (k, v) in overrides {
        set(&mut env, &format!("PX4_PARAM_{k}"), v);
    }
    Ok(env)
}

/// Sets `key` in an ordered environment, a later value replacing an earlier one in place.
fn set(env: &mut Vec<(String, String)>, key: &str, value: &str) {
    match env.iter_mut().find(|(k, _)| k == key) {
        Some(e) => e.1 = value.to_string(),
        None => env.push((key.to_string(), value.to_string())),
    }
}

/// The ports an instance uses: `-I N` (ArduPilot) and `-i N` (PX4) move them all.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ports {
    pub instance: u16,
}

impl Ports {
    /// ArduPilot's SERIALn TCP ports: 5760 + n (0, 2, 3, …) + 10·N.
    pub fn ardupilot_serial(self, n: u16) -> u16 {
        5760 + n + 10 * self.instance
    }
    /// Where ArduPilot sends its JSON servo packets: 9002 + 10·N.
    pub fn ardupilot_json(self) -> u16 {
        crate::link::ardupilot::port_for_instance(self.instance)
    }
    /// PX4's simulator TCP port: 4560 + N.
    pub fn px4_simulator(self) -> u16 {
        4560 + self.instance
    }
    /// PX4's ground-station UDP port (it sends to 14550 from here): 18570 + N.
    pub fn px4_gcs(self) -> u16 {
        18570 + self.instance
    }
    /// Where PX4's onboard (API) link sends, unasked: 14540 + N (14549 past 9).
    pub fn px4_onboard_remote(self) -> u16 {
        if self.instance > 9 {
            14549
        } else {
            14540 + self.instance
        }
    }
}

/// ArduPilot's command line: JSON physics from us, the vehicle file's home, our parameter
/// files, SERIAL0 that never waits for a client, the instance's ports.
#[allow(clippy::too_many_arguments)]
pub fn ardupilot_spec(
    build: &ArduPilotBuild,
    ports: Ports,
    home: &GeoPoint,
    speedup: f64,
    defaults: &[PathBuf],
    serial: &[(u8, String)],
    extra_args: &[String],
    cwd: &Path,
) -> ProcessSpec {
    let mut args: Vec<String> = vec![
        // A fresh EEPROM each run: the parameter files are the whole configuration.
        "-w".into(),
        "--model".into(),
        "JSON:127.0.0.1".into(),
        // Some builds leave SIM_SPEEDUP at −1 without it, and ArduSub then dies of a SIGFPE.
        "--speedup".into(),
        format_number(speedup),
        "-I".into(),
        ports.instance.to_string(),
        "--home".into(),
        format!("{},{},{},0", home.lat_deg, home.lon_deg, home.alt_m),
        "--defaults".into(),
        defaults
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(","),
        // The default `tcp:0:wait` holds the boot until a client connects to TCP 5760.
        "--serial0".into(),
        "tcp:0".into(),
    ];
    for (n, path) in serial {
        args.push(format!("--serial{n}"));
        args.push(path.clone());
    }
    args.extend(extra_args.iter().cloned());
    ProcessSpec {
        program: build.binary.clone(),
        args,
        env: Vec::new(),
        cwd: cwd.to_path_buf(),
    }
}

/// PX4's command line and environment: the airframe, no simulator of its own (its
/// simulator_mavlink connects to us on 4560 + N), the vehicle file's home, our overrides.
pub fn px4_spec(
    build: &Px4Build,
    ports: Ports,
    airframe: u32,
    home: &GeoPoint,
    params: &[(String, String)],
    extra_args: &[String],
    root: &Path,
) -> ProcessSpec {
    let mut env = vec![
        ("PX4_SYS_AUTOSTART".to_string(), airframe.to_string()),
        ("PX4_SIM_HOST_ADDR".to_string(), "127.0.0.1".to_string()),
        ("PX4_HOME_LAT".to_string(), home.lat_deg.to_string()),
        ("PX4_HOME_LON".to_string(), home.lon_deg.to_string()),
        ("PX4_HOME_ALT".to_string(), home.alt_m.to_string()),
    ];
    env.extend(params.iter().cloned());
    let mut args: Vec<String> = vec![
        "-i".into(),
        ports.instance.to_string(),
        // No interactive shell on stdin.
        "-d".into(),
        // Its working directory (parameters, logs under log/): the run directory's.
        "-w".into(),
        root.display().to_string(),
    ];
    args.extend(extra_args.iter().cloned());
    args.push(build.build.join("etc").display().to_string());
    ProcessSpec {
        program: build.binary.clone(),
        args,
        env,
        cwd: root.to_path_buf(),
    }
}

/// A number as a command line wants it: `5`, not `5.0`.
fn format_number(x: f64) -> String {
    if x.fract() == 0.0 && x.abs() < 1e15 {
        format!("{}", x as i64)
    } else {
        format!("{x}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_are_checked_names_and_numbers() {
        assert_eq!(
            parse_param("COM_RC_LOSS_T=2").unwrap(),
            ("COM_RC_LOSS_T".into(), "2".into())
        );
        assert!(parse_param("COM_RC_LOSS_T").is_err());
        assert!(parse_param("com_rc=2").is_err());
        assert!(parse_param("A_NAME_LONGER_THAN_16=1").is_err());
        assert!(parse_param("X=nan").is_err());
        assert!(parse_param("X=fast").is_err());
    }

    #[test]
    fn px4_env_files_are_read_and_flags_win() {
        let setup = Px4Setup {
            airframe: 1070,
            params: vec![crate::catalogue::path("params/px4/otter.env")],
        };
        let env = px4_param_env(&setup, &[], &[("GND_SPEED_TRIM".into(), "2".into())]).unwrap();
        assert!(env.contains(&("PX4_PARAM_CA_ROTOR0_CT".into(), "1".into())));
        let trim: Vec<_> = env
            .iter()
            .filter(|(k, _)| k == "PX4_PARAM_GND_SPEED_TRIM")
            .collect();
        assert_eq!(
            trim,
            vec![&("PX4_PARAM_GND_SPEED_TRIM".to_string(), "2".to_string())]
        );
    }

    #[test]
    fn the_ardupilot_command_is_the_one_the_interop_matrix_proved() {
        let build = ArduPilotBuild {
            binary: PathBuf::from("/ap/build/sitl/bin/ardusub"),
            tree: Some(PathBuf::from("/ap")),
        };
        let home = GeoPoint {
            lat_deg: -35.363262,
            lon_deg: 149.165237,
            alt_m: 0.0,
        };
        let spec = ardupilot_spec(
            &build,
            Ports { instance: 2 },
            &home,
            1.0,
            &[
                PathBuf::from("/run/1-sub.parm"),
                PathBuf::from("/run/2-bluerov2.parm"),
            ],
            &[(2, "tcp:3".into())],
            &["--extra".into()],
            Path::new("/run/ardupilot"),
        );
        assert_eq!(
            spec.command_line(),
            "/ap/build/sitl/bin/ardusub -w --model JSON:127.0.0.1 --speedup 1 -I 2 \
             --home -35.363262,149.165237,0,0 --defaults /run/1-sub.parm,/run/2-bluerov2.parm \
             --serial0 tcp:0 --serial2 tcp:3 --extra"
        );
        let ports = Ports { instance: 2 };
        assert_eq!(ports.ardupilot_serial(0), 5780);
        assert_eq!(ports.ardupilot_json(), 9022);
        assert_eq!(ports.px4_simulator(), 4562);
    }

    #[test]
    fn a_missing_build_says_where_it_looked_and_what_to_give() {
        let search = Search {
            flag: Some(PathBuf::from("/nowhere/ardupilot")),
            ..Search::default()
        };
        let e = find_ardupilot(ArduPilotBinary::Ardusub, &search).unwrap_err();
        assert!(e.contains("/nowhere/ardupilot (--ardupilot)"), "{e}");
        assert!(e.contains("--autopilot none"), "{e}");
        let e = find_px4(&Search::default()).unwrap_err();
        assert!(e.contains("PX4_BUILD_DIR"), "{e}");
    }
}
