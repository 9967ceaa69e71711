//! The terminal status line of `run`: a few updates a second on a terminal, plain event lines
//! otherwise, nothing with `--quiet`.

use crate::link::signing::{Refusals, Rejection};
use crate::sim::Simulation;
use std::fs::File;
use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

pub struct StatusLine {
    quiet: bool,
    tty: bool,
    interval: Duration,
    last: Instant,
    last_sim_us: u64,
    last_frames: u64,
    pub link_state: String,
    /// Fault events already told: (the plan's session, how many of its events).
    faults_told: (u64, usize),
    /// `launch`: the status line is drawn only once this is set.
    shown: Option<Arc<AtomicBool>>,
    /// `launch`: every event line also goes here (the run directory's log).
    events: Option<File>,
    /// In a world: its vehicle's name before every event line, and no status line of its own
    /// (the world draws one for all).
    prefix: Option<String>,
}

impl StatusLine {
    pub fn new(quiet: bool) -> Self {
        let tty = std::io::stderr().is_terminal();
        Self {
            quiet,
            tty,
            interval: if tty {
                Duration::from_millis(250)
            } else {
                Duration::from_secs(10)
            },
            last: Instant::now(),
            last_sim_us: 0,
            last_frames: 0,
            link_state: String::new(),
            faults_told: (0, 0),
            shown: None,
            events: None,
            prefix: None,
        }
    }

    /// One vehicle of a world: its events said with its name, the status line the world's.
    pub fn in_world(&mut self, name: &str) {
        self.prefix = Some(format!("{name}: "));
    }

    /// Shares the terminal with `launch`: no status line until `shown` is set, and every
    /// event line also appended to `events`.
    pub fn share_terminal(&mut self, shown: Arc<AtomicBool>, events: Option<File>) {
        self.shown = Some(shown);
        self.events = events;
    }

    fn drawn(&self) -> bool {
        !self.quiet
            && self.prefix.is_none()
            && self
                .shown
                .as_ref()
                .is_none_or(|s| s.load(Ordering::Relaxed))
    }

    /// An event line for each fault that started or ended since the last call.
    pub fn fault_events(&mut self, sim: &Simulation) {
        let plan = sim.faults();
        if plan.session() != self.faults_told.0 {
            // The vehicle was reset: its timeline starts over.
            self.faults_told = (plan.session(), 0);
        }
        let events = plan.events();
        if events.len() <= self.faults_told.1 {
            return;
        }
        for e in &events[self.faults_told.1..] {
            let fault = &plan.faults()[e.fault];
            self.event(&format!(
                "t {:.3} s: fault {}: {}",
                e.time_us as f64 * 1e-6,
                if e.started { "starts" } else { "ends" },
                fault.label()
            ));
        }
        self.faults_told.1 = events.len();
    }

    /// A one-off event ("connected from …"), on its own line.
    pub fn event(&mut self, text: &str) {
        if let Some(f) = self.events.as_mut() {
            if !text.is_empty() {
                let _ = writeln!(f, "{text}");
            }
        }
        if self.quiet || (self.prefix.is_some() && text.is_empty()) {
            return;
        }
        let named;
        let text = match &self.prefix {
            Some(p) => {
                named = format!("{p}{text}");
                named.as_str()
            }
            None => text,
        };
        let mut err = std::io::stderr().lock();
        if self.tty {
            let _ = write!(err, "\r\x1b[K");
        }
        let _ = writeln!(err, "{text}");
    }

    /// Whether a redraw is due (so callers can skip formatting their counters).
    pub fn due(&self) -> bool {
        self.drawn() && self.last.elapsed() >= self.interval
    }

    /// Redraws the status line if it is due. `frames` is the link's count of exchanges (for
    /// the rate); `counters` its own tallies, already worded.
    pub fn update(&mut self, sim: &Simulation, frames: u64, counters: &str) {
        if !self.drawn() || self.last.elapsed() < self.interval {
            return;
        }
        // After a blow-up the links keep answering with the last finite state: say why it
        // stands still.
        let link_state = match sim.blow_up() {
            Some(b) => format!("STOPPED: {} — {}", b.headline(), self.link_state),
            None => self.link_state.clone(),
        };
        let wall = self.last.elapsed().as_secs_f64();
        let rtf = sim.time_us.saturating_sub(self.last_sim_us) as f64 * 1e-6 / wall;
        let rate = frames.saturating_sub(self.last_frames) as f64 / wall;
        self.last = Instant::now();
        self.last_sim_us = sim.time_us;
        self.last_frames = frames;
        let k = &sim.state.body;
        let e = k.euler();
        let heading = e.yaw.to_degrees().rem_euclid(360.0);
        let faults: Vec<String> = sim.faults().active().map(|f| f.label()).collect();
        let faults = if faults.is_empty() {
            String::new()
        } else {
            format!("  faults: {}", faults.join(", "))
        };
        let line = format!(
            "t {:>9.3} s  RTF {:>5.2}×  {:>5.0} Hz  {}  N {:.2} E {:.2} m  depth {:.2} m  hdg {:>5.1}°  {}{faults}",
            sim.time_us as f64 * 1e-6,
            rtf,
            rate,
            counters,
            k.position_ned.x,
            k.position_ned.y,
            k.position_ned.z,
            heading,
            link_state
        );
        let mut err = std::io::stderr().lock();
        if self.tty {
            let _ = write!(err, "\r\x1b[K{line}");
        } else {
            let _ = writeln!(err, "{line}");
        }
        let _ = err.flush();
    }
}

/// A signed endpoint's refusals on the status line: the first of each reason on an event line
/// of its own, then only counted.
#[derive(Debug, Default)]
pub struct RefusalNotes {
    told: [bool; 3],
}

impl RefusalNotes {
    /// Tells what was refused for the first time, by `endpoint` (`ground-station view`).
    pub fn tell(&mut self, status: &mut StatusLine, endpoint: &str, refused: Option<&Refusals>) {
        let Some(refused) = refused else { return };
        for (told, reason) in self.told.iter_mut().zip(Rejection::ALL) {
            if let (false, Some(first)) = (*told, refused.first(reason)) {
                *told = true;
                status.event(&format!(
                    "{endpoint}: dropped {first} (signing is on; more are counted on the status line)"
                ));
            }
        }
    }
}

/// At the end of a run: what a signed endpoint refused in all, on an event line.
pub fn tell_refused_total(status: &mut StatusLine, endpoint: &str, refused: Option<&Refusals>) {
    if let Some(r) = refused {
        status.event(&format!(
            "{endpoint}: refused {} frames{}",
            r.total(),
            if r.total() > 0 {
                format!(" ({r})")
            } else {
                String::new()
            }
        ));
    }
}

/// ` refused: unsigned 3, replayed 1` when a signed endpoint refused any frame, else nothing.
pub fn refused_counter(refused: Option<&Refusals>) -> String {
    match refused {
        Some(r) if r.total() > 0 => format!(" refused: {r}"),
        _ => String::new(),
    }
}
