//! ArduPilot JSON link: length-prefixed datagrams through `parse_servo_packet` and
//! `ArduPilotLink::handle` driving a simulation (src/fuzz_harness.rs).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    marine_sitl::fuzz_harness::ardupilot_packets(data);
});
