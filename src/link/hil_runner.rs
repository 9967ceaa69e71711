//! The clock of a MAVLink HIL link: lockstep as PX4 needs it, or real time.
//!
//! Before the peer's first actuator message the simulation runs free at real time (× the
//! speed-up). Once HIL_ACTUATOR_CONTROLS asks for lockstep: send sensors(t_k), wait — bounded,
//! never forever — for the next actuator message, step, send sensors(t_k + 4 ms). A reply
//! that does not come in time is counted and the step goes on with the last controls, so
//! arming (when PX4 may be slow to answer) cannot deadlock. Time never goes back while the
//! peer is connected; without a peer (a TCP server waiting) the simulation holds still.

use super::hil::{HilSession, SENSOR_STEP_US};
use super::transport::{LinkSpec, Received, Transport};
use crate::sim::Simulation;
use std::io;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;
use tokio::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockOptions {
    /// Real time × this factor, never lockstep. `None`: lockstep when the peer asks for it.
    pub speedup: Option<f64>,
    /// Longest wait for an actuator reply in lockstep.
    pub lockstep_timeout: Duration,
    /// Wall time without an actuator message after which the actuators go neutral
    /// (thrusters 0, fins centred, wheels stopped): an autopilot that crashed must not leave
    /// the vehicle driving on its last command.
    pub autopilot_timeout: Duration,
}

impl Default for ClockOptions {
    fn default() -> Self {
        Self {
            speedup: None,
            lockstep_timeout: Duration::from_millis(10),
            autopilot_timeout: Duration::from_millis(500),
        }
    }
}

/// What the loop tells its observer (status line, log).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkEvent {
    Connected(String),
    Disconnected,
    /// One sensor step was simulated.
    Step,
    /// Nothing happened for 100 ms (no peer yet): time for the observer's own work.
    Idle,
    /// No actuator message for the autopilot timeout: the actuators were set neutral.
    AutopilotSilent,
    /// Actuator messages again after a silence.
    AutopilotBack,
}

/// Serves the peer on `transport` until `stop` is set.
pub async fn serve(
    transport: &mut Transport,
    sim: &mut Simulation,
    session: &mut HilSession,
    clock: ClockOptions,
    stop: &AtomicBool,
    mut observe: impl FnMut(&LinkEvent, &Simulation, &mut HilSession),
) -> io::Result<()> {
    let mut buf = vec![0u8; 4096];
    // Wall-clock anchor of real-time pacing: (instant, simulation time then).
    let mut anchor: Option<(Instant, u64)> = None;
    // When the last actuator message came, and whether the actuators were set neutral since.
    let mut last_actuators = Instant::now();
    let mut silent = false;
    while !stop.load(Ordering::Relaxed) {
        if !transport.has_peer() {
            let deadline = Instant::now() + Duration::from_millis(100);
            if let Received::Data { len, new_peer } = transport.recv(&mut buf, deadline).await? {
                if let Some(p) = new_peer {
                    session.on_connect();
                    observe(&LinkEvent::Connected(p), sim, session);
                }
                session.receive(&buf[..len], sim);
                anchor = None;
            }
            observe(&LinkEvent::Idle, sim, session);
            continue;
        }
        if sim.time_us < SENSOR_STEP_US {
            // PX4's clock starts at the first HIL_SENSOR's time: never at 0.
            sim.advance(SENSOR_STEP_US - sim.time_us);
        }
        let bytes = session.emit(sim);
        // A step whose messages a `link:drop` fault lost sends nothing (not an empty
        // datagram); PX4 then waits its own timeout, and the lockstep below its bounded one.
        let sent = bytes.is_empty() || transport.send(bytes).await?;
        session.sent();
        if !sent && !transport.has_peer() {
            observe(&LinkEvent::Disconnected, sim, session);
            continue;
        }

        let lockstep =
            clock.speedup.is_none() && session.got_actuators && session.lockstep_requested;
        let deadline = if lockstep {
            anchor = None;
            Instant::now() + clock.lockstep_timeout
        } else {
            if sim.blow_up().is_some() {
                // Simulated time stands still after a blow-up: pace the unchanging stream by
                // the wall clock instead of racing to catch up with it.
                anchor = None;
            }
            let speed = clock.speedup.unwrap_or(1.0).max(1e-3);
            let (t0, s0) = *anchor.get_or_insert((Instant::now(), sim.time_us));
            t0 + Duration::from_secs_f64((sim.time_us + SENSOR_STEP_US - s0) as f64 * 1e-6 / speed)
        };
        loop {
            match transport.recv(&mut buf, deadline).await? {
                Received::Data { len, new_peer } => {
                    if let Some(p) = new_peer {
                        session.on_connect();
                        observe(&LinkEvent::Connected(p), sim, session);
                    }
                    let actuators = session.receive(&buf[..len], sim);
                    if actuators > 0 {
                        last_actuators = Instant::now();
                        if silent {
                            silent = false;
                            observe(&LinkEvent::AutopilotBack, sim, session);
                        }
                    }
                    if lockstep && actuators > 0 {
                        break;
                    }
                }
                Received::Timeout => {
                    if lockstep {
                        session.stats.lockstep_timeouts += 1;
                    }
                    break;
                }
                Received::Disconnected => {
                    observe(&LinkEvent::Disconnected, sim, session);
                    break;
                }
            }
        }
        // Time goes on without the autopilot (free-run, real time, and lockstep's bounded
        // wait alike): after its timeout, neutral actuators rather than its last command.
        if session.got_actuators && !silent && last_actuators.elapsed() > clock.autopilot_timeout {
            silent = true;
            for i in 0..sim.vehicle.actuators.len() {
                sim.set_command(i, 0.0);
            }
            session.stats.autopilot_timeouts += 1;
            observe(&LinkEvent::AutopilotSilent, sim, session);
        }
        if transport.has_peer() {
            sim.advance(SENSOR_STEP_US);
            observe(&LinkEvent::Step, sim, session);
        }
    }
    Ok(())
}

