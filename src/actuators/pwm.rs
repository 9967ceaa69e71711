//! PWM ↔ normalised command. `min_us` is −1 (full reverse / full negative deflection),
//! `trim_us` is 0, `max_us` is +1; the two halves scale separately so an off-centre trim
//! still maps its ends to ±1.

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PwmMap {
    pub min_us: f64,
    pub trim_us: f64,
    pub max_us: f64,
    pub reversed: bool,
}

impl Default for PwmMap {
    fn default() -> Self {
        Self {
            min_us: 1100.0,
            trim_us: 1500.0,
            max_us: 1900.0,
            reversed: false,
        }
    }
}

impl PwmMap {
    /// Normalised command of a pulse width, clamped to −1..1.
    pub fn to_command(&self, pwm_us: f64) -> f64 {
        let c = if pwm_us >= self.trim_us {
            (pwm_us - self.trim_us) / (self.max_us - self.trim_us)
        } else {
            (pwm_us - self.trim_us) / (self.trim_us - self.min_us)
        };
        let c = c.clamp(-1.0, 1.0);
        if self.reversed {
            -c
        } else {
            c
        }
    }

    /// Pulse width of a normalised command (inverse of [`PwmMap::to_command`]).
    pub fn to_pwm(&self, command: f64) -> f64 {
        let c = if self.reversed { -command } else { command }.clamp(-1.0, 1.0);
        if c >= 0.0 {
            self.trim_us + c * (self.max_us - self.trim_us)
        } else {
            self.trim_us + c * (self.trim_us - self.min_us)
        }
    }
}
