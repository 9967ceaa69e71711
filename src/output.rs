//! Trajectory CSV. The columns, in this order (new columns go at the end, so that readers by
//! position keep working):
//!
//! 1. `t,x,y,z,phi,theta,psi,u,v,w,p,q,r`: time (s), NED position (m), Euler angles (rad, ψ
//!    unwrapped so a turning vehicle's heading is continuous), body velocities and rates;
//! 2. one column per actuator, named as in the vehicle file: its normalised command as
//!    received (before any fault acts on it);
//! 3. the environment at the vehicle: `zeta` (wave elevation at CO, m, up),
//!    `current_n,current_e` (the current, m/s, the waves' orbital motion excluded),
//!    `wind_speed_rel,wind_angle_rel` (the relative wind: m/s, and deg from the bow, 90 = from
//!    port, Fossen's γ);
//! 4. `faults`: the faults active at that time, `TARGET:KIND[=VALUE]` as `--fault` writes
//!    them, `;`-separated, empty when none.

use crate::math::unwrap_angle;
use crate::sim::Simulation;
use std::io::{self, Write};

pub struct TrajectoryWriter<W: Write> {
    out: W,
    last_psi: Option<f64>,
    /// The row being formatted (reused: the step loop allocates nothing).
    line: String,
}

/// Appends `x` with `decimals` decimals (≤ 9), exactly as `format!("{x:.decimals$}")` writes
/// it, but without the general float formatter, which is exact at any magnitude and so several
/// times slower than a row of a CSV can afford.
///
/// x·10^d is rounded to an integer when that is unambiguous: 10^d is exact in binary, so
/// fl(x·10^d) is within half an ulp of the true product, and when its fraction is further than
/// an ulp or so from ½ its rounding is the true product's. Ties within that, magnitudes above
/// 2^52 / 10^d (where the product has no fraction left to look at), NaN and infinities go to
/// the formatter. The sign is kept as the formatter keeps it: −0.000001·10⁻³ and −0.0 print
/// as `-0.000000`.
pub fn push_fixed(out: &mut String, x: f64, decimals: usize) {
    use std::fmt::Write as _;
    debug_assert!(decimals <= 9);
    let scale = 10f64.powi(decimals as i32);
    let m = x.abs() * scale;
    let r = m.round();
    let frac = m - m.trunc();
    if !(m < 4.0e15) || (frac - 0.5).abs() <= 4.0 * f64::EPSILON * m.max(1.0) {
        let _ = write!(out, "{x:.decimals$}");
        return;
    }
    let n = r as u64;
    let p = 10u64.pow(decimals as u32);
    if x.is_sign_negative() {
        out.push('-');
    }
    let (int, fraction) = (n / p, n % p);
    let mut digits = [0u8; 20];
    let mut len = 0;
    let mut i = int;
    loop {
        digits[len] = b'0' + (i % 10) as u8;
        len += 1;
        i /= 10;
        if i == 0 {
            break;
        }
    }
    for k in (0..len).rev() {
        out.push(digits[k] as char);
    }
    if decimals > 0 {
        out.push('.');
        let mut f = fraction;
        let mut digits = [b'0'; 9];
        for k in (0..decimals).rev() {
            digits[k] = b'0' + (f % 10) as u8;
            f /= 10;
        }
        for d in &digits[..decimals] {
            out.push(*d as char);
        }
    }
}

impl<W: Write> TrajectoryWriter<W> {
    pub fn new(mut out: W, actuator_names: &[&str]) -> io::Result<Self> {
        write!(out, "t,x,y,z,phi,theta,psi,u,v,w,p,q,r")?;
        for n in actuator_names {
            write!(out, ",{n}")?;
        }
        write!(
            out,
            ",zeta,current_n,current_e,wind_speed_rel,wind_angle_rel"
        )?;
        writeln!(out, ",faults")?;
        Ok(Self {
            out,
            last_psi: None,
            line: String::with_capacity(512),
        })
    }

    pub fn write_row(&mut self, sim: &Simulation) -> io::Result<()> {
        use std::fmt::Write as _;
        let b = &sim.state.body;
        let e = b.euler();
        let psi = match self.last_psi {
            Some(prev) => unwrap_angle(prev, e.yaw),
            None => e.yaw,
        };
        self.last_psi = Some(psi);
        let p = &b.position_ned;
        let v = &b.velocity_body;
        let w = &b.rates_body;
        // The row is formatted into a buffer kept from row to row, then written at once: with
        // a row every step, `write!` of each number through the BufWriter cost more than the
        // step itself.
        let line = &mut self.line;
        line.clear();
        // The time from the integer µs clock, exactly: t = 12.345678 s has six decimals.
        let t = sim.time_us;
        let _ = write!(line, "{}.{:06}", t / 1_000_000, t % 1_000_000);
        for x in [
            p.x, p.y, p.z, e.roll, e.pitch, psi, v.x, v.y, v.z, w.x, w.y, w.z,
        ] {
            line.push(',');
            push_fixed(line, x, 6);
        }
        for c in sim.commands().iter().take(sim.vehicle.actuators.len()) {
            line.push(',');
            push_fixed(line, *c, 6);
        }
        let env = &sim.vehicle.environment;
        let current = match sim.sea() {
            Some(_) => sim.local_sea.current,
            None => env.current_ned,
        };
        let r = crate::math::quat_to_matrix(&b.attitude);
        let (wind_speed, wind_angle) = crate::physics::wind_load::relative_wind(b, &r, env);
        for x in [env.surface_elevation, current.x, current.y, wind_speed] {
            line.push(',');
            push_fixed(line, x, 6);
        }
        line.push(',');
        push_fixed(line, wind_angle.to_degrees(), 3);
        line.push(',');
        for (i, f) in sim.faults().active().enumerate() {
            let sep = if i == 0 { "" } else { ";" };
            let _ = write!(line, "{sep}{}:{}", f.target, f.kind_text());
        }
        line.push('\n');
        self.out.write_all(line.as_bytes())
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::push_fixed;

    #[test]
    fn fixed_decimals_are_what_the_formatter_writes() {
        let mut cases = vec![
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.5,
            0.1234565,
            0.0000005,
            -0.0000004,
            -0.0000005,
            2.5e-7,
            123456.789012345,
            -98765.4321,
            1e9,
            1e15,
            1e300,
            -1e-300,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.1 + 0.2,
            294.520_67,
            1.0000005,
            2.0000015,
        ];
        // And a deterministic spread over magnitudes and signs, ties included (k/2·10⁻⁶).
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        for k in 0..200_000u64 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let mantissa = (x >> 11) as f64 / (1u64 << 53) as f64;
            let exponent = (x % 24) as i32 - 12;
            let sign = if x & 1 == 0 { 1.0 } else { -1.0 };
            cases.push(sign * mantissa * 10f64.powi(exponent));
            cases.push((k as f64 + 0.5) * 1e-6);
            cases.push(k as f64 * 1e-3 + 0.0005);
        }
        let mut out = String::new();
        for x in cases {
            for d in [0, 3, 6] {
                out.clear();
                push_fixed(&mut out, x, d);
                assert_eq!(out, format!("{x:.d$}"), "{x:e} with {d} decimals");
            }
        }
    }
}
