//! `marine-sitl run --link mavlink:…`: MAVLink HIL for PX4 SITL, HITL and scripts.

use super::args::RunArgs;
use super::listening::{Listening, HIL_EXPOSES};
use super::outputs::{prepare, RunOutputs};
use super::signing::{signed_text, signing_of};
use super::status::{refused_counter, RefusalNotes};
use super::telemetry::AUTOPILOT_STREAM;
use crate::cli::error::CliError;
use crate::link::hil::{HilSession, Tap};
use crate::link::hil_runner::{serve, ClockOptions, LinkEvent};
use crate::link::transport::{LinkSpec, Transport};
use crate::sensors::SensorSuite;
use crate::sim::Simulation;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// The HIL link, its socket (or serial port) open and ready to serve.
pub(super) struct HilRun {
    sim: Simulation,
    pub out: RunOutputs,
    session: HilSession,
    clock: ClockOptions,
    runtime: tokio::runtime::Runtime,
    transport: Transport,
    local: String,
    link: String,
    speedup: Option<f64>,
    autopilot_timeout: f64,
}

/// Loads the vehicle and opens the link.
pub(super) fn open(args: &RunArgs) -> Result<HilRun, CliError> {
    let spec = LinkSpec::parse(&args.link).map_err(|e| CliError::Usage(format!("--link {e}")))?;
    if let Some(s) = args.speedup {
        if !(s.is_finite() && s > 0.0) {
            return Err(CliError::Usage(format!("--speedup {s}: must be positive")));
        }
    }
    let (sim, mut out) = prepare(args)?;
    let sensors = SensorSuite::for_vehicle(&sim.vehicle, (!args.no_noise).then_some(args.seed))
        .map_err(|e| CliError::Usage(format!("{}: {e}", args.vehicle().display())))?;
    let utc_us = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64);
    let mut session = HilSession::new(sensors, sim.vehicle.kind, utc_us);
    session.sign_with(signing_of(&out.signing.hil));
    if out.tlog.is_some() {
        session.tap = Some(Tap::default());
    }
    let clock = ClockOptions {
        speedup: args.speedup,
        lockstep_timeout: Duration::from_secs_f64(args.lockstep_timeout_ms.max(0.1) * 1e-3),
        autopilot_timeout: Duration::from_secs_f64(args.autopilot_timeout.max(0.0)),
    };

    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|source| CliError::Io {
            path: PathBuf::from("tokio runtime"),
            source,
        })?;
    let link_err = |source| CliError::Io {
        path: PathBuf::from(&args.link),
        source,
    };
    let transport = runtime.block_on(Transport::open(&spec)).map_err(link_err)?;
    let local = transport.describe();
    let signed = signed_text(&out.signing.hil);
    out.status.event(&format!(
        "marine-sitl: {} — MAVLink HIL on {local}{}, {signed}",
        sim.vehicle.name,
        match args.speedup {
            Some(s) => format!(", real time × {s}"),
            None => ", lockstep once the autopilot asks".to_string(),
        }
    ));
    if let Some((kind, addr)) = transport.local_socket() {
        out.listening.insert(
            0,
            Listening {
                kind,
                addr,
                what: "MAVLink HIL".into(),
                exposes: HIL_EXPOSES,
                signed,
            },
        );
    }
    out.announce_listening();
    out.announce_faults(&sim);
    Ok(HilRun {
        sim,
        out,
        session,
        clock,
        runtime,
        transport,
        local,
        link: args.link.clone(),
        speedup: args.speedup,
        autopilot_timeout: args.autopilot_timeout,
    })
}

impl HilRun {
    /// Where the link listens or what it connects to.
    pub fn describe(&self) -> &str {
        &self.local
    }

    /// Serves the autopilot until `stop` is set.
    pub fn serve(self, stop: &AtomicBool) -> Result<(), CliError> {
        let HilRun {
            mut sim,
            mut out,
            mut session,
            clock,
            runtime,
            mut transport,
            local,
            link,
            speedup,
            autopilot_timeout,
        } = self;
        let link_err = |source| CliError::Io {
            path: PathBuf::from(&link),
            source,
        };
        let mut error: Option<CliError> = None;
        runtime.block_on(async {
        let mut reported = 0;
        let mut refusals = RefusalNotes::default();
        let mut peer_state = format!("waiting on {local}");
        let started = Instant::now();
        serve(
            &mut transport,
            &mut sim,
            &mut session,
            clock,
            stop,
            |event, sim, session| {
                match event {
                    LinkEvent::Connected(p) => {
                        peer_state = format!("connected from {p}");
                        out.status.event(&format!("connected from {p}"));
                    }
                    LinkEvent::Disconnected => {
                        peer_state = format!("peer left; waiting on {local}");
                        out.status
                            .event("peer disconnected; waiting for it to come back");
                    }
                    LinkEvent::Step => {
                        if let Err(e) = out.after_step(sim) {
                            error.get_or_insert(e);
                        }
                        if let Some(view) = out.foxglove.as_mut() {
                            view.publish_sensors(sim, session.readings());
                        }
                    }
                    LinkEvent::Idle => out.tick(sim),
                    LinkEvent::AutopilotSilent => out.status.event(&format!(
                        "no actuator message for {:.1} s: actuators neutral until the autopilot is back",
                        autopilot_timeout
                    )),
                    LinkEvent::AutopilotBack => {
                        out.status.event("actuator messages again: the autopilot drives")
                    }
                }
                if let (Some(tap), Some(tlog)) = (session.tap.as_mut(), out.tlog.as_mut()) {
                    tlog.received(AUTOPILOT_STREAM, &tap.received);
                    tlog.sent(AUTOPILOT_STREAM, &tap.sent);
                    tap.received.clear();
                    tap.sent.clear();
                }
                let st = &session.stats;
                if st.malformed > reported {
                    if reported == 0 {
                        if let Some(e) = &st.last_error {
                            out.status.event(&format!(
                                "dropped a malformed frame: {e} (further ones are only counted)"
                            ));
                        }
                    }
                    reported = st.malformed;
                }
                refusals.tell(&mut out.status, "HIL link", session.refused());
                if !out.status.due() {
                    return;
                }
                let mode = if session.got_actuators
                    && session.lockstep_requested
                    && speedup.is_none()
                {
                    "lockstep"
                } else {
                    "free-run"
                };
                out.status.link_state = format!(
                    "{peer_state} [{mode}{}, up {:.0} s]",
                    if session.armed { ", armed" } else { "" },
                    started.elapsed().as_secs_f64()
                );
                let counters = format!(
                    "sensor {} act {} timeouts {}{}{}",
                    st.sensor_messages,
                    st.actuator_messages + st.servo_messages,
                    st.lockstep_timeouts,
                    if st.malformed > 0 {
                        format!(" bad {}", st.malformed)
                    } else {
                        String::new()
                    },
                    if st.sensor_sets_dropped > 0 {
                        format!(" dropped {}", st.sensor_sets_dropped)
                    } else {
                        String::new()
                    }
                ) + &refused_counter(session.refused())
                    + &out.gcs_refused();
                out.status.update(sim, st.sensor_messages, &counters);
            },
        )
        .await
        .map_err(link_err)
    })?;
        if let Some(e) = error {
            return Err(e);
        }
        super::status::tell_refused_total(&mut out.status, "HIL link", session.refused());
        out.finish()
    }
}
