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
        })
    }

    pub fn write_row(&mut self, sim: &Simulation) -> io::Result<()> {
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
        write!(
            self.out,
            "{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
            sim.time_us as f64 * 1e-6,
            p.x,
            p.y,
            p.z,
            e.roll,
            e.pitch,
            psi,
            v.x,
            v.y,
            v.z,
            w.x,
            w.y,
            w.z
        )?;
        for c in sim.commands().iter().take(sim.vehicle.actuators.len()) {
            write!(self.out, ",{c:.6}")?;
        }
        let env = &sim.vehicle.environment;
        let current = match sim.sea() {
            Some(_) => sim.local_sea.current,
            None => env.current_ned,
        };
        let r = crate::math::quat_to_matrix(&b.attitude);
        let (wind_speed, wind_angle) = crate::physics::wind_load::relative_wind(b, &r, env);
        write!(
            self.out,
            ",{:.6},{:.6},{:.6},{:.6},{:.3}",
            env.surface_elevation,
            current.x,
            current.y,
            wind_speed,
            wind_angle.to_degrees()
        )?;
        write!(self.out, ",")?;
        for (i, f) in sim.faults().active().enumerate() {
            let sep = if i == 0 { "" } else { ";" };
            write!(self.out, "{sep}{}:{}", f.target, f.kind_text())?;
        }
        writeln!(self.out)
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}
