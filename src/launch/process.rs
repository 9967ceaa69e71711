//! A process we start and are responsible for stopping: the autopilot. It runs in a process
//! group of its own (so that the terminal's Ctrl-C reaches only the launcher, which stops it in
//! order, and so that whatever it starts is stopped with it), dies with the launcher even when
//! the launcher is killed outright (Linux's parent-death signal), and writes its stdout and
//! stderr into one log file in the run directory.

use std::fs::File;
use std::io;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// What to start: the program, its arguments, the environment it gets on top of ours, and
/// where it runs.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ProcessSpec {
    pub program: PathBuf,
    pub args: Vec<String>,
    /// Only what we set (the rest is inherited).
    pub env: Vec<(String, String)>,
    pub cwd: PathBuf,
}

impl ProcessSpec {
    /// The command as one shell line (environment first), for people and for run.json.
    pub fn command_line(&self) -> String {
        let mut words: Vec<String> = self
            .env
            .iter()
            .map(|(k, v)| format!("{k}={}", shell_quote(v)))
            .collect();
        words.push(shell_quote(&self.program.display().to_string()));
        words.extend(self.args.iter().map(|a| shell_quote(a)));
        words.join(" ")
    }
}

/// `word` as a POSIX shell reads it back: bare when it is safe, in single quotes otherwise.
pub fn shell_quote(word: &str) -> String {
    let safe = !word.is_empty()
        && word
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./:,=+@%".contains(c));
    if safe {
        word.to_string()
    } else {
        format!("'{}'", word.replace('\'', r"'\''"))
    }
}

/// How a supervised process ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ended {
    /// It exited by itself (before we asked).
    Exited(ExitStatus),
    /// It stopped within the grace period after SIGTERM.
    Terminated,
    /// It was still running after the grace period: SIGKILL.
    Killed,
}

impl std::fmt::Display for Ended {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Ended::Exited(s) => write!(f, "exited by itself ({s})"),
            Ended::Terminated => write!(f, "stopped by SIGTERM"),
            Ended::Killed => write!(f, "killed (SIGKILL) after not stopping on SIGTERM"),
        }
    }
}

/// A running child we stop on every way out (also when dropped).
pub struct Supervised {
    child: Child,
    log: PathBuf,
    started: Instant,
    ended: Option<Ended>,
}

