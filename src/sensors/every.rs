//! A periodic event on the simulation clock: a sensor's sample, a message's stream.

/// Due whenever the simulation time reaches `next_us`; then `interval_us` later.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Every {
    default_us: u64,
    interval_us: u64,
    next_us: u64,
}

impl Every {
    /// Every `interval_us` (0: never), first at time 0.
    pub fn new(interval_us: u64) -> Self {
        Self {
            default_us: interval_us,
            interval_us,
            next_us: 0,
        }
    }

    /// Every 1/`rate_hz` seconds, to the microsecond.
    pub fn hz(rate_hz: f64) -> Self {
        Self::new((1e6 / rate_hz).round() as u64)
    }

    pub fn interval_us(&self) -> u64 {
        self.interval_us
    }

    pub fn due(&mut self, t_us: u64) -> bool {
        if self.interval_us == 0 || t_us < self.next_us {
            return false;
        }
        // Keep the phase; after a stall, resume from now rather than bursting.
        self.next_us += self.interval_us;
        if self.next_us <= t_us {
            self.next_us = t_us + self.interval_us;
        }
        true
    }

    /// Due at once (a new peer, a new session).
    pub fn restart(&mut self) {
        self.next_us = 0;
    }

    /// SET_MESSAGE_INTERVAL semantics: −1 disables, 0 restores the default, else µs.
    pub fn set(&mut self, interval_us: f32) {
        self.interval_us = if interval_us < 0.0 {
            0
        } else if interval_us == 0.0 {
            self.default_us
        } else {
            interval_us as u64
        };
        self.next_us = 0;
    }
}
