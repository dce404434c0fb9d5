//! Exact resume as a user meets it: same seed, same metrics; killed, interrupted (SIGTERM) and
//! extended runs of every goal source and backbone continue bit for bit; damaged or mismatched
//! checkpoints are refused with a clear error; a run killed at random moments still resumes.

mod common;

use common::{
    assert_fails_with, dynagoal, metrics_without_wall_clock, stderr, temp_dir, train_point_reach,
};
use std::process::Command;

const RESUME_ARGS: [&str; 10] = [
    "train",
    "--env",
    "FetchReach-v4",
    "--goals",
    "ddf",
    "--seed",
    "4",
    "--epochs",
    "6",
    "--quiet",
];

const RESUME_SETTINGS: [&str; 6] = [
    "schedule.cycles_per_epoch=3",
    "schedule.eval_episodes=4",
    "agent.updates_per_cycle=10",
    "ddf.retrain_every=250",
    "ddf.train_steps=10",
    "snapshots.every=1",
];

/// Waits until a running train has logged `epochs` rows (and, with `checkpoint`, written a
/// checkpoint), polling fast so the caller can interrupt it before it finishes.
fn wait_for_epochs(run_dir: &std::path::Path, epochs: usize, checkpoint: bool) {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    loop {
        let rows = std::fs::read_to_string(run_dir.join("metrics.csv"))
            .map_or(0, |text| text.lines().count());
        // The header plus `epochs` rows.
        if rows > epochs && (!checkpoint || run_dir.join("checkpoint.safetensors").exists()) {
            return;
        }
        assert!(std::time::Instant::now() < deadline, "run made no progress");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
}

fn resume_test_run(run_dir: &std::path::Path) -> std::process::Command {
    resume_test_run_with(run_dir, "ddf")
}

/// Starts `run` (training into `run_dir`), SIGKILLs it once the checkpoint after epoch 2 exists,
/// resumes it and checks its metrics equal `expected` (the uninterrupted run's).
fn kill_after_a_checkpoint_and_resume(
    mut run: Command,
    run_dir: &std::path::Path,
    expected: &[String],
    goals: &str,
) {
    let mut child = run.spawn().unwrap();
    wait_for_epochs(run_dir, 3, true);
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !run_dir.join("summary.json").exists(),
        "the {goals} run finished before it was killed; the test proves nothing"
    );
    let output = dynagoal(
        &["train", "--resume", run_dir.to_str().unwrap(), "--quiet"],
        None,
    );
    assert!(output.status.success(), "{}", stderr(&output));
    assert_eq!(
        metrics_without_wall_clock(run_dir),
        expected,
        "resumed {goals} run differs from the uninterrupted one"
    );
}

/// The resume test's run with another goal source.
fn resume_test_run_with(run_dir: &std::path::Path, goals: &str) -> std::process::Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_dynagoal"));
    let mut args = RESUME_ARGS;
    args[4] = goals;
    command.args(args).arg("--run-dir").arg(run_dir);
    for setting in RESUME_SETTINGS {
        command.args(["--set", setting]);
    }
    // Small densities keep the MEGA runs fast; the DDF ignores these.
    command.args([
        "--set",
        "mega.density_samples=1000",
        "--set",
        "mega.alpha_desired_goal_samples=200",
    ]);
    command
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    command
}

#[test]
fn same_seed_gives_the_same_metrics_and_a_killed_run_resumes_exactly() {
    let reference = temp_dir("resume-reference");
    let again = temp_dir("resume-again");
    let killed = temp_dir("resume-killed");
    assert!(resume_test_run(&reference).status().unwrap().success());
    assert!(resume_test_run(&again).status().unwrap().success());
    let expected = metrics_without_wall_clock(&reference);
    assert_eq!(expected.len(), 6);
    assert_eq!(
        expected,
        metrics_without_wall_clock(&again),
        "same seed and config must give the same metrics.csv"
    );

    // SIGKILL once the checkpoint after epoch 2 exists, before the run finishes.
    kill_after_a_checkpoint_and_resume(resume_test_run(&killed), &killed, &expected, "ddf");
    let goals = |dir: &std::path::Path| std::fs::read_to_string(dir.join("goals.csv")).unwrap();
    assert_eq!(
        goals(&killed),
        goals(&reference),
        "goal snapshots differ after resume"
    );
    for dir in [reference, again, killed] {
        std::fs::remove_dir_all(dir).unwrap();
    }
}

