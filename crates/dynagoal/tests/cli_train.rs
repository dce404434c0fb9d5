//! `train` and `eval` as a user runs them: the run directory, config errors, the kernel choice,
//! DDF diagnostics, divergence and unwritable directories, labels, the printed next commands.

mod common;

use common::{assert_fails_with, dynagoal, stderr, temp_dir, train_point_reach};
use std::process::{Command, Output};

#[test]
fn train_writes_a_run_directory_that_eval_reads() {
    let run_dir = temp_dir("train");
    let run = run_dir.to_str().unwrap();
    let output = train_point_reach(run, &["--seed", "1", "--epochs", "2"]);
    assert!(output.status.success(), "{}", stderr(&output));
    assert!(
        output.stdout.is_empty(),
        "--quiet printed {:?}",
        String::from_utf8_lossy(&output.stdout)
    );
    let metrics = std::fs::read_to_string(run_dir.join("metrics.csv")).unwrap();
    let mut lines = metrics.lines();
    let header = lines.next().unwrap();
    for column in [
        "epoch",
        "env_steps",
        "wall_time_s",
        "train_success",
        "test_success",
        "critic_loss",
        "actor_loss",
        "mean_q",
        "env_steps_per_s",
        "collect_time_s",
        "update_time_s",
        "evaluate_time_s",
    ] {
        assert!(
            header.split(',').any(|c| c == column),
            "missing column {column} in {header}"
        );
    }
    // The phases' times are parts of the epoch's wall time (the first epoch's is `wall_time_s`;
    // each is printed to the millisecond, so a tiny env's phase may read 0).
    let names: Vec<&str> = header.split(',').collect();
    let first: Vec<f64> = lines
        .clone()
        .next()
        .unwrap()
        .split(',')
        .map(|value| value.parse().unwrap_or(f64::NAN))
        .collect();
    let value = |name: &str| first[names.iter().position(|n| *n == name).unwrap()];
    let phases = ["collect_time_s", "update_time_s", "evaluate_time_s"].map(value);
    assert!(
        phases.iter().all(|&seconds| seconds >= 0.0)
            && phases.iter().sum::<f64>() <= value("wall_time_s") + 2e-3,
        "phases {phases:?} vs wall time {}",
        value("wall_time_s")
    );
    assert_eq!(lines.count(), 2);
    let event_files: Vec<u64> = std::fs::read_dir(&run_dir)
        .unwrap()
        .map(|entry| entry.unwrap())
        .filter(|entry| {
            entry
                .file_name()
                .to_string_lossy()
                .starts_with("events.out.tfevents.")
        })
        .map(|entry| entry.metadata().unwrap().len())
        .collect();
    // The file-version record plus one per epoch, each well over 100 bytes.
    assert!(
        event_files.len() == 1 && event_files[0] > 200,
        "TensorBoard event files: {event_files:?}"
    );
    let config = std::fs::read_to_string(run_dir.join("config.toml")).unwrap();
    assert!(
        config.contains("epochs = 2") && config.contains("discount = 0.95"),
        "{config}"
    );

    let output = dynagoal(&["eval", run, "--episodes", "5"], None);
    assert!(output.status.success(), "{}", stderr(&output));
    assert!(String::from_utf8_lossy(&output.stdout).contains("success rate"));
    let output = dynagoal(&["eval", run, "--stochastic"], None);
    assert_fails_with(
        &output,
        &["deterministic (DDPG) actor", "drop --stochastic"],
    );
    let output = dynagoal(&["eval", run, "--episodes", "0"], None);
    assert_fails_with(&output, &["--episodes must be at least 1"]);

    // A second run into the same directory must not overwrite the first.
    let output = train_point_reach(run, &["--epochs", "1"]);
    let resume = format!("train --resume {run}");
    assert_fails_with(&output, &["already holds a run", &resume, "--epochs N"]);
    std::fs::remove_dir_all(&run_dir).unwrap();
}

