//! Smoke tests of the binary as a user runs it: rollout output format, train -> eval, errors.

use std::process::{Command, Output};

fn dynagoal(args: &[&str], stdin: Option<&str>) -> Output {
    use std::io::Write;
    let mut child = Command::new(env!("CARGO_BIN_EXE_dynagoal"))
        .args(args)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(stdin.unwrap_or("").as_bytes())
        .unwrap();
    child.wait_with_output().unwrap()
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// `env rollout`'s stdout: one JSON object per line.
fn json_lines(output: &Output) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(&output.stdout)
        .lines()
        .map(|line| serde_json::from_str(line).unwrap())
        .collect()
}

fn temp_dir(label: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("dynagoal-cli-{label}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn rollout_prints_one_json_line_per_state_in_the_documented_format() {
    let output = dynagoal(
        &[
            "env",
            "rollout",
            "--env",
            "FetchPush-v4",
            "--seed",
            "3",
            "--object-xy",
            "1.3,0.8",
            "--goal",
            "1.4,0.7,0.42",
            "--actions",
            "-",
        ],
        Some("0.5 0 0 0\n# a comment\n\n1,0,-1,0.3\n"),
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let lines = json_lines(&output);
    assert_eq!(lines.len(), 3);
    assert!(lines[0]["reward"].is_null() && lines[0]["is_success"].is_null());
    assert_eq!(lines[0]["observation"].as_array().unwrap().len(), 25);
    assert_eq!(
        lines[0]["observation"][3].as_f64(),
        Some(1.3),
        "object x from --object-xy"
    );
    assert_eq!(
        lines[0]["desired_goal"],
        serde_json::json!([1.4, 0.7, 0.42])
    );
    for line in &lines[1..] {
        assert_eq!(line["reward"].as_f64(), Some(-1.0));
        assert_eq!(line["is_success"], serde_json::json!(false));
        assert_eq!(line["truncated"], serde_json::json!(false));
        assert_eq!(line["achieved_goal"].as_array().unwrap().len(), 3);
    }
}

#[test]
fn rollout_rejects_bad_input_with_a_message_naming_it() {
    let cases: [(&[&str], &str, &str); 4] = [
        (&["--env", "FetchPsh-v4"], "", "FetchPush-v4"),
        (&["--env", "FetchPush-v4"], "0 0 nan 0\n", "not finite"),
        (
            &["--env", "FetchPush-v4"],
            "0 0 0\n",
            "line 1: expected 4 numbers",
        ),
        (
            &["--env", "FetchReach-v4", "--object-xy", "1,1"],
            "",
            "no object",
        ),
    ];
    for (args, stdin, expected) in cases {
        let mut full = vec!["env", "rollout", "--actions", "-"];
        full.extend_from_slice(args);
        let output = dynagoal(&full, Some(stdin));
        assert!(!output.status.success(), "{args:?} succeeded");
        assert!(
            stderr(&output).contains(expected),
            "{args:?}: {}",
            stderr(&output)
        );
    }
}

#[test]
fn train_writes_a_run_directory_that_eval_reads() {
    let run_dir = temp_dir("train");
    let run = run_dir.to_str().unwrap();
    let output = dynagoal(
        &[
            "train",
            "--env",
            "PointReach-v0",
            "--seed",
            "1",
            "--epochs",
            "2",
            "--run-dir",
            run,
            "--quiet",
        ],
        None,
    );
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
    let output = dynagoal(&["eval", run, "--episodes", "0"], None);
    assert!(
        !output.status.success() && stderr(&output).contains("--episodes must be at least 1"),
        "{}",
        stderr(&output)
    );

    // A second run into the same directory must not overwrite the first.
    let output = dynagoal(
        &[
            "train",
            "--env",
            "PointReach-v0",
            "--epochs",
            "1",
            "--run-dir",
            run,
            "--quiet",
        ],
        None,
    );
    let message = stderr(&output);
    assert!(
        !output.status.success()
            && message.contains("already holds a run")
            && message.contains(&format!("train --resume {run}"))
            && message.contains("--epochs N"),
        "{message}"
    );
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
        let output = dynagoal(
            &[
                "train",
                "--env",
                "PointReach-v0",
                "--set",
                assignment,
                "--run-dir",
                run,
                "--quiet",
            ],
            None,
        );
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
fn sweep_runs_every_cell_once_and_resumes_restarts_or_extends_the_rest() {
    let out = temp_dir("sweep");
    let out_text = out.to_str().unwrap();
    let args = [
        "sweep",
        "--envs",
        "PointReach-v0",
        "--goals",
        "env,ddf",
        "--seeds",
        "0-1",
        "--epochs",
        "1",
        "--out",
        out_text,
        "--jobs",
        "2",
        "--env-kwargs",
        r#"{"max_episode_steps": 10}"#,
    ];
    let first = dynagoal(&args, None);
    assert!(first.status.success(), "{}", stderr(&first));
    let stdout = String::from_utf8_lossy(&first.stdout).into_owned();
    assert_eq!(stdout.matches("done ").count(), 4, "{stdout}");
    for cell in [
        "PointReach-v0__env__seed0",
        "PointReach-v0__env__seed1",
        "PointReach-v0__ddf__seed0",
        "PointReach-v0__ddf__seed1",
    ] {
        assert!(
            out.join(cell).join("summary.json").is_file(),
            "{cell} did not finish"
        );
        // Every cell's env was built with the sweep's env kwargs.
        let config: toml::Table =
            toml::from_str(&std::fs::read_to_string(out.join(cell).join("config.toml")).unwrap())
                .unwrap();
        assert_eq!(
            config["derived"]["max_episode_steps"].as_integer(),
            Some(10),
            "{cell}"
        );
    }
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["cells"].as_array().unwrap().len(), 4);

    // One cell interrupted after a checkpoint resumes; one stopped before its first checkpoint
    // starts over; the others are skipped.
    let reference = metrics_without_wall_clock(&out.join("PointReach-v0__ddf__seed1"));
    std::fs::remove_file(out.join("PointReach-v0__ddf__seed1").join("summary.json")).unwrap();
    let restarted = out.join("PointReach-v0__env__seed0");
    std::fs::remove_file(restarted.join("summary.json")).unwrap();
    std::fs::remove_file(restarted.join("checkpoint.safetensors")).unwrap();
    let second = dynagoal(&args, None);
    assert!(second.status.success(), "{}", stderr(&second));
    let stdout = String::from_utf8_lossy(&second.stdout).into_owned();
    assert_eq!(stdout.matches("skip ").count(), 2, "{stdout}");
    assert!(
        stdout.contains("resume   PointReach-v0__ddf__seed1"),
        "{stdout}"
    );
    assert!(
        stdout.contains("restart  PointReach-v0__env__seed0"),
        "{stdout}"
    );
    for cell in ["PointReach-v0__ddf__seed1", "PointReach-v0__env__seed0"] {
        assert!(out.join(cell).join("summary.json").is_file(), "{cell}");
    }
    assert_eq!(
        metrics_without_wall_clock(&out.join("PointReach-v0__ddf__seed1")),
        reference
    );

    // More epochs extend every finished cell.
    let mut longer = args;
    longer[8] = "2";
    let third = dynagoal(&longer, None);
    assert!(third.status.success(), "{}", stderr(&third));
    let stdout = String::from_utf8_lossy(&third.stdout).into_owned();
    assert_eq!(stdout.matches("extend ").count(), 4, "{stdout}");
    assert_eq!(
        metrics_without_wall_clock(&out.join("PointReach-v0__ddf__seed1")).len(),
        2
    );

    // One more seed swept into the same directory: the manifest lists every cell it holds.
    let mut one_more = longer;
    (one_more[4], one_more[6]) = ("env", "2");
    let fourth = dynagoal(&one_more, None);
    assert!(fourth.status.success(), "{}", stderr(&fourth));
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["cells"].as_array().unwrap().len(), 5, "{manifest}");
    assert_eq!(
        manifest["seeds"],
        serde_json::json!([0, 1, 2]),
        "{manifest}"
    );
    assert_eq!(
        manifest["goals"],
        serde_json::json!(["env", "ddf"]),
        "{manifest}"
    );

    // Other settings would leave resumed cells on the old ones: refused.
    let mut other = longer.to_vec();
    other.extend(["--set", "agent.batch_size=64"]);
    let refused = dynagoal(&other, None);
    assert!(
        !refused.status.success() && stderr(&refused).contains("other settings"),
        "{}",
        stderr(&refused)
    );
    std::fs::remove_dir_all(&out).unwrap();
}

/// metrics.csv without the wall-clock columns, which legitimately differ between runs.
fn metrics_without_wall_clock(run_dir: &std::path::Path) -> Vec<String> {
    let text = std::fs::read_to_string(run_dir.join("metrics.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let wall_clock = |name: &str| {
        name == "wall_time_s" || name == "env_steps_per_s" || name.ends_with("_time_s")
    };
    lines
        .map(|line| {
            line.split(',')
                .zip(&header)
                .filter(|(_, name)| !wall_clock(name))
                .map(|(value, _)| value)
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect()
}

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
    let mut child = resume_test_run(&killed).spawn().unwrap();
    wait_for_epochs(&killed, 3, true);
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !killed.join("summary.json").exists(),
        "the run finished before it was killed; the test proves nothing"
    );

    let output = dynagoal(
        &["train", "--resume", killed.to_str().unwrap(), "--quiet"],
        None,
    );
    assert!(output.status.success(), "{}", stderr(&output));
    assert_eq!(
        metrics_without_wall_clock(&killed),
        expected,
        "resumed run differs from the uninterrupted one"
    );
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

        let mut child = resume_test_run_with(&killed, goals).spawn().unwrap();
        wait_for_epochs(&killed, 3, true);
        child.kill().unwrap();
        child.wait().unwrap();
        assert!(
            !killed.join("summary.json").exists(),
            "the {goals} run finished before it was killed; the test proves nothing"
        );
        let output = dynagoal(
            &["train", "--resume", killed.to_str().unwrap(), "--quiet"],
            None,
        );
        assert!(output.status.success(), "{}", stderr(&output));
        assert_eq!(
            metrics_without_wall_clock(&killed),
            expected,
            "resumed {goals} run differs from the uninterrupted one"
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
        let stdout = String::from_utf8(output.stdout).unwrap();
        assert!(stdout.contains("\"episodes\":4"), "{algo}: {stdout}");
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
        dynagoal(
            &[
                "train",
                "--env",
                "PointReach-v0",
                "--seed",
                "2",
                "--epochs",
                epochs,
                "--set",
                threads,
                "--run-dir",
                run_dir.to_str().unwrap(),
                "--quiet",
            ],
            None,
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
    assert!(
        !output.status.success() && stderr(&output).contains("must be at least 2"),
        "{}",
        stderr(&output)
    );
    let output = resume("3", "agent.batch_size=64");
    assert!(
        !output.status.success()
            && stderr(&output).contains("would change the results")
            && stderr(&output).contains("schedule.rollout_threads"),
        "{}",
        stderr(&output)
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
    let output = dynagoal(
        &[
            "train",
            "--env",
            "PointReach-v0",
            "--epochs",
            "2",
            "--run-dir",
            run,
            "--quiet",
        ],
        None,
    );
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
    let message = stderr(&output);
    assert!(
        !output.status.success()
            && message.contains("no usable checkpoint")
            && message.contains("checkpoint.previous.safetensors")
            && message.contains("new --run-dir"),
        "{message}"
    );

    std::fs::write(&checkpoint, &bytes).unwrap();
    let config = std::fs::read_to_string(run_dir.join("config.toml")).unwrap();
    std::fs::write(
        run_dir.join("config.toml"),
        config.replace("seed = 0", "seed = 1"),
    )
    .unwrap();
    let output = dynagoal(&["train", "--resume", run, "--quiet"], None);
    assert!(
        !output.status.success() && stderr(&output).contains("another config"),
        "{}",
        stderr(&output)
    );

    std::fs::remove_file(&checkpoint).unwrap();
    std::fs::remove_file(&previous).unwrap();
    let output = dynagoal(&["train", "--resume", run, "--quiet"], None);
    assert!(
        !output.status.success() && stderr(&output).contains("has no checkpoint"),
        "{}",
        stderr(&output)
    );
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

#[test]
fn divergence_and_unwritable_run_dirs_stop_with_a_clear_message() {
    let run_dir = temp_dir("diverge");
    let run = run_dir.to_str().unwrap();
    let output = dynagoal(
        &[
            "train",
            "--env",
            "PointReach-v0",
            "--epochs",
            "3",
            "--run-dir",
            run,
            "--quiet",
            "--set",
            "ddpg.critic_lr=1e30",
        ],
        None,
    );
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

    let output = dynagoal(
        &[
            "train",
            "--env",
            "PointReach-v0",
            "--run-dir",
            "/dev/null/run",
            "--quiet",
        ],
        None,
    );
    assert!(!output.status.success());
    assert!(
        stderr(&output).contains("cannot create run directory /dev/null/run"),
        "{}",
        stderr(&output)
    );
}

#[test]
fn maze_rollout_takes_a_start_and_a_two_value_goal() {
    let output = dynagoal(
        &[
            "env",
            "rollout",
            "--env",
            "AntMaze_UMaze-v5",
            "--seed",
            "1",
            "--start",
            "0,0",
            "--goal",
            "4,4",
            "--actions",
            "-",
        ],
        Some("0.5 0.5 0.5 0.5 0.5 0.5 0.5 0.5\n"),
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let lines = json_lines(&output);
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0]["achieved_goal"], serde_json::json!([0.0, 0.0]));
    assert_eq!(lines[0]["desired_goal"], serde_json::json!([4.0, 4.0]));
    assert_eq!(lines[1]["observation"].as_array().unwrap().len(), 105);
    assert_eq!(
        lines[1]["reward"].as_f64(),
        Some(0.0),
        "sparse maze reward is 0 away from the goal"
    );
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

#[test]
fn negative_numbers_after_a_space_are_values_not_options() {
    // Mazes are centred on the origin: half of every coordinate is negative.
    let rollout = |args: &[&str]| {
        let mut full = vec!["env", "rollout", "--seed", "1", "--actions", "-"];
        full.extend_from_slice(args);
        let output = dynagoal(&full, Some(""));
        assert!(output.status.success(), "{args:?}: {}", stderr(&output));
        let text = String::from_utf8(output.stdout).unwrap();
        let first: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
        first
    };
    let maze = rollout(&[
        "--env",
        "AntMaze_UMaze-v5",
        "--start",
        "-3,1",
        "--goal",
        "-0.5,2",
    ]);
    assert_eq!(maze["achieved_goal"], serde_json::json!([-3.0, 1.0]));
    assert_eq!(maze["desired_goal"], serde_json::json!([-0.5, 2.0]));
    let fetch = rollout(&[
        "--env",
        "FetchPush-v4",
        "--object-xy",
        "-1.25,0.75",
        "--goal",
        "-1.3,0.7,0.42",
    ]);
    assert_eq!(fetch["observation"][3].as_f64(), Some(-1.25));
    assert_eq!(fetch["desired_goal"], serde_json::json!([-1.3, 0.7, 0.42]));

    // A negative number reaches the parser of its option, which names the problem.
    let cases: [(&[&str], &str); 5] = [
        (
            &[
                "train",
                "--env",
                "PointReach-v0",
                "--set",
                "agent.gaussian_noise=-1",
            ],
            "agent.gaussian_noise",
        ),
        (
            &["train", "--env", "PointReach-v0", "--epochs", "-2"],
            "invalid value '-2' for '--epochs",
        ),
        (
            &["train", "--env", "PointReach-v0", "--seed", "-1"],
            "invalid value '-1' for '--seed",
        ),
        (
            &["bench", "env", "--env", "PointReach-v0", "--steps", "-5"],
            "invalid value '-5' for '--steps",
        ),
        (
            &[
                "env",
                "rollout",
                "--env",
                "AntMaze_UMaze-v5",
                "--actions",
                "-",
                "--goal",
                "-1",
            ],
            "--goal: expected 2 numbers",
        ),
    ];
    for (args, expected) in cases {
        let output = dynagoal(args, Some(""));
        assert!(!output.status.success(), "{args:?} succeeded");
        let message = stderr(&output);
        assert!(message.contains(expected), "{args:?}: {message}");
        assert!(
            !message.contains("unexpected argument"),
            "{args:?}: {message}"
        );
    }
}

#[test]
fn env_kwargs_build_the_env_and_are_saved_for_resume_and_eval() {
    let run_dir = temp_dir("env-kwargs");
    let run = run_dir.to_str().unwrap();
    let small = [
        "--set",
        "schedule.cycles_per_epoch=2",
        "--set",
        "agent.updates_per_cycle=2",
        "--set",
        "agent.batch_size=16",
        "--set",
        "schedule.eval_episodes=2",
        "--set",
        "schedule.checkpoint_every=1",
    ];
    let mut args = vec![
        "train",
        "--env",
        "PointMaze_UMaze-v3",
        "--preset",
        "pointmaze_umaze_fixed",
        "--env-kwargs",
        r#"{"max_episode_steps": 20}"#,
        "--epochs",
        "1",
        "--run-dir",
        run,
        "--quiet",
        "--no-tensorboard",
    ];
    args.extend_from_slice(&small);
    let output = dynagoal(&args, None);
    assert!(output.status.success(), "{}", stderr(&output));
    // The resolved config keeps the preset's map and the command line's episode length.
    let text = std::fs::read_to_string(run_dir.join("config.toml")).unwrap();
    let config: toml::Table = toml::from_str(&text).unwrap();
    let env = &config["config"]["env"];
    assert_eq!(env["max_episode_steps"].as_integer(), Some(20), "{text}");
    assert_eq!(env["maze_map"][1][1].as_str(), Some("r"), "{text}");
    assert_eq!(env["maze_map"][3][1].as_str(), Some("g"), "{text}");
    assert_eq!(
        config["derived"]["max_episode_steps"].as_integer(),
        Some(20)
    );
    let metrics = std::fs::read_to_string(run_dir.join("metrics.csv")).unwrap();
    assert!(
        metrics.lines().nth(1).unwrap().starts_with("0,40,"),
        "2 cycles x 1 episode x 20 steps: {metrics}"
    );
    // Resume and eval rebuild the same env from config.toml.
    let output = dynagoal(
        &[
            "train",
            "--resume",
            run,
            "--epochs",
            "2",
            "--quiet",
            "--no-tensorboard",
        ],
        None,
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let metrics = std::fs::read_to_string(run_dir.join("metrics.csv")).unwrap();
    assert!(
        metrics.lines().nth(2).unwrap().starts_with("1,80,"),
        "{metrics}"
    );
    for extra in [
        None,
        Some(r#"{"maze_map": [[1,1,1,1],[1,"r","g",1],[1,1,1,1]]}"#),
    ] {
        let mut args = vec!["eval", run, "--episodes", "2"];
        if let Some(json) = extra {
            args.extend_from_slice(&["--env-kwargs", json]);
        }
        let output = dynagoal(&args, None);
        assert!(output.status.success(), "{extra:?}: {}", stderr(&output));
        assert!(String::from_utf8_lossy(&output.stdout).contains("success rate"));
    }
    let output = dynagoal(
        &["train", "--resume", run, "--env-kwargs", "{}", "--quiet"],
        None,
    );
    assert!(!output.status.success(), "--env-kwargs with --resume");
    let _ = std::fs::remove_dir_all(&run_dir);

    // Bad kwargs name the key and the rule, before any run directory is made.
    let cases = [
        (
            "FetchReach-v4",
            r#"{"maze_map": [[1, 0, 1]]}"#,
            "maze_map does not apply",
        ),
        (
            "PointMaze_UMaze-v3",
            r#"{"maze_mpa": []}"#,
            "unknown field `maze_mpa`",
        ),
        (
            "AntMaze_UMaze-v5",
            r#"{"maze_map": [[1, 1, 1], [1, "r", 1], [1, 1]]}"#,
            "maze_map row 2 has 2 cells but row 0 has 3",
        ),
        (
            "PointMaze_UMaze-v3",
            r#"{"reward_type": "shaped"}"#,
            "unknown variant `shaped`",
        ),
    ];
    for (env, json, expected) in cases {
        let bad_dir = temp_dir("env-kwargs-bad");
        let output = dynagoal(
            &[
                "train",
                "--env",
                env,
                "--env-kwargs",
                json,
                "--run-dir",
                bad_dir.to_str().unwrap(),
                "--quiet",
            ],
            None,
        );
        assert!(!output.status.success(), "{json} accepted");
        assert!(
            stderr(&output).contains(expected),
            "{json}: {}",
            stderr(&output)
        );
        assert!(!bad_dir.exists(), "{json}: a run directory was made");
    }

    // Rollouts take them too: a 2-step time limit truncates the second step.
    let output = dynagoal(
        &[
            "env",
            "rollout",
            "--env",
            "PointMaze_UMaze-v3",
            "--env-kwargs",
            r#"{"max_episode_steps": 2, "reward_type": "dense"}"#,
            "--actions",
            "-",
        ],
        Some("1 0\n1 0\n"),
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let lines = json_lines(&output);
    assert_eq!(lines[1]["truncated"], serde_json::json!(false));
    assert_eq!(lines[2]["truncated"], serde_json::json!(true));
    assert!(lines[2]["reward"].as_f64().unwrap() > 0.0, "dense reward");
}

#[test]
fn a_label_is_recorded_in_the_run_config_and_checked() {
    let run_dir = temp_dir("label");
    let run = run_dir.to_str().unwrap();
    let train = |label: &str| {
        dynagoal(
            &[
                "train",
                "--env",
                "PointReach-v0",
                "--epochs",
                "1",
                "--set",
                "schedule.cycles_per_epoch=1",
                "--label",
                label,
                "--run-dir",
                run,
                "--quiet",
                "--no-tensorboard",
            ],
            None,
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
