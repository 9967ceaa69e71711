//! Vehicle files: `parse_vehicle_str` + `build_vehicle` on arbitrary text, then `check`'s
//! report and a second of simulation for what loads (src/fuzz_harness.rs).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    marine_sitl::fuzz_harness::vehicle_file(data);
});