#[test]
fn killed_mega_and_omega_runs_resume_exactly() {
    for goals in ["mega", "omega"] {
        let reference = temp_dir(&format!("resume-{goals}-reference"));
        let killed = temp_dir(&format!("resume-{goals}-killed"));
        assert!(
            resume_test_run_with(&reference, goals)
                .status()
                .unwrap()
                .success()
        );
        let expected = metrics_without_wall_clock(&reference);
        assert_eq!(expected.len(), 6);
        let header = std::fs::read_to_string(reference.join("metrics.csv")).unwrap();
        let header = header.lines().next().unwrap();
        for column in [
            "goals_distance_p50",
            "goals_replaced_distance_p50",
            "mega_cutoff",
        ] {
            assert!(header.contains(column), "{goals}: no {column} in {header}");
        }
        assert_eq!(header.contains("omega_alpha"), goals == "omega");

        kill_after_a_checkpoint_and_resume(
            resume_test_run_with(&killed, goals),
            &killed,
            &expected,
            goals,
        );
        let goals_csv =
            |dir: &std::path::Path| std::fs::read_to_string(dir.join("goals.csv")).unwrap();
        assert_eq!(goals_csv(&killed), goals_csv(&reference));
        assert!(goals_csv(&reference).contains(",proposed_goal,"));
        for dir in [reference, killed] {
            std::fs::remove_dir_all(dir).unwrap();
        }
    }
}

/// SAC and TQC (each on a curriculum: SAC with the DDF, TQC with MEGA) train, write their
/// statistics and their policy, evaluate, and a run extended from its checkpoint equals a longer
/// one (the agent's networks, optimisers, targets and temperature resume exactly).
#[test]
fn sac_and_tqc_runs_on_curricula_resume_exactly_and_evaluate() {
    for (algo, goals) in [("sac", "ddf"), ("tqc", "mega")] {
        let longer = temp_dir(&format!("{algo}-longer"));
        let extended = temp_dir(&format!("{algo}-extended"));
        let train = |run_dir: &std::path::Path, epochs: &'static str| {
            let mut args = RESUME_ARGS;
            (args[4], args[8]) = (goals, epochs);
            let mut command = Command::new(env!("CARGO_BIN_EXE_dynagoal"));
            command.args(args).arg("--run-dir").arg(run_dir);
            for setting in RESUME_SETTINGS {
                command.args(["--set", setting]);
            }
            command.args([
                "--algo",
                algo,
                "--set",
                "mega.density_samples=1000",
                "--set",
                "sac.hidden=[32, 32]",
                "--set",
                "agent.batch_size=64",
            ]);
            command.output().unwrap()
        };
        let output = train(&longer, "3");
        assert!(output.status.success(), "{algo}: {}", stderr(&output));
        let output = train(&extended, "2");
        assert!(output.status.success(), "{algo}: {}", stderr(&output));
        let output = dynagoal(
            &[
                "train",
                "--resume",
                extended.to_str().unwrap(),
                "--epochs",
                "3",
                "--quiet",
            ],
            None,
        );
        assert!(output.status.success(), "{algo}: {}", stderr(&output));
        let expected = metrics_without_wall_clock(&longer);
        assert_eq!(expected.len(), 3);
        assert_eq!(
            metrics_without_wall_clock(&extended),
            expected,
            "{algo}: the extended run differs from the longer one"
        );
        let header = std::fs::read_to_string(longer.join("metrics.csv")).unwrap();
        let header = header.lines().next().unwrap().to_string();
        for column in ["critic_loss", "actor_loss", "temperature", "entropy"] {
            assert!(header.contains(column), "{algo}: no {column} in {header}");
        }
        let config = std::fs::read_to_string(longer.join("config.toml")).unwrap();
        assert!(config.contains(&format!("algo = \"{algo}\"")), "{config}");
        assert!(
            config.contains("batch_size = 64"),
            "--set wins over --algo's recipe"
        );

        let output = dynagoal(
            &[
                "eval",
                longer.to_str().unwrap(),
                "--episodes",
                "4",
                "--json",
            ],
            None,
        );
        assert!(output.status.success(), "{algo}: {}", stderr(&output));
        let deterministic = String::from_utf8(output.stdout).unwrap();
        assert!(
            deterministic.contains("\"episodes\":4")
                && deterministic.contains("\"actions\":\"deterministic\""),
            "{algo}: {deterministic}"
        );
        let sampled = |seed: &str| {
            let run = longer.to_str().unwrap();
            let args = ["eval", run, "--episodes", "4", "--json", "--stochastic"];
            let output = dynagoal(&[&args[..], &["--seed", seed]].concat(), None);
            assert!(output.status.success(), "{algo}: {}", stderr(&output));
            String::from_utf8(output.stdout).unwrap()
        };
        let first = sampled("3");
        assert!(first.contains("\"actions\":\"sampled\""), "{algo}: {first}");
        assert_eq!(first, sampled("3"), "{algo}: the draws come from --seed");
        for dir in [longer, extended] {
            std::fs::remove_dir_all(dir).unwrap();
        }
    }
}

