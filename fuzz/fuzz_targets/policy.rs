//! Policy loading must reject any corrupt or hostile file with an error, never a panic.
#![no_main]

use dynagoal_learn::policy::Policy;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = Policy::from_bytes(data, "fuzz input", "PointReach-v0");
});
