//! The command lines of README.md and docs/*.md, read out of their fenced blocks and run, so
//! that the docs cannot drift from the code. A block's info string says how it runs:
//!
//! - `sh`: one bash script (`set -e`), run to its end (exit 0, within 180 s; 30 min for one
//!   that needs an autopilot, which may fly a campaign).
//! - `sh server`: each command in turn; `marine-sitl launch` is waited for until it prints
//!   its ready line, `marine-sitl run`/`bench` and an autopilot binary are left running after
//!   a moment (they must still be running), anything else must run to its end with exit 0.
//!   At the block's end every one left running gets SIGINT, as a user's Ctrl-C, and
//!   `marine-sitl run` and `launch` must then exit 0.
//! - `console`: `$ COMMAND` lines, each followed by lines its output must contain, in order.
//! - `sh ardupilot`, `sh px4` (`… server`): need that autopilot; `tests/interop.rs` runs them
//!   when `ARDUPILOT_DIR` / `PX4_BUILD_DIR` are set.
//! - `sh setup`: installing and building (rustup, cargo install, test and bench): not run here,
//!   since this is cargo's own test run and CI runs the rest.
//! - anything else (`text`, `toml`): not run.
//!
//! Every block runs in a scratch directory that looks like a checkout (`params`, `scenarios`,
//! `tools` and `tests` linked in; a `docs/img` of its own), with `marine-sitl` on the PATH
//! being the binary under test; the blocks of one page run in order in the same directory, as
//! a reader would type them.

#![allow(dead_code)] // each test binary that includes it uses a part

use std::io::{BufRead, BufReader};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The pages whose commands are run: README.md and every chapter of docs/ (tests/docs.rs has a
/// test for each, and fails on a chapter missing here).
pub const PAGES: &[&str] = &[
    "README.md",
    "docs/getting-started.md",
    "docs/launch.md",
    "docs/vehicles.md",
    "docs/ardupilot.md",
    "docs/px4.md",
    "docs/scripts.md",
    "docs/seeing.md",
    "docs/sea-and-faults.md",
    "docs/navigation.md",
    "docs/tether.md",
    "docs/fleets.md",
    "docs/speed.md",
    "docs/robustness.md",
    "docs/campaigns.md",
    "docs/signing.md",
    "docs/physics.md",
    "docs/protocols.md",
];

/// Server blocks bind the documented default ports (9002, 4560, 14560, 8765): one at a time.
static PORTS: Mutex<()> = Mutex::new(());

/// How a block runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Script,
    Server,
    Console,
    /// Not run by anyone (setup, text, files).
    Shown,
}

/// Which autopilot a block needs, if any.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Needs {
    Nothing,
    ArduPilot,
    Px4,
}

#[derive(Debug, Clone)]
pub struct Block {
    pub file: String,
    /// The line of its opening fence (1-based).
    pub line: usize,
    pub info: String,
    pub kind: Kind,
    pub needs: Needs,
    pub text: String,
}

/// The fenced blocks of a markdown file.
pub fn blocks(path: &Path) -> Vec<Block> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let file = path
        .strip_prefix(super::repo())
        .unwrap_or(path)
        .display()
        .to_string();
    let mut out = Vec::new();
    let mut open: Option<(usize, String, String)> = None;
    for (n, line) in text.lines().enumerate() {
        match (&mut open, line.trim_start().strip_prefix("```")) {
            (None, Some(info)) => open = Some((n + 1, info.trim().to_string(), String::new())),
            (Some(_), Some(rest)) if rest.trim().is_empty() => {
                let (line, info, body) = open.take().unwrap();
                let words: Vec<&str> = info.split_whitespace().collect();
                let needs = if words.contains(&"ardupilot") {
                    Needs::ArduPilot
                } else if words.contains(&"px4") {
                    Needs::Px4
                } else {
                    Needs::Nothing
                };
                let kind = match words.first().copied() {
                    Some("sh") if words.contains(&"setup") => Kind::Shown,
                    Some("sh") if words.contains(&"server") => Kind::Server,
                    Some("sh") => Kind::Script,
                    Some("console") => Kind::Console,
                    _ => Kind::Shown,
                };
                out.push(Block {
                    file: file.clone(),
                    line,
                    info,
                    kind,
                    needs,
                    text: body,
                });
            }
            (Some((_, _, body)), _) => {
                body.push_str(line);
                body.push('\n');
            }
            (None, None) => {}
        }
    }
    assert!(open.is_none(), "{file}: a fenced block is never closed");
    out
}