/// The link served on a thread of its own (a tokio current-thread runtime, as `run --link
/// mavlink:…` serves it), until it is finished (or dropped): what the bench, its benchmarks
/// and the tests play a scripted PX4 against.
pub struct HilThread {
    /// Where it listens (`None` for a link that only sends, or a serial port).
    pub addr: Option<SocketAddr>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<io::Result<(Simulation, HilSession)>>>,
}

impl HilThread {
    /// Opens `spec` (port 0 for a free one) and serves `sim` there; an error opening it is
    /// returned here.
    pub fn start(
        mut sim: Simulation,
        mut session: HilSession,
        spec: LinkSpec,
        clock: ClockOptions,
    ) -> io::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let (tx, rx) = std::sync::mpsc::channel();
        let handle = std::thread::spawn(move || {
            let runtime = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()?;
            runtime.block_on(async {
                let mut transport = match Transport::open(&spec).await {
                    Ok(t) => t,
                    Err(e) => {
                        let _ = tx.send(Err(io::Error::new(e.kind(), e.to_string())));
                        return Err(e);
                    }
                };
                let _ = tx.send(Ok(transport.local_addr()));
                serve(
                    &mut transport,
                    &mut sim,
                    &mut session,
                    clock,
                    &flag,
                    |_, _, _| {},
                )
                .await
            })?;
            Ok((sim, session))
        });
        let addr = rx
            .recv()
            .map_err(|_| io::Error::other("the HIL link thread ended before it opened"))??;
        Ok(Self {
            addr,
            stop,
            handle: Some(handle),
        })
    }

    /// Stops serving (within the lockstep timeout, or 100 ms without a peer) and hands back
    /// the simulation and the session.
    pub fn finish(mut self) -> io::Result<(Simulation, HilSession)> {
        self.stop.store(true, Ordering::Relaxed);
        let handle = self.handle.take().expect("joined only here");
        handle
            .join()
            .unwrap_or_else(|_| Err(io::Error::other("the HIL link thread panicked")))
    }
}

impl Drop for HilThread {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}
