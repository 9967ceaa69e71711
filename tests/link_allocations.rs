//! No heap allocation on either link's per-frame path, measured on the real path: the link
//! served on a thread of its own over real loopback sockets, as `run` serves it, and a
//! scripted autopilot in lockstep with it (`marine_sitl::bench::loopback`'s, which allocates
//! nothing per frame itself). A counting allocator counts what the server's thread
//! allocates; after a warm-up (every stream due at least once, every buffer grown), the
//! measured frames must allocate nothing.
//!
//! (a) ArduPilot's JSON lockstep: servo packet in → PWM mapped → step → JSON reply out.
//! (b) MAVLink HIL over TCP: HIL_ACTUATOR_CONTROLS in → 4 ms of steps → HIL_SENSOR,
//!     HIL_GPS, HIL_STATE_QUATERNION, ODOMETRY, DISTANCE_SENSOR… out, through the tokio
//!     transport and `hil_runner::serve`'s lockstep.
//! (c) The same HIL link signed (`--signing-key`): every frame out signed, every frame in
//!     checked (the crate's SigningData: its timestamps and per-stream table, a frame's
//!     SHA-256), with the scripted PX4 signing with the same key.

mod common;
use common::*;
use marine_sitl::bench::loopback::{ScriptedArduPilot, ScriptedPx4};
use marine_sitl::bench::{mid_controls, mid_pwm};
use marine_sitl::link::ardupilot::ArduPilotServer;
use marine_sitl::link::hil::HilSession;
use marine_sitl::link::hil_runner::{serve, ClockOptions};
use marine_sitl::link::transport::{LinkSpec, Transport};
use marine_sitl::sensors::SensorSuite;
use marine_sitl::Simulation;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Counts the allocations of the threads that asked to be counted, each into its own
/// test's counter (tests run in parallel; their clients and the harness are not counted).
struct Counting;

thread_local! {
    static COUNTER: Cell<Option<&'static AtomicU64>> = const { Cell::new(None) };
}

fn count(counter: &'static AtomicU64) {
    COUNTER.with(|c| c.set(Some(counter)));
}