#[test]
fn bad_configs_are_errors_that_name_the_key() {
    let run_dir = temp_dir("bad-config");
    let run = run_dir.to_str().unwrap();
    let cases: [(&str, &str); 4] = [
        ("agent.batch_sise=7", "batch_sise"),
        ("agent.batch_size=0", "agent.batch_size"),
        (
            "agent.random_action_probability=1.5",
            "agent.random_action_probability",
        ),
        ("replay.relabel.strategy=sometimes", "sometimes"),
    ];
    for (assignment, expected) in cases {
        let output = train_point_reach(run, &["--set", assignment]);
        assert!(!output.status.success(), "{assignment} accepted");
        assert!(
            stderr(&output).contains(expected),
            "{assignment}: {}",
            stderr(&output)
        );
    }
    let config_path = run_dir.with_extension("toml");
    std::fs::write(&config_path, "[schedule\nepochs = 3").unwrap();
    let output = dynagoal(
        &[
            "train",
            "--env",
            "PointReach-v0",
            "--config",
            config_path.to_str().unwrap(),
            "--run-dir",
            run,
        ],
        None,
    );
    assert!(
        stderr(&output).contains("not valid TOML"),
        "{}",
        stderr(&output)
    );
    std::fs::remove_file(&config_path).unwrap();
    let _ = std::fs::remove_dir_all(&run_dir);
}