#[test]
fn a_finished_run_extended_with_more_epochs_equals_a_longer_run() {
    let longer = temp_dir("extend-reference");
    let extended = temp_dir("extend-extended");
    let train = |run_dir: &std::path::Path, epochs: &str, threads: &str| {
        train_point_reach(
            run_dir.to_str().unwrap(),
            &["--seed", "2", "--epochs", epochs, "--set", threads],
        )
    };
    assert!(
        train(&longer, "3", "schedule.rollout_threads=1")
            .status
            .success()
    );
    assert!(
        train(&extended, "2", "schedule.rollout_threads=2")
            .status
            .success()
    );
    assert!(extended.join("summary.json").exists());
    let resume = |epochs: &str, setting: &str| {
        dynagoal(
            &[
                "train",
                "--resume",
                extended.to_str().unwrap(),
                "--epochs",
                epochs,
                "--set",
                setting,
                "--quiet",
            ],
            None,
        )
    };
    let output = resume("1", "schedule.rollout_threads=1");
    assert_fails_with(&output, &["must be at least 2"]);
    let output = resume("3", "agent.batch_size=64");
    assert_fails_with(
        &output,
        &["would change the results", "schedule.rollout_threads"],
    );
    assert!(
        extended.join("summary.json").exists(),
        "a refused resume changed the run"
    );
    // Threads may change on resume: the results do not depend on them.
    let output = resume("3", "schedule.rollout_threads=1");
    assert!(output.status.success(), "{}", stderr(&output));
    let expected = metrics_without_wall_clock(&longer);
    assert_eq!(expected.len(), 3);
    assert_eq!(metrics_without_wall_clock(&extended), expected);
    let config = |dir: &std::path::Path| std::fs::read_to_string(dir.join("config.toml")).unwrap();
    assert_eq!(config(&extended), config(&longer));
    let summary = std::fs::read_to_string(extended.join("summary.json")).unwrap();
    assert!(summary.contains("\"epochs\":3"), "{summary}");
    for dir in [longer, extended] {
        std::fs::remove_dir_all(dir).unwrap();
    }
}

#[test]
fn corrupt_or_mismatched_checkpoints_are_refused_with_a_clear_error() {
    let run_dir = temp_dir("corrupt");
    let run = run_dir.to_str().unwrap();
    let output = train_point_reach(run, &["--epochs", "2"]);
    assert!(output.status.success(), "{}", stderr(&output));
    let checkpoint = run_dir.join("checkpoint.safetensors");
    let previous = run_dir.join("checkpoint.previous.safetensors");
    let bytes = std::fs::read(&checkpoint).unwrap();
    let previous_bytes = std::fs::read(&previous).unwrap();

    // A truncated latest checkpoint: reported, and the run continues from the previous one.
    std::fs::write(&checkpoint, &bytes[..bytes.len() / 2]).unwrap();
    let output = dynagoal(&["train", "--resume", run, "--quiet"], None);
    let message = stderr(&output);
    assert!(
        output.status.success()
            && message.contains("corrupt or truncated")
            && message.contains("resuming from the previous checkpoint")
            && message.contains("checkpoint.previous.safetensors")
            && !message.contains("start a new run or restore a backup"),
        "only what happens: {message}"
    );
    // Both damaged: refused, naming both.
    for (path, good) in [(&checkpoint, &bytes), (&previous, &previous_bytes)] {
        let mut damaged = good.clone();
        let middle = damaged.len() / 2;
        damaged[middle] ^= 0x04;
        std::fs::write(path, damaged).unwrap();
    }
    let output = dynagoal(&["train", "--resume", run, "--quiet"], None);
    let fragments = [
        "no usable checkpoint",
        "checkpoint.previous.safetensors",
        "new --run-dir",
    ];
    assert_fails_with(&output, &fragments);

    std::fs::write(&checkpoint, &bytes).unwrap();
    let config = std::fs::read_to_string(run_dir.join("config.toml")).unwrap();
    std::fs::write(
        run_dir.join("config.toml"),
        config.replace("seed = 0", "seed = 1"),
    )
    .unwrap();
    let output = dynagoal(&["train", "--resume", run, "--quiet"], None);
    assert_fails_with(&output, &["another config"]);

    std::fs::remove_file(&checkpoint).unwrap();
    std::fs::remove_file(&previous).unwrap();
    let output = dynagoal(&["train", "--resume", run, "--quiet"], None);
    assert_fails_with(&output, &["has no checkpoint"]);
    std::fs::remove_dir_all(&run_dir).unwrap();
}

