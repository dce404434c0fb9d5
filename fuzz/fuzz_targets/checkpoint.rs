//! Checkpoint loading must reject any corrupt or hostile file with an error, never a panic.
#![no_main]

use dynagoal_learn::checkpoint::TrainState;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = TrainState::from_bytes(data, "fuzz input", None);
});
