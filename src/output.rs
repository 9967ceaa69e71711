//! Trajectory CSV: `t,x,y,z,phi,theta,psi,u,v,w,p,q,r`, one column per actuator (its
//! normalised command), then the environment at the vehicle: `zeta` (wave elevation at CO,
//! m, up), `current_n,current_e` (the current, m/s, waves' orbital motion excluded),
//! `wind_speed_rel,wind_angle_rel` (the relative wind: m/s, and deg from the bow, 90 = from
//! port, Fossen's γ). Angles in rad, ψ unwrapped so a turning vehicle's heading is continuous.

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
        writeln!(out)?;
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
        writeln!(self.out)
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}
