//! One RK4 step (1 ms) of every vehicle in params/vehicles/ under mid commands, the BlueROV2
//! on a tether of 20 and of 50 segments, and the hand-written floor (tools/floors/floor6dof.c
//! in Rust) with each marine vehicle's own actuator count. `marine-sitl bench` prints the same as a table with the ratios.
//!
//! `cargo bench --bench step` (`-- bluerov2` for one vehicle; criterion's own flags after `--`).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use marine_sitl::bench::floor::floor;
use marine_sitl::bench::{driven, floor_applies, vehicle_files};
use std::collections::BTreeSet;
use std::path::Path;
use std::time::Duration;

fn steps(c: &mut Criterion) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("params/vehicles");
    let mut group = c.benchmark_group("step");
    let mut counts = BTreeSet::new();
    for path in vehicle_files(&dir).expect("params/vehicles/") {
        let vehicle = marine_sitl::config::load_vehicle(&path).unwrap_or_else(|e| panic!("{e}"));
        if floor_applies(&vehicle) {
            counts.insert(vehicle.actuators.len());
        }
        let mut sim = driven(vehicle);
        let id = BenchmarkId::new("vehicle", &sim.vehicle.name);
        group.bench_function(id, |b| b.iter(|| sim.step()));
        // A blown-up simulation refuses to step: its time would be nothing's.
        assert!(
            sim.blow_up().is_none(),
            "{}: blew up under the benchmark",
            sim.vehicle.name
        );
    }
    // The BlueROV2 on scenarios/tether_rov.toml's tether, in 20 and 50 segments.
    let bluerov2 = marine_sitl::config::load_vehicle(&dir.join("bluerov2.toml"))
        .unwrap_or_else(|e| panic!("{e}"));
    for segments in [20, 50] {
        let mut sim = marine_sitl::bench::tethered(bluerov2.clone(), segments)
            .unwrap_or_else(|e| panic!("{e}"));
        group.bench_function(BenchmarkId::new("bluerov2_tether", segments), |b| {
            b.iter(|| sim.step())
        });
        assert!(sim.blow_up().is_none(), "bluerov2 on a tether blew up");
    }
    for n in counts {
        let mut fl = floor(n).expect("a floor for every actuator count");
        group.bench_function(BenchmarkId::new("floor_thrusters", n), |b| {
            b.iter(|| fl.step())
        });
        assert!(fl.state().iter().all(|x| x.is_finite()));
    }
    group.finish();
}

criterion_group! {
    name = benches;
    // A few seconds each, so that the whole catalogue runs in about a minute.
    config = Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = steps
}
criterion_main!(benches);