fn counted() {
    if let Ok(Some(c)) = COUNTER.try_with(|c| c.get()) {
        c.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        counted();
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        counted();
        System.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

static ARDUPILOT: AtomicU64 = AtomicU64::new(0);
static HIL: AtomicU64 = AtomicU64::new(0);
static SIGNED: AtomicU64 = AtomicU64::new(0);

const WARMUP: u32 = 1_500;
const FRAMES: u32 = 5_000;

/// Serves `vehicle` on the JSON link in a counted thread; plays ArduPilot against it.
/// Returns the allocations over the measured frames.
fn ardupilot_frames(vehicle: marine_sitl::Vehicle) -> u64 {
    let pwm = mid_pwm(&vehicle);
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let (tx, rx) = std::sync::mpsc::channel();
    let handle = std::thread::spawn(move || {
        count(&ARDUPILOT);
        // Bound here, so that its set-up (the reply's buffer) is this thread's.
        let mut server = ArduPilotServer::bind("127.0.0.1:0").unwrap();
        tx.send(server.local_addr().unwrap()).unwrap();
        let mut sim = Simulation::new(vehicle, 1000);
        server.serve_until(&mut sim, &flag).unwrap();
        (sim, server.link.stats)
    });
    let addr = rx.recv_timeout(Duration::from_secs(5)).unwrap();
    let mut ap = ScriptedArduPilot::new(addr, 1200, &pwm).unwrap();
    for _ in 0..WARMUP {
        ap.round_trip().unwrap();
    }
    let before = ARDUPILOT.load(Ordering::Relaxed);
    assert!(
        before > 0,
        "the server's thread is counted (its set-up allocates)"
    );
    for _ in 0..FRAMES {
        ap.round_trip().unwrap();
    }
    let during = ARDUPILOT.load(Ordering::Relaxed) - before;
    // The replies are what ArduPilot reads (so the path measured is the real one).
    let reply = std::str::from_utf8(ap.reply()).unwrap();
    let t = ap_field(reply, "timestamp")[0];
    let frames = WARMUP + FRAMES;
    assert!((t - f64::from(frames - 1) / 1200.0).abs() < 1e-5, "{t}");
    stop.store(true, Ordering::Relaxed);
    let (sim, stats) = handle.join().unwrap();
    assert_eq!(stats.frames, u64::from(frames));
    assert_eq!((stats.duplicates, stats.missed, stats.malformed), (0, 0, 0));
    assert!(sim.blow_up().is_none());
    during
}

#[test]
fn the_ardupilot_json_lockstep_allocates_nothing_per_frame() {
    // A ROV (with the rangefinder's rng_1 near the seafloor), a boat, and a ROV on its
    // tether (scenarios/tether_rov.toml's).
    let mut tethered = load_at("bluerov2.toml", Some(5.0));
    marine_sitl::scenario::load(&repo().join("scenarios/tether_rov.toml"))
        .unwrap()
        .apply_tether(&mut tethered)
        .unwrap();
    for (name, vehicle) in [
        ("bluerov2_heavy", load_at("bluerov2_heavy.toml", Some(8.0))),
        ("otter", load_at("otter.toml", None)),
        ("bluerov2 on its tether", tethered),
    ] {
        let during = ardupilot_frames(vehicle);
        assert_eq!(during, 0, "{name}: {during} allocations in {FRAMES} frames");
    }
}

/// Serves `vehicle` on the MAVLink HIL link over TCP in a counted thread; plays PX4 in
/// lockstep against it. Returns the allocations over the measured frames.
fn hil_frames(vehicle: &str, depth: Option<f64>) -> u64 {
    hil_frames_with(vehicle, depth, &HIL, None)
}

/// [`hil_frames`], counted into `counter`, both sides signed with `key` if there is one.
fn hil_frames_with(
    vehicle: &str,
    depth: Option<f64>,
    counter: &'static AtomicU64,
    key: Option<[u8; 32]>,
) -> u64 {
    use marine_sitl::link::signing::{LinkSigning, SigningKey};
    let signing = |link_id| key.map(|k| Arc::new(LinkSigning::new(&SigningKey::new(k), link_id)));
    let (ours, theirs) = (signing(1), signing(9));
    let vehicle = load_at(vehicle, depth);
    let controls = mid_controls(&vehicle);
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let (tx, rx) = std::sync::mpsc::channel();
    let handle = std::thread::spawn(move || {
        count(counter);
        let mut sim = Simulation::new(vehicle, 1000);
        let sensors = SensorSuite::for_vehicle(&sim.vehicle, Some(7)).unwrap();
        let mut session = HilSession::new(sensors, sim.vehicle.kind, 1_700_000_000_000_000);
        session.sign_with(ours);
        let clock = ClockOptions {
            speedup: None,
            // Long: a loaded machine's pause must not be stepped over as a lost reply.
            lockstep_timeout: Duration::from_secs(2),
            autopilot_timeout: Duration::from_secs(3600),
        };
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async {
            let spec = LinkSpec::TcpIn("127.0.0.1:0".into());
            let mut transport = Transport::open(&spec).await.unwrap();
            tx.send(transport.local_addr().unwrap()).unwrap();
            serve(
                &mut transport,
                &mut sim,
                &mut session,
                clock,
                &flag,
                |_, _, _| {},
            )
            .await
            .unwrap();
        });
        let refused = session.refused().map_or(0, |r| r.total());
        (sim, session.stats, refused)
    });
    let addr = rx.recv_timeout(Duration::from_secs(5)).unwrap();
    let mut px4 = ScriptedPx4::connect_signed(addr, controls, theirs).unwrap();
    // 6 s of simulated time: GPS (5 Hz), the heartbeat (1 Hz) and every other stream have
    // been sent, and the DVL has pinged.
    for _ in 0..WARMUP {
        px4.round_trip().unwrap();
    }
    let others = px4.other_messages;
    let before = counter.load(Ordering::Relaxed);
    assert!(
        before > 0,
        "the server's thread is counted (its set-up allocates)"
    );
    let mut last = 0;
    for _ in 0..FRAMES {
        last = px4.round_trip().unwrap();
    }
    let during = counter.load(Ordering::Relaxed) - before;
    let others = px4.other_messages - others;
    drop(px4);
    stop.store(true, Ordering::Relaxed);
    let (sim, stats, refused) = handle.join().unwrap();
    assert_eq!(refused, 0, "a signed frame was refused");
    // Lockstep held: one step of 4 ms per frame, never a timeout, nothing malformed, and
    // the other streams were going out meanwhile.
    assert_eq!(stats.lockstep_timeouts, 0);
    assert_eq!(stats.malformed, 0);
    assert!(stats.actuator_messages >= u64::from(WARMUP + FRAMES));
    assert!(others > u64::from(FRAMES) / 10, "{others} other messages");
    assert!(last >= u64::from(WARMUP + FRAMES) * 4000, "{last}");
    assert!(sim.blow_up().is_none());
    during
}

#[test]
fn the_mavlink_hil_lockstep_allocates_nothing_per_frame() {
    // A ROV with a DVL (its ODOMETRY), one with the truth's, a boat (GPS fixes), a rover.
    for (vehicle, depth) in [
        ("bluerov2.toml", Some(8.0)),
        ("bluerov2_heavy.toml", Some(5.0)),
        ("otter.toml", None),
        ("rover_skid.toml", None),
    ] {
        let during = hil_frames(vehicle, depth);
        assert_eq!(
            during, 0,
            "{vehicle}: {during} allocations in {FRAMES} frames"
        );
    }
}

#[test]
fn the_signed_mavlink_hil_lockstep_allocates_nothing_per_frame() {
    // Every frame signed on the way out and checked on the way in, both ways.
    let during = hil_frames_with("bluerov2.toml", Some(8.0), &SIGNED, Some([0x5a; 32]));
    assert_eq!(during, 0, "signed: {during} allocations in {FRAMES} frames");
}
