//! Checkpoints and policies cannot be silently corrupted: random byte flips and truncations of a
//! real run's files are either refused or load exactly the data written; a damaged latest
//! checkpoint falls back to the previous one with a message naming both; failed writes leave no
//! temp file and say what is true; files from before checksums load, flagged unverified.

use dynagoal_core::GoalEnv;
use dynagoal_core::point::{self, POINT_REACH_ID, PointReach};
use dynagoal_learn::checkpoint::{
    CHECKPOINT_FILE, CheckpointError, DAMAGED_CHECKPOINT_FILE, PREVIOUS_CHECKPOINT_FILE, TrainState,
};
use dynagoal_learn::config::{GoalSource, TrainConfig};
use dynagoal_learn::curriculum::EnvGoals;
use dynagoal_learn::metrics::{EpochMetrics, MetricSink};
use dynagoal_learn::policy::Policy;
use dynagoal_learn::tensor_file::{CHECKSUMS_KEY, Integrity};
use dynagoal_learn::train::{POLICY_FILE, RunControl, train};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::AtomicBool;

struct Discard;

impl MetricSink for Discard {
    fn epoch(&mut self, _: &EpochMetrics) -> std::io::Result<()> {
        Ok(())
    }
}

/// A finished two-epoch PointReach run with a checkpoint after each epoch, so both the latest
/// and the previous checkpoint exist. Tests copy its files; none changes it.
fn trained_run() -> &'static Path {
    static RUN: OnceLock<PathBuf> = OnceLock::new();
    RUN.get_or_init(|| {
        let mut config: TrainConfig =
            toml::from_str(include_str!("../../../configs/point_reach.toml")).unwrap();
        config.schedule.epochs = 2;
        config.schedule.cycles_per_epoch = 2;
        config.schedule.eval_episodes = 2;
        config.schedule.checkpoint_every = std::num::NonZeroUsize::new(1);
        config.agent.updates_per_cycle = 4;
        let envs: Vec<Box<dyn GoalEnv>> = vec![Box::new(PointReach::new())];
        let resolved = config.resolve(envs[0].spec(), GoalSource::Env, 3).unwrap();
        let run_dir = scratch_dir("fixture");
        let stop = AtomicBool::new(false);
        let control = RunControl {
            resume: None,
            config_toml: "the config",
            stop: &stop,
            coverage: None,
        };
        train(
            &resolved,
            envs,
            &point::REWARD,
            &mut EnvGoals,
            &mut Discard,
            &run_dir,
            control,
        )
        .unwrap();
        run_dir
    })
}

