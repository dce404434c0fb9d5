//! `env rollout` as a user runs it: its output format, bad input, maze starts and goals,
//! negative numbers as values, env kwargs (saved for resume and eval).

mod common;

use common::{dynagoal, json_lines, stderr, temp_dir};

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
