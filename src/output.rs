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
//!    them, `;`-separated, empty when none;
//! 5. with a tether only ([`TrajectoryWriter::for_run`]): `tether_tension_n` (its pull on the
//!    vehicle, N), `tether_dir_n,tether_dir_e,tether_dir_d` (the pull's direction, a unit
//!    vector, NED), `tether_length_m` (unstretched length out, m). At a step's end the pull
//!    there; between steps its mean over the step, what the vehicle felt through it.

use crate::decimal::{push_fixed, push_micros};
use crate::math::unwrap_angle;
use crate::physics::BodyState;
use crate::sim::Simulation;
use std::io::{self, Write};

pub struct TrajectoryWriter<W: Write> {
    out: W,
    last_psi: Option<f64>,
    /// Whether the rows carry the tether's columns.
    tether: bool,
    /// The row being formatted (reused: the step loop allocates nothing).
    line: Vec<u8>,
}

impl<W: Write> TrajectoryWriter<W> {
    pub fn new(out: W, actuator_names: &[&str]) -> io::Result<Self> {
        Self::with_columns(out, actuator_names, false)
    }

    /// The writer for this simulation's rows: its vehicle's actuators, and the tether's
    /// columns if it has one.
    pub fn for_run(out: W, sim: &Simulation) -> io::Result<Self> {
        let names: Vec<&str> = sim
            .vehicle
            .actuators
            .iter()
            .map(|a| a.name.as_str())
            .collect();
        Self::with_columns(out, &names, sim.tether().is_some())
    }

    fn with_columns(mut out: W, actuator_names: &[&str], tether: bool) -> io::Result<Self> {
        write!(out, "t,x,y,z,phi,theta,psi,u,v,w,p,q,r")?;
        for n in actuator_names {
            write!(out, ",{n}")?;
        }
        write!(
            out,
            ",zeta,current_n,current_e,wind_speed_rel,wind_angle_rel"
        )?;
        write!(out, ",faults")?;
        if tether {
            write!(
                out,
                ",tether_tension_n,tether_dir_n,tether_dir_e,tether_dir_d,tether_length_m"
            )?;
        }
        writeln!(out)?;
        Ok(Self {
            out,
            last_psi: None,
            tether,
            line: Vec::with_capacity(512),
        })
    }

    /// The row of the simulation as it is now.
    pub fn write_row(&mut self, sim: &Simulation) -> io::Result<()> {
        self.write_row_at(sim, sim.time_us, &sim.state.body)
    }

    /// The row at `t_us` with the body in state `b` (the state inside the last step, from
    /// [`Simulation::state_at`], for rows between steps): the commands and the environment as
    /// that step saw them, the faults active at `t_us`.
    pub fn write_row_at(&mut self, sim: &Simulation, t_us: u64, b: &BodyState) -> io::Result<()> {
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
        push_micros(line, t_us);
        for x in [
            p.x, p.y, p.z, e.roll, e.pitch, psi, v.x, v.y, v.z, w.x, w.y, w.z,
        ] {
            line.push(b',');
            push_fixed::<6>(line, x);
        }
        for c in sim.commands().iter().take(sim.vehicle.actuators.len()) {
            line.push(b',');
            push_fixed::<6>(line, *c);
        }
        let env = &sim.vehicle.environment;
        let current = match sim.sea() {
            Some(_) => sim.local_sea.current,
            None => env.current_ned,
        };
        let r = crate::math::quat_to_matrix(&b.attitude);
        let (wind_speed, wind_angle) = crate::physics::wind_load::relative_wind(b, &r, env);
        for x in [env.surface_elevation, current.x, current.y, wind_speed] {
            line.push(b',');
            push_fixed::<6>(line, x);
        }
        line.push(b',');
        push_fixed::<3>(line, wind_angle.to_degrees());
        line.push(b',');
        let active = sim
            .faults()
            .faults()
            .iter()
            .filter(|f| f.is_active_at(t_us));
        for (i, f) in active.enumerate() {
            let sep = if i == 0 { "" } else { ";" };
            let _ = write!(line, "{sep}{}:{}", f.target, f.kind_text());
        }
        if let (true, Some(t)) = (self.tether, sim.tether()) {
            let pull = if t_us == sim.time_us {
                t.end_force()
            } else {
                t.mean_force()
            };
            let tension = pull.norm();
            let dir = if tension > 0.0 { pull / tension } else { pull };
            for x in [tension, dir.x, dir.y, dir.z, t.length()] {
                line.push(b',');
                push_fixed::<6>(line, x);
            }
        }
        line.push(b'\n');
        self.out.write_all(line)
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}
