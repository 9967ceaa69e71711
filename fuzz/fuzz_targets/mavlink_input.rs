//! MAVLink HIL input: framing (`MavDecoder`), message decoding and `HilSession::receive`
//! applying it to a simulation (src/fuzz_harness.rs).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    marine_sitl::fuzz_harness::mavlink_input(data);
});