#[test]
fn sigterm_checkpoints_mid_epoch_and_says_how_to_resume() {
    let reference = temp_dir("sigterm-reference");
    let stopped = temp_dir("sigterm-stopped");
    assert!(resume_test_run(&reference).status().unwrap().success());
    let child = resume_test_run(&stopped).spawn().unwrap();
    wait_for_epochs(&stopped, 2, false);
    let status = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let output = child.wait_with_output().unwrap();
    assert_eq!(output.status.code(), Some(130), "{}", stderr(&output));
    assert!(
        stderr(&output).contains("dynagoal train --resume"),
        "{}",
        stderr(&output)
    );
    assert!(!stopped.join("summary.json").exists());
    let output = dynagoal(
        &["train", "--resume", stopped.to_str().unwrap(), "--quiet"],
        None,
    );
    assert!(output.status.success(), "{}", stderr(&output));
    assert_eq!(
        metrics_without_wall_clock(&stopped),
        metrics_without_wall_clock(&reference)
    );
    for dir in [reference, stopped] {
        std::fs::remove_dir_all(dir).unwrap();
    }
}

/// splitmix64: the torture test's reproducible random moments.
struct Moments(u64);

impl Moments {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
}

fn torture_run(run_dir: &std::path::Path) -> Command {
    let resume = run_dir.join("checkpoint.safetensors").exists()
        || run_dir.join("checkpoint.previous.safetensors").exists();
    let mut command = Command::new(env!("CARGO_BIN_EXE_dynagoal"));
    if resume {
        command.arg("train").arg("--resume").arg(run_dir);
    } else {
        // Killed before its first checkpoint: start over, as a sweep does.
        let _ = std::fs::remove_dir_all(run_dir);
        command.args([
            "train",
            "--env",
            "PointReach-v0",
            "--seed",
            "5",
            "--epochs",
            "60",
            "--set",
            "schedule.cycles_per_epoch=2",
            "--set",
            "agent.updates_per_cycle=10",
            "--set",
            "schedule.eval_episodes=5",
            "--set",
            "schedule.checkpoint_every=1",
        ]);
        command.arg("--run-dir").arg(run_dir);
    }
    command
        .args(["--quiet", "--no-tensorboard"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null());
    command
}

#[test]
fn a_run_killed_at_random_moments_and_inside_checkpoint_writes_resumes_exactly() {
    let reference = temp_dir("torture-reference");
    let killed = temp_dir("torture-killed");
    assert!(torture_run(&reference).status().unwrap().success());
    let expected = metrics_without_wall_clock(&reference);
    assert_eq!(expected.len(), 60);

    let temporary = killed.join(".checkpoint.safetensors.tmp");
    let mut moments = Moments(16);
    let (mut kills, mut inside_writes) = (0, 0);
    while kills < 24 {
        // A temp file left by an earlier kill would look like a write in progress.
        let _ = std::fs::remove_file(&temporary);
        let mut child = torture_run(&killed).spawn().unwrap();
        if kills % 2 == 0 {
            // Anywhere: before the first checkpoint, mid-cycle, mid-write of any file; at most
            // about two epochs in, so the run cannot finish before the last kill.
            std::thread::sleep(std::time::Duration::from_micros(moments.next() % 100_000));
        } else {
            // Inside a checkpoint write: as soon as its temp file appears.
            let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
            while !temporary.exists() && std::time::Instant::now() < deadline {
                std::thread::sleep(std::time::Duration::from_micros(20));
            }
        }
        child.kill().unwrap();
        child.wait().unwrap();
        assert!(
            !killed.join("summary.json").exists(),
            "the run finished before kill {kills}; the test proves less than it says"
        );
        if kills % 2 == 1 && temporary.exists() {
            inside_writes += 1;
        }
        kills += 1;
    }
    println!("{kills} kills, {inside_writes} inside checkpoint writes");
    assert!(
        inside_writes >= 6,
        "only {inside_writes} of 12 kills landed inside a checkpoint write"
    );
    assert!(torture_run(&killed).status().unwrap().success());
    assert_eq!(
        metrics_without_wall_clock(&killed),
        expected,
        "the run killed {kills} times differs from the uninterrupted one"
    );
    for dir in [reference, killed] {
        std::fs::remove_dir_all(dir).unwrap();
    }
}