impl Supervised {
    /// Starts `spec` with stdout and stderr appended to `log`.
    pub fn spawn(spec: &ProcessSpec, log: &Path) -> io::Result<Supervised> {
        let out = File::options().create(true).append(true).open(log)?;
        let err = out.try_clone()?;
        let mut cmd = Command::new(&spec.program);
        cmd.args(&spec.args)
            .envs(spec.env.iter().map(|(k, v)| (k, v)))
            .current_dir(&spec.cwd)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .process_group(0);
        // SAFETY: prctl is async-signal-safe, the only kind of call allowed between fork and
        // exec; it touches no memory of ours.
        unsafe {
            cmd.pre_exec(|| {
                // Killed with the launcher, even by SIGKILL (the signal comes when the thread
                // that started it ends: the launcher's main thread).
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = cmd.spawn().map_err(|e| {
            io::Error::new(
                e.kind(),
                format!("cannot start {}: {e}", spec.program.display()),
            )
        })?;
        Ok(Supervised {
            child,
            log: log.to_path_buf(),
            started: Instant::now(),
            ended: None,
        })
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// How long it has run.
    pub fn uptime(&self) -> Duration {
        self.started.elapsed()
    }

    /// Its exit status if it has exited by itself (not waiting).
    pub fn exited(&mut self) -> Option<ExitStatus> {
        if let Some(Ended::Exited(s)) = self.ended {
            return Some(s);
        }
        if self.ended.is_some() {
            return None;
        }
        match self.child.try_wait() {
            Ok(Some(status)) => {
                self.ended = Some(Ended::Exited(status));
                // Whatever it started goes with it.
                signal_group(self.pid(), libc::SIGKILL);
                Some(status)
            }
            _ => None,
        }
    }

    /// Stops it: SIGTERM to its process group, SIGKILL after `grace`; then SIGKILL to anything
    /// left in the group. Returns how it ended (again on later calls).
    pub fn stop(&mut self, grace: Duration) -> Ended {
        if let Some(e) = self.ended {
            return e;
        }
        if let Some(status) = self.exited() {
            return Ended::Exited(status);
        }
        let pid = self.pid();
        signal_group(pid, libc::SIGTERM);
        let deadline = Instant::now() + grace;
        let mut ended = Ended::Killed;
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                ended = Ended::Terminated;
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        if ended == Ended::Killed {
            signal_group(pid, libc::SIGKILL);
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        signal_group(pid, libc::SIGKILL);
        self.ended = Some(ended);
        ended
    }

    /// The last `n` lines of its output.
    pub fn tail(&self, n: usize) -> Vec<String> {
        tail_lines(&self.log, n)
    }
}

impl Drop for Supervised {
    fn drop(&mut self) {
        self.stop(Duration::from_secs(2));
    }
}

/// `signal` to every process of the group `pgid` (none left is not an error).
fn signal_group(pgid: u32, signal: libc::c_int) {
    let Ok(pgid) = libc::pid_t::try_from(pgid) else {
        return;
    };
    // SAFETY: kill has no memory effects; a negative pid names the process group.
    unsafe {
        libc::kill(-pgid, signal);
    }
}

/// The last `n` lines of a text file (lossy UTF-8; empty if it cannot be read).
pub fn tail_lines(path: &Path, n: usize) -> Vec<String> {
    let bytes = std::fs::read(path).unwrap_or_default();
    let text = String::from_utf8_lossy(&bytes);
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..]
        .iter()
        .map(|l| l.to_string())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(script: &str, dir: &Path) -> ProcessSpec {
        ProcessSpec {
            program: PathBuf::from("/bin/sh"),
            args: vec!["-c".into(), script.into()],
            env: vec![("MARINE_SITL_TEST".into(), "a b".into())],
            cwd: dir.to_path_buf(),
        }
    }

    fn alive(pid: u32) -> bool {
        // SAFETY: signal 0 only asks whether the process exists.
        unsafe { libc::kill(pid as libc::pid_t, 0) == 0 }
    }

    #[test]
    fn command_lines_quote_what_the_shell_would_split() {
        let s = spec("echo 'hi'", Path::new("/tmp"));
        assert_eq!(
            s.command_line(),
            r#"MARINE_SITL_TEST='a b' /bin/sh -c 'echo '\''hi'\'''"#
        );
        assert_eq!(shell_quote("--home"), "--home");
        assert_eq!(shell_quote("-35.36,149.16,0,0"), "-35.36,149.16,0,0");
        assert_eq!(shell_quote(""), "''");
    }

    #[test]
    fn stops_a_process_that_ignores_sigterm_and_what_it_started() {
        let dir = std::env::temp_dir().join(format!("marine-sitl-process-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("out.log");
        // A shell that ignores SIGTERM, with a grandchild sleeping in the same group.
        let mut p = Supervised::spawn(
            &spec(
                "trap '' TERM; echo started $MARINE_SITL_TEST; sleep 30 & echo $! > child.pid; wait",
                &dir,
            ),
            &log,
        )
        .unwrap();
        let pid = p.pid();
        let start = Instant::now();
        while !dir.join("child.pid").exists() && start.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(10));
        }
        std::thread::sleep(Duration::from_millis(50));
        let grandchild: u32 = std::fs::read_to_string(dir.join("child.pid"))
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        assert!(p.exited().is_none());
        assert_eq!(p.stop(Duration::from_millis(300)), Ended::Killed);
        assert!(!alive(pid));
        let start = Instant::now();
        while alive(grandchild) && start.elapsed() < Duration::from_secs(2) {
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(!alive(grandchild), "the grandchild went with its group");
        assert_eq!(p.tail(5), vec!["started a b"]);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_process_that_exits_is_seen_and_its_last_lines_kept() {
        let dir = std::env::temp_dir().join(format!("marine-sitl-exit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("out.log");
        let mut p = Supervised::spawn(
            &spec("for i in 1 2 3 4 5; do echo line $i; done; exit 3", &dir),
            &log,
        )
        .unwrap();
        let start = Instant::now();
        let status = loop {
            if let Some(s) = p.exited() {
                break s;
            }
            assert!(start.elapsed() < Duration::from_secs(5));
            std::thread::sleep(Duration::from_millis(10));
        };
        assert_eq!(status.code(), Some(3));
        assert_eq!(p.tail(2), vec!["line 4", "line 5"]);
        assert!(matches!(p.stop(Duration::from_secs(1)), Ended::Exited(_)));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