/// `nn.kernel` is checked like any key; `DYNAGOAL_NN_KERNEL` overrides it and is checked too;
/// the kernel that ran is recorded in the resolved config.
#[test]
fn kernel_choice_is_validated_forced_by_the_environment_and_recorded() {
    let run_dir = temp_dir("kernel");
    let run = run_dir.to_str().unwrap();
    let train = |kernel_variable: Option<&str>, overrides: &[&str]| -> Output {
        let mut command = Command::new(env!("CARGO_BIN_EXE_dynagoal"));
        command.args([
            "train",
            "--env",
            "PointReach-v0",
            "--epochs",
            "1",
            "--run-dir",
            run,
        ]);
        command.args(["--quiet", "--no-tensorboard"]);
        for assignment in overrides {
            command.args(["--set", assignment]);
        }
        if let Some(value) = kernel_variable {
            command.env("DYNAGOAL_NN_KERNEL", value);
        }
        command.output().unwrap()
    };
    let output = train(None, &["nn.kernel=fast"]);
    assert!(!output.status.success());
    assert!(
        stderr(&output).contains("nn.kernel") || stderr(&output).contains("fast"),
        "{}",
        stderr(&output)
    );
    let output = train(Some("fast"), &[]);
    assert!(!output.status.success());
    assert!(
        stderr(&output).contains("DYNAGOAL_NN_KERNEL"),
        "{}",
        stderr(&output)
    );

    // The variable wins over --set.
    let output = train(
        Some("f32"),
        &["nn.kernel=amx_bf16", "schedule.cycles_per_epoch=1"],
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let config = std::fs::read_to_string(run_dir.join("config.toml")).unwrap();
    assert!(config.contains("kernel = \"f32\""), "{config}");
    assert!(config.contains("nn_kernel = \"f32\""), "{config}");

    // A resumed run keeps its kernel; a variable asking for another one is named as ignored.
    let resume = |kernel_variable: &str| -> Output {
        Command::new(env!("CARGO_BIN_EXE_dynagoal"))
            .args(["train", "--resume", run, "--epochs", "2", "--quiet"])
            .args(["--no-tensorboard"])
            .env("DYNAGOAL_NN_KERNEL", kernel_variable)
            .output()
            .unwrap()
    };
    let output = resume("amx_bf16");
    assert!(output.status.success(), "{}", stderr(&output));
    assert!(
        stderr(&output).contains("DYNAGOAL_NN_KERNEL=amx_bf16 is ignored")
            && stderr(&output).contains("(f32)"),
        "{}",
        stderr(&output)
    );
    let config = std::fs::read_to_string(run_dir.join("config.toml")).unwrap();
    assert!(config.contains("nn_kernel = \"f32\""), "{config}");
    let output = resume("f32");
    assert!(output.status.success(), "{}", stderr(&output));
    assert!(!stderr(&output).contains("ignored"), "{}", stderr(&output));
    let _ = std::fs::remove_dir_all(&run_dir);
}

/// A run that recorded an AMX kernel (`auto` on an AMX machine) and is resumed where AMX is
/// missing (a Slurm task requeued onto another node, a run copied to a laptop) continues on f32
/// and says so; where AMX runs it keeps its kernel. The recorded kernel is written into
/// config.toml here as an AMX machine would have, since no test can choose the CPU it runs on.
#[test]
fn a_run_recorded_on_amx_resumes_on_f32_where_amx_is_missing() {
    let run_dir = temp_dir("kernel-moved");
    let run = run_dir.to_str().unwrap();
    let train = |args: &[&str]| -> Output {
        Command::new(env!("CARGO_BIN_EXE_dynagoal"))
            .args(["train", "--quiet", "--no-tensorboard"])
            .args(args)
            .output()
            .unwrap()
    };
    let output = train(&["--env", "PointReach-v0", "--epochs", "1", "--run-dir", run]);
    assert!(output.status.success(), "{}", stderr(&output));
    let config_path = run_dir.join("config.toml");
    let config = std::fs::read_to_string(&config_path).unwrap();
    let recorded_on_amx: String = config
        .lines()
        .filter(|line| !line.starts_with("nn_kernel_fallback"))
        .map(|line| {
            if line.starts_with("nn_kernel =") {
                "nn_kernel = \"amx_bf16_f32_first_layer\"\n".to_string()
            } else {
                format!("{line}\n")
            }
        })
        .collect();
    assert!(recorded_on_amx.contains("kernel = \"auto\""), "{config}");
    std::fs::write(&config_path, &recorded_on_amx).unwrap();

    let output = train(&["--resume", run, "--epochs", "2"]);
    assert!(output.status.success(), "{}", stderr(&output));
    let config = std::fs::read_to_string(&config_path).unwrap();
    if dynagoal_learn::nn::amx_available().is_ok() {
        assert!(
            !stderr(&output).contains("cannot run here"),
            "{}",
            stderr(&output)
        );
        assert!(
            config.contains("nn_kernel = \"amx_bf16_f32_first_layer\""),
            "{config}"
        );
    } else {
        assert!(
            stderr(&output).contains("amx_bf16_f32_first_layer kernel, which cannot run here")
                && stderr(&output).contains("continues on f32"),
            "{}",
            stderr(&output)
        );
        assert!(config.contains("nn_kernel = \"f32\""), "{config}");
        assert!(config.contains("nn_kernel_fallback = "), "{config}");
        // Moved once: the next resume finds f32 recorded and says nothing.
        let output = train(&["--resume", run, "--epochs", "3"]);
        assert!(output.status.success(), "{}", stderr(&output));
        assert!(
            !stderr(&output).contains("cannot run here"),
            "{}",
            stderr(&output)
        );
    }
    let metrics = std::fs::read_to_string(run_dir.join("metrics.csv")).unwrap();
    assert!(metrics.lines().count() >= 3, "{metrics}");
    let _ = std::fs::remove_dir_all(&run_dir);
}

#[test]
fn ddf_run_on_fetch_reach_writes_diagnostics_and_goal_snapshots() {
    let run_dir = temp_dir("ddf");
    let run = run_dir.to_str().unwrap();
    let settings = [
        "schedule.cycles_per_epoch=2",
        "schedule.eval_episodes=2",
        "agent.updates_per_cycle=5",
        "ddf.retrain_every=100",
        "ddf.train_steps=20",
        "ddf.batch_size=64",
        "ddf.candidates=64",
        "snapshots.every=1",
        "snapshots.goals=10",
    ];
    let mut args = vec![
        "train",
        "--env",
        "FetchReach-v4",
        "--goals",
        "ddf",
        "--seed",
        "2",
        "--epochs",
        "2",
        "--run-dir",
        run,
        "--quiet",
    ];
    for setting in &settings {
        args.extend(["--set", setting]);
    }
    let output = dynagoal(&args, None);
    assert!(output.status.success(), "{}", stderr(&output));
    let metrics = std::fs::read_to_string(run_dir.join("metrics.csv")).unwrap();
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    for column in [
        "ddf_val_accuracy",
        "ddf_retrains",
        "ddf_proposed_fraction",
        "ddf_proposed_success",
        "ddf_goal_distance",
        "ddf_bin_0",
        "ddf_bin_4",
    ] {
        assert!(header.contains(&column), "missing {column}");
    }
    let last: Vec<&str> = metrics.lines().last().unwrap().split(',').collect();
    let value = |name: &str| {
        last[header.iter().position(|c| *c == name).unwrap()]
            .parse::<f64>()
            .unwrap()
    };
    assert!(value("ddf_retrains") >= 3.0, "{metrics}");
    assert_eq!(
        value("ddf_proposed_fraction"),
        1.0,
        "after the first retrain every training goal is proposed"
    );
    let goals = std::fs::read_to_string(run_dir.join("goals.csv")).unwrap();
    assert!(goals.starts_with("epoch,env_steps,kind,x,y,z\n"));
    assert_eq!(
        goals
            .lines()
            .filter(|line| line.contains("proposed_goal"))
            .count(),
        20,
        "{goals}"
    );
    assert_eq!(
        goals
            .lines()
            .filter(|line| line.contains("initial_gripper"))
            .count(),
        2
    );
    let confusions = std::fs::read_dir(&run_dir).unwrap().filter(|entry| {
        entry
            .as_ref()
            .unwrap()
            .file_name()
            .to_string_lossy()
            .starts_with("ddf_confusion_")
    });
    assert!(confusions.count() >= 3);
    std::fs::remove_dir_all(&run_dir).unwrap();
}

#[test]
fn divergence_and_unwritable_run_dirs_stop_with_a_clear_message() {
    let run_dir = temp_dir("diverge");
    let run = run_dir.to_str().unwrap();
    let output = train_point_reach(run, &["--epochs", "3", "--set", "ddpg.critic_lr=1e30"]);
    assert!(
        !output.status.success(),
        "a 1e30 learning rate should diverge"
    );
    let message = stderr(&output);
    assert!(
        message.contains("epoch")
            && message.contains("NaN or infinite")
            && message.contains("is intact"),
        "{message}"
    );
    std::fs::remove_dir_all(&run_dir).unwrap();

    let output = train_point_reach("/dev/null/run", &[]);
    assert_fails_with(&output, &["cannot create run directory /dev/null/run"]);
}

#[test]
fn a_label_is_recorded_in_the_run_config_and_checked() {
    let run_dir = temp_dir("label");
    let run = run_dir.to_str().unwrap();
    let train = |label: &str| {
        train_point_reach(
            run,
            &[
                "--epochs",
                "1",
                "--set",
                "schedule.cycles_per_epoch=1",
                "--label",
                label,
                "--no-tensorboard",
            ],
        )
    };
    let refused = train("ddf | balanced");
    assert!(!refused.status.success());
    assert!(stderr(&refused).contains("--label"), "{}", stderr(&refused));
    let output = train("ddf_balanced");
    assert!(output.status.success(), "{}", stderr(&output));
    let config = std::fs::read_to_string(run_dir.join("config.toml")).unwrap();
    assert!(config.contains("label = \"ddf_balanced\""), "{config}");
    let report = dynagoal(&["report", run], None);
    assert!(
        String::from_utf8_lossy(&report.stdout).contains("| ddf_balanced | 1 |"),
        "{}",
        String::from_utf8_lossy(&report.stdout)
    );
    std::fs::remove_dir_all(run_dir).unwrap();
}

#[test]
fn the_printed_next_commands_start_with_the_program_as_invoked() {
    let run_dir = temp_dir("program-name");
    let run = run_dir.to_str().unwrap();
    // `./dynagoal` (the front-door script) says how it was called.
    let output = Command::new(env!("CARGO_BIN_EXE_dynagoal"))
        .args([
            "train",
            "--env",
            "PointReach-v0",
            "--epochs",
            "1",
            "--set",
            "schedule.cycles_per_epoch=1",
            "--run-dir",
            run,
            "--no-tensorboard",
        ])
        .env("DYNAGOAL_PROGRAM", "./dynagoal")
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", stderr(&output));
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains(&format!("./dynagoal eval {run} --episodes 200")),
        "{stdout}"
    );
    std::fs::remove_dir_all(&run_dir).unwrap();
}
