//! MAVLink HIL input on a signed link: the framing, then the signature checks (the crate's
//! signing, our reasons) and what passes applied, as `mavlink_input` (src/fuzz_harness.rs).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    marine_sitl::fuzz_harness::mavlink_signed_input(data);
});
