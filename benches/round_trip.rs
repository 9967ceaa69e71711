//! Lockstep round trips over loopback, one frame per iteration, each with its floor (a
//! server on the same transport that answers at once, the same scripted autopilot):
//! - ArduPilot's JSON link: a binary servo packet to an `ArduPilotServer` serving the
//!   BlueROV2, its JSON reply back (one 833 µs frame at 1200 Hz);
//! - the MAVLink HIL link over TCP: HIL_ACTUATOR_CONTROLS from a scripted PX4, the next
//!   HIL_SENSOR back (4 ms of steps, and HIL_GPS, HIL_STATE_QUATERNION… when due).
//!
//! `cargo bench --bench round_trip`. `marine-sitl bench` prints the same with the ratios.

use criterion::{criterion_group, criterion_main, Criterion};
use marine_sitl::bench::loopback::{Echo, ScriptedArduPilot, ScriptedPx4};
use marine_sitl::bench::{
    ardupilot_lockstep, hil_lockstep, mid_controls, mid_pwm, ARDUPILOT_FRAME_RATE,
};
use std::path::Path;
use std::time::Duration;

fn vehicle() -> marine_sitl::Vehicle {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("params/vehicles/bluerov2.toml");
    marine_sitl::config::load_vehicle(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn ardupilot(c: &mut Criterion) {
    let vehicle = vehicle();
    let mut group = c.benchmark_group("ardupilot_json_udp");
    let echo = Echo::udp().unwrap();
    let mut client =
        ScriptedArduPilot::new(echo.addr, ARDUPILOT_FRAME_RATE, &mid_pwm(&vehicle)).unwrap();
    group.bench_function("floor_echo", |b| {
        b.iter(|| client.round_trip().expect("a reply"))
    });
    drop(echo);
    let (server, mut client) = ardupilot_lockstep(vehicle).unwrap();
    group.bench_function("lockstep_bluerov2", |b| {
        b.iter(|| client.round_trip().expect("a reply"))
    });
    group.finish();
    let (_, link) = server.finish().unwrap();
    assert_eq!(link.stats.malformed, 0);
}

fn hil(c: &mut Criterion) {
    let vehicle = vehicle();
    let mut group = c.benchmark_group("mavlink_hil_tcp");
    let echo = Echo::tcp_hil_sensor().unwrap();
    let mut client = ScriptedPx4::connect(echo.addr, mid_controls(&vehicle)).unwrap();
    group.bench_function("floor_echo", |b| {
        b.iter(|| client.round_trip().expect("a HIL_SENSOR"))
    });
    drop(client);
    drop(echo);
    let (server, mut client) = hil_lockstep(vehicle).unwrap();
    group.bench_function("lockstep_bluerov2", |b| {
        b.iter(|| client.round_trip().expect("a HIL_SENSOR"))
    });
    group.finish();
    drop(client);
    let (_, session) = server.finish().unwrap();
    assert_eq!(session.stats.malformed, 0);
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));
    targets = ardupilot, hil
}
criterion_main!(benches);