fn scratch_dir(label: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("dynagoal-integrity-{label}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A fresh copy of the fixture's checkpoints in its own directory.
fn copied_run(label: &str) -> PathBuf {
    let dir = scratch_dir(label);
    for name in [CHECKPOINT_FILE, PREVIOUS_CHECKPOINT_FILE] {
        std::fs::copy(trained_run().join(name), dir.join(name)).unwrap();
    }
    dir
}

fn any_config(_: &str) -> bool {
    true
}

fn parse(bytes: &[u8]) -> Result<(TrainState<'static>, Integrity), CheckpointError> {
    TrainState::from_bytes(bytes, "test", Some((POINT_REACH_ID, &any_config)))
}

/// Damages `bytes` at random: flips 1-3 bytes (a third of the time inside the JSON header,
/// where the metadata and the tensor table live), or truncates.
fn damage(bytes: &[u8], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let header_end = 8 + u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut damaged = bytes.to_vec();
    if rng.random_bool(0.1) {
        damaged.truncate(rng.random_range(0..bytes.len()));
        return damaged;
    }
    for _ in 0..rng.random_range(1..=3) {
        let position = if rng.random_bool(1.0 / 3.0) {
            rng.random_range(0..header_end)
        } else {
            rng.random_range(0..bytes.len())
        };
        damaged[position] ^= rng.random_range(1..=255u8);
    }
    damaged
}

#[test]
fn flipped_or_truncated_checkpoints_are_refused_or_load_exactly_what_was_written() {
    let bytes = std::fs::read(trained_run().join(CHECKPOINT_FILE)).unwrap();
    let (original, integrity) = parse(&bytes).unwrap();
    assert_eq!(integrity, Integrity::Verified);
    assert_eq!(
        parse(&bytes).unwrap().0,
        original,
        "a clean load is not repeatable"
    );
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let mut refused = 0;
    const TRIALS: usize = 1500;
    for trial in 0..TRIALS {
        let damaged = damage(&bytes, &mut rng);
        match parse(&damaged) {
            Err(CheckpointError::Corrupt { .. }) => refused += 1,
            Err(other) => panic!("trial {trial}: damage reported as {other}"),
            // Only harmless damage may load, e.g. one whitespace character of the JSON header
            // turned into another.
            Ok((state, integrity)) => {
                assert_eq!(integrity, Integrity::Verified, "trial {trial}");
                assert!(state == original, "trial {trial}: corrupt data loaded");
            }
        }
    }
    // Nearly every damage is refused; a silent pass-through would show here.
    assert!(
        refused > TRIALS * 9 / 10,
        "only {refused} of {TRIALS} refused"
    );
}

#[test]
fn flipped_or_truncated_policies_are_refused_or_load_exactly_what_was_written() {
    let bytes = std::fs::read(trained_run().join(POLICY_FILE)).unwrap();
    let load = |bytes: &[u8]| Policy::from_bytes(bytes, "test", POINT_REACH_ID);
    let (original, integrity) = load(&bytes).unwrap();
    assert_eq!(integrity, Integrity::Verified);
    let mut rng = ChaCha8Rng::seed_from_u64(61);
    let mut refused = 0;
    const TRIALS: usize = 1000;
    for trial in 0..TRIALS {
        match load(&damage(&bytes, &mut rng)) {
            Err(_) => refused += 1,
            Ok((policy, _)) => {
                let same = policy.actor_parameters() == original.actor_parameters()
                    && policy.observation_normalizer.state()
                        == original.observation_normalizer.state()
                    && policy.goal_normalizer.state() == original.goal_normalizer.state();
                assert!(same, "trial {trial}: corrupt data loaded");
            }
        }
    }
    assert!(
        refused > TRIALS * 9 / 10,
        "only {refused} of {TRIALS} refused"
    );
}

fn resume(run_dir: &Path) -> Result<dynagoal_learn::checkpoint::Resumed, CheckpointError> {
    TrainState::load_for_resume(run_dir, POINT_REACH_ID, &any_config)
}

#[test]
fn a_damaged_or_missing_latest_checkpoint_falls_back_to_the_previous_naming_both() {
    let (latest_state, _) =
        parse(&std::fs::read(trained_run().join(CHECKPOINT_FILE)).unwrap()).unwrap();
    assert_eq!(latest_state.progress.epoch, 2);
    let intact = resume(&copied_run("intact")).unwrap();
    assert!(intact.warnings.is_empty(), "{:?}", intact.warnings);
    assert_eq!(intact.state, latest_state);

    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for (label, change) in [
        ("flipped", Some(true)),
        ("truncated", Some(false)),
        ("missing", None),
    ] {
        let dir = copied_run(label);
        let latest = dir.join(CHECKPOINT_FILE);
        let mut bytes = std::fs::read(&latest).unwrap();
        match change {
            Some(true) => {
                let position = rng.random_range(0..bytes.len());
                bytes[position] ^= 0x10;
                std::fs::write(&latest, &bytes).unwrap();
            }
            Some(false) => std::fs::write(&latest, &bytes[..bytes.len() - 100]).unwrap(),
            None => std::fs::remove_file(&latest).unwrap(),
        }
        let resumed = resume(&dir).unwrap();
        assert_eq!(resumed.path, dir.join(PREVIOUS_CHECKPOINT_FILE), "{label}");
        assert_eq!(resumed.state.progress.epoch, 1, "{label}");
        let warning = resumed.warnings.join(" ");
        assert!(
            warning.contains(CHECKPOINT_FILE) && warning.contains(PREVIOUS_CHECKPOINT_FILE),
            "{label}: {warning}"
        );
        // The damaged file is moved aside, so the next save cannot keep it as "previous".
        assert!(!latest.exists(), "{label}");
        assert_eq!(dir.join(DAMAGED_CHECKPOINT_FILE).exists(), change.is_some());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    let dir = copied_run("both-damaged");
    for name in [CHECKPOINT_FILE, PREVIOUS_CHECKPOINT_FILE] {
        let mut bytes = std::fs::read(dir.join(name)).unwrap();
        let middle = bytes.len() / 2;
        bytes[middle] ^= 0x01;
        std::fs::write(dir.join(name), &bytes).unwrap();
    }
    let message = resume(&dir).unwrap_err().to_string();
    assert!(
        message.contains(CHECKPOINT_FILE)
            && message.contains(PREVIOUS_CHECKPOINT_FILE)
            && message.contains("new --run-dir"),
        "{message}"
    );
    assert!(
        dir.join(CHECKPOINT_FILE).exists(),
        "nothing moves on refusal"
    );
    std::fs::remove_dir_all(&dir).unwrap();

    let empty = scratch_dir("empty");
    let message = resume(&empty).unwrap_err().to_string();
    assert!(message.contains("has no checkpoint"), "{message}");
    std::fs::remove_dir_all(&empty).unwrap();
}

/// Rewrites a file as format version 1 wrote it: no checksums.
fn without_checksums(bytes: &[u8]) -> Vec<u8> {
    let (_, header) = safetensors::SafeTensors::read_metadata(bytes).unwrap();
    let tensors = safetensors::SafeTensors::deserialize(bytes).unwrap();
    let mut metadata = header.metadata().clone().unwrap();
    metadata.remove(CHECKSUMS_KEY).unwrap();
    metadata.insert("format_version".into(), "1".into());
    safetensors::serialize(tensors.tensors(), Some(metadata)).unwrap()
}

#[test]
fn files_from_before_checksums_load_flagged_unverified_and_new_ones_require_them() {
    let bytes = std::fs::read(trained_run().join(CHECKPOINT_FILE)).unwrap();
    let (original, _) = parse(&bytes).unwrap();
    let legacy = without_checksums(&bytes);
    let (state, integrity) = parse(&legacy).unwrap();
    assert_eq!(integrity, Integrity::Unchecked);
    assert_eq!(state, original);

    let dir = copied_run("legacy");
    std::fs::write(dir.join(CHECKPOINT_FILE), &legacy).unwrap();
    let resumed = resume(&dir).unwrap();
    assert!(
        resumed.warnings.len() == 1 && resumed.warnings[0].contains("cannot be verified"),
        "{:?}",
        resumed.warnings
    );
    std::fs::remove_dir_all(&dir).unwrap();

    // A version-2 file whose checksums entry is lost is refused, not read as version 1.
    let mut stripped = without_checksums(&bytes);
    let version_one = br#""format_version":"1""#;
    let at = stripped
        .windows(version_one.len())
        .position(|window| window == version_one)
        .unwrap();
    stripped[at + version_one.len() - 2] = b'2';
    let message = parse(&stripped).unwrap_err().to_string();
    assert!(message.contains("checksums are missing"), "{message}");

    let policy = std::fs::read(trained_run().join(POLICY_FILE)).unwrap();
    let (_, integrity) =
        Policy::from_bytes(&without_checksums(&policy), "test", POINT_REACH_ID).unwrap();
    assert_eq!(integrity, Integrity::Unchecked);
}

#[test]
fn saves_keep_the_previous_checkpoint_and_failed_writes_leave_no_temp_file() {
    let bytes = std::fs::read(trained_run().join(CHECKPOINT_FILE)).unwrap();
    let (state, _) = parse(&bytes).unwrap();
    let dir = scratch_dir("writes");
    let latest = dir.join(CHECKPOINT_FILE);
    let previous = dir.join(PREVIOUS_CHECKPOINT_FILE);
    let temporary = dir.join(format!(".{CHECKPOINT_FILE}.tmp"));

    // No checkpoint yet, and the write cannot land (a directory holds its name).
    std::fs::create_dir_all(latest.join("blocker")).unwrap();
    let message = state.save(&latest).unwrap_err().to_string();
    assert!(message.contains("no earlier checkpoint"), "{message}");
    assert!(!temporary.exists(), "the temp file was left behind");
    std::fs::remove_dir_all(&latest).unwrap();

    state.save(&latest).unwrap();
    let mut later = state.clone();
    later.progress.epoch += 1;
    later.save(&latest).unwrap();
    assert_eq!(resume(&dir).unwrap().state, later);
    assert_eq!(
        TrainState::load(&previous, POINT_REACH_ID, &any_config)
            .unwrap()
            .0,
        state
    );

    // The previous slot cannot be replaced: the latest stays, and the message says so.
    std::fs::remove_file(&previous).unwrap();
    std::fs::create_dir_all(previous.join("blocker")).unwrap();
    let message = state.save(&latest).unwrap_err().to_string();
    assert!(
        message.contains(&format!("{}, is unchanged", latest.display())),
        "{message}"
    );
    assert!(!temporary.exists(), "the temp file was left behind");
    assert_eq!(resume(&dir).unwrap().state, later);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_full_disk_during_a_checkpoint_write_removes_the_temp_file_and_says_what_is_true() {
    let bytes = std::fs::read(trained_run().join(CHECKPOINT_FILE)).unwrap();
    let (state, _) = parse(&bytes).unwrap();
    let dir = scratch_dir("full-disk");
    let latest = dir.join(CHECKPOINT_FILE);
    let temporary = dir.join(format!(".{CHECKPOINT_FILE}.tmp"));
    // The temp file's name leads to /dev/full: every write fails with ENOSPC, as on a full disk.
    let fill = || std::os::unix::fs::symlink("/dev/full", &temporary).unwrap();

    fill();
    let message = state.save(&latest).unwrap_err().to_string();
    assert!(
        message.contains("No space left on device") && message.contains("no earlier checkpoint"),
        "{message}"
    );
    assert!(
        temporary.symlink_metadata().is_err(),
        "the temp file was left behind"
    );
    assert!(!latest.exists());

    state.save(&latest).unwrap();
    fill();
    let message = state.save(&latest).unwrap_err().to_string();
    assert!(
        message.contains(&format!("{}, is unchanged", latest.display())),
        "{message}"
    );
    assert!(
        temporary.symlink_metadata().is_err(),
        "the temp file was left behind"
    );
    assert_eq!(resume(&dir).unwrap().state, state);
    std::fs::remove_dir_all(&dir).unwrap();
}