/// The info strings a block may have: how it runs must be said.
pub const KNOWN_INFO: &[&str] = &[
    "sh",
    "sh server",
    "sh setup",
    "sh ardupilot",
    "sh ardupilot server",
    "sh px4",
    "sh px4 server",
    "console",
    "text",
    "toml",
    "json",
    "csv",
    "rust",
];

/// A block's commands: continuation lines joined, comments and blank lines left out.
pub fn commands(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut current = String::new();
    for raw in text.lines() {
        let line = raw.trim_end();
        if current.is_empty() && (line.trim().is_empty() || line.trim_start().starts_with('#')) {
            continue;
        }
        let (body, continued) = match line.strip_suffix('\\') {
            Some(b) => (b, true),
            None => (line, false),
        };
        // A comment at the end of a line is the shell's business; keep the line whole.
        current
            .push_str(body.trim_start_matches(|c: char| c.is_whitespace() && current.is_empty()));
        if continued {
            current.push(' ');
        } else {
            out.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        out.push(current);
    }
    out
}

/// A directory that looks like a checkout, for one page's blocks.
pub struct Scratch {
    pub dir: PathBuf,
    path_env: String,
}

impl Scratch {
    pub fn new(name: &str) -> Scratch {
        let dir =
            std::env::temp_dir().join(format!("marine-sitl-docs-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("docs/img")).unwrap();
        std::fs::create_dir_all(dir.join("bin")).unwrap();
        std::fs::create_dir_all(dir.join("config")).unwrap();
        let repo = super::repo();
        for d in ["params", "scenarios", "tools", "tests"] {
            std::os::unix::fs::symlink(repo.join(d), dir.join(d)).unwrap();
        }
        std::os::unix::fs::symlink(
            env!("CARGO_BIN_EXE_marine-sitl"),
            dir.join("bin/marine-sitl"),
        )
        .unwrap();
        let path_env = format!(
            "{}:{}",
            dir.join("bin").display(),
            std::env::var("PATH").unwrap_or_default()
        );
        Scratch { dir, path_env }
    }

    fn command(&self, line: &str) -> Command {
        let mut c = Command::new("bash");
        c.arg("-c")
            .arg(line)
            .current_dir(&self.dir)
            .env("PATH", &self.path_env)
            // `setup` writes here, not into the user's config.
            .env("XDG_CONFIG_HOME", self.dir.join("config"))
            // No terminal: plain lines, no colours.
            .stdin(Stdio::null())
            .process_group(0);
        // A test run started in the background (`cargo test … &` from a script) inherits
        // SIGINT ignored, and so would every command here: ArduSub, which leaves SIGINT to
        // its default, then never stops on the Ctrl-C the block ends with. A reader's shell
        // gives its commands the default; so does this.
        // SAFETY: signal() is async-signal-safe, and nothing else runs between fork and exec.
        unsafe {
            c.pre_exec(|| {
                libc::signal(libc::SIGINT, libc::SIG_DFL);
                libc::signal(libc::SIGQUIT, libc::SIG_DFL);
                Ok(())
            });
        }
        c
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// Whether the Python tools' packages are there (blocks that use them are skipped otherwise).
pub fn python_tools() -> bool {
    super::python_modules_available(
        &["pymavlink", "matplotlib", "mcap"],
        "the docs' Python commands",
    )
}

/// Runs every block of `page` that needs `needs`, in order, in one scratch directory. Returns
/// how many blocks ran.
pub fn run_page(page: &str, needs: Needs) -> usize {
    let path = super::repo().join(page);
    let scratch = Scratch::new(&page.replace(['/', '.'], "-"));
    let python = python_tools();
    let mut ran = 0;
    let all = blocks(&path);
    // A reader who has the autopilot types the page's other commands too: those before its
    // last autopilot block run first (a key file, a campaign's open-loop run), uncounted.
    let last = all
        .iter()
        .rposition(|b| b.kind != Kind::Shown && b.needs == needs);
    for (i, b) in all.into_iter().enumerate() {
        let ours = b.needs == needs;
        let before =
            needs != Needs::Nothing && b.needs == Needs::Nothing && last.is_some_and(|l| i < l);
        if b.kind == Kind::Shown || !(ours || before) {
            continue;
        }
        if b.text.contains("python3 tools/") && !python {
            eprintln!(
                "{}:{}: skipped (the Python tools' packages are not installed)",
                b.file, b.line
            );
            continue;
        }
        let text = substitute(&b.text);
        match b.kind {
            Kind::Script => run_script(&scratch, &b, &text),
            Kind::Server => run_servers(&scratch, &b, &text),
            Kind::Console => run_console(&scratch, &b, &text),
            Kind::Shown => unreachable!(),
        }
        if ours {
            ran += 1;
        }
    }
    ran
}

/// The documented home-directory builds, as this machine's.
fn substitute(text: &str) -> String {
    let mut t = text.to_string();
    if let Ok(d) = std::env::var("PX4_BUILD_DIR") {
        t = t.replace("~/PX4-Autopilot/build/px4_sitl_default", &d);
    }
    if let Ok(d) = std::env::var("ARDUPILOT_DIR") {
        t = t.replace("~/ardupilot", &d);
    }
    t
}

/// A process group's output, collected by threads, and the lines as they come.
struct Running {
    child: Child,
    lines: mpsc::Receiver<String>,
    output: std::sync::Arc<Mutex<String>>,
    line: String,
}

fn spawn(scratch: &Scratch, line: &str) -> Running {
    let mut child = scratch
        .command(line)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let output = std::sync::Arc::new(Mutex::new(String::new()));
    let (tx, rx) = mpsc::channel();
    for (stream, tx) in [
        (
            Box::new(child.stdout.take().unwrap()) as Box<dyn std::io::Read + Send>,
            Some(tx),
        ),
        (Box::new(child.stderr.take().unwrap()), None),
    ] {
        let out = output.clone();
        std::thread::spawn(move || {
            for l in BufReader::new(stream).lines().map_while(Result::ok) {
                out.lock().unwrap().push_str(&format!("{l}\n"));
                if let Some(tx) = &tx {
                    let _ = tx.send(l);
                }
            }
        });
    }
    Running {
        child,
        lines: rx,
        output,
        line: line.to_string(),
    }
}

impl Running {
    fn wait(&mut self, limit: Duration) -> Option<std::process::ExitStatus> {
        let deadline = Instant::now() + limit;
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                // The reading threads finish with the pipes.
                std::thread::sleep(Duration::from_millis(50));
                return Some(s);
            }
            if Instant::now() > deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn signal(&self, signal: i32) {
        // SAFETY: kill has no memory effects; the negative pid is the block's process group.
        unsafe {
            libc::kill(-(self.child.id() as i32), signal);
        }
    }

    fn output(&self) -> String {
        self.output.lock().unwrap().clone()
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            self.signal(libc::SIGKILL);
            let _ = self.child.wait();
        }
    }
}

/// How long a script block may take: one that needs an autopilot may fly a whole campaign
/// against it (the sea-state sweep is 60 cases, about 16 minutes at -j 2).
fn script_limit(b: &Block) -> Duration {
    match b.needs {
        Needs::Nothing => Duration::from_secs(180),
        Needs::ArduPilot | Needs::Px4 => Duration::from_secs(1800),
    }
}

fn run_script(scratch: &Scratch, b: &Block, text: &str) {
    let mut r = spawn(scratch, &format!("set -e\n{text}"));
    let limit = script_limit(b);
    match r.wait(limit) {
        Some(s) if s.success() => {}
        Some(s) => panic!(
            "{}:{}: `{}` failed ({s}):\n{}",
            b.file,
            b.line,
            b.info,
            r.output()
        ),
        None => panic!(
            "{}:{}: still running after {} s:\n{}",
            b.file,
            b.line,
            limit.as_secs(),
            r.output()
        ),
    }
}

/// What a server block's command is.
fn is_server(line: &str) -> Option<Duration> {
    let words: Vec<&str> = line.split_whitespace().collect();
    let marine = words
        .iter()
        .position(|w| *w == "marine-sitl")
        .and_then(|i| words.get(i + 1).copied());
    match marine {
        Some("run") | Some("bench") => Some(Duration::from_millis(1500)),
        _ if ["/bin/ardusub", "/bin/ardurover", "/bin/px4"]
            .iter()
            .any(|b| line.contains(b)) =>
        {
            Some(Duration::from_secs(3))
        }
        _ => None,
    }
}

fn run_servers(scratch: &Scratch, b: &Block, text: &str) {
    let _ports = PORTS.lock().unwrap_or_else(|e| e.into_inner());
    let mut servers: Vec<Running> = Vec::new();
    let fail = |what: String, servers: &[Running]| -> ! {
        let mut out = String::new();
        for s in servers {
            out.push_str(&format!("--- `{}`:\n{}", s.line, s.output()));
        }
        panic!("{}:{}: {what}\n{out}", b.file, b.line)
    };
    for line in commands(text) {
        let launch = line
            .split_whitespace()
            .collect::<Vec<_>>()
            .windows(2)
            .any(|w| w == ["marine-sitl", "launch"]);
        if launch {
            let r = spawn(scratch, &line);
            let deadline = Instant::now() + Duration::from_secs(240);
            let mut ready = false;
            while Instant::now() < deadline && !ready {
                match r.lines.recv_timeout(Duration::from_millis(200)) {
                    Ok(l) => ready = l.starts_with("ready after"),
                    Err(mpsc::RecvTimeoutError::Disconnected) => break,
                    Err(mpsc::RecvTimeoutError::Timeout) => {}
                }
            }
            servers.push(r);
            if !ready {
                fail(format!("`{line}` was never ready"), &servers);
            }
        } else if let Some(settle) = is_server(&line) {
            let mut r = spawn(scratch, &line);
            if let Some(s) = r.wait(settle) {
                servers.push(r);
                fail(
                    format!("`{line}` exited ({s}) instead of serving"),
                    &servers,
                );
            }
            servers.push(r);
        } else {
            let mut r = spawn(scratch, &line);
            match r.wait(Duration::from_secs(180)) {
                Some(s) if s.success() => {}
                other => {
                    let out = r.output();
                    servers.push(r);
                    fail(format!("`{line}` ended with {other:?}:\n{out}"), &servers);
                }
            }
        }
    }
    // Ctrl-C, last started first.
    while let Some(mut s) = servers.pop() {
        s.signal(libc::SIGINT);
        let status = s.wait(Duration::from_secs(15));
        // run and launch close their outputs on Ctrl-C and exit 0 (bench just stops).
        let words: Vec<&str> = s.line.split_whitespace().collect();
        let ours = words
            .windows(2)
            .any(|w| w[0] == "marine-sitl" && (w[1] == "run" || w[1] == "launch"));
        match status {
            None => {
                servers.push(s);
                fail("did not stop within 15 s of SIGINT".into(), &servers)
            }
            Some(st) if ours && !st.success() => {
                let line = s.line.clone();
                servers.push(s);
                fail(format!("`{line}` exited with {st} on SIGINT"), &servers)
            }
            Some(_) => {}
        }
    }
}

fn run_console(scratch: &Scratch, b: &Block, text: &str) {
    let mut command: Option<String> = None;
    let mut expected: Vec<String> = Vec::new();
    let check = |command: &str, expected: &[String]| {
        let mut r = spawn(scratch, command);
        if r.wait(Duration::from_secs(180)).is_none() {
            panic!(
                "{}:{}: `{command}` still running after 180 s",
                b.file, b.line
            );
        }
        let out = r.output();
        let mut lines = out.lines().map(str::trim_end);
        for want in expected {
            if !lines.any(|l| l == want.trim_end()) {
                panic!(
                    "{}:{}: `{command}` did not print, in order:\n{want}\nIt printed:\n{out}",
                    b.file, b.line
                );
            }
        }
    };
    for line in text.lines() {
        if let Some(c) = line.strip_prefix("$ ") {
            if let Some(prev) = command.take() {
                check(&prev, &expected);
            }
            command = Some(c.to_string());
            expected.clear();
        } else if !line.trim().is_empty() {
            expected.push(line.to_string());
        }
    }
    if let Some(prev) = command {
        check(&prev, &expected);
    }
}
