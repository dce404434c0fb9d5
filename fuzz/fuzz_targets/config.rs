//! Config parsing and validation must never panic, whatever the file holds.
#![no_main]

use dynagoal_core::GoalEnv;
use dynagoal_learn::config::{GoalSource, TrainConfig};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(config) = toml::from_str::<TrainConfig>(text) else { return };
    let env = dynagoal_core::point::PointReach::new();
    for goals in GoalSource::ALL {
        let _ = config.clone().resolve(env.spec(), goals, 0);
    }
});
