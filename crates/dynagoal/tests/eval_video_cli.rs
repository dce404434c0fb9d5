//! The binary as a user runs it for evaluation and videos: `eval` with its interval and `--json`,
//! `eval --video` and `env render` writing GIFs (decoded here), shell completions. The video
//! tests need libEGL and Mesa (scripts/setup_render.sh installs them).

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn dynagoal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dynagoal"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

fn succeeded(output: &Output) -> String {
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8_lossy(&output.stdout).into_owned()
}

fn failed_with(output: &Output, expected: &str) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success() && stderr.contains(expected),
        "expected an error with {expected:?}, got: {stderr}"
    );
}

fn temp_dir(label: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dynagoal-video-{label}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// (frame count, every frame's (width, height)) of a GIF file.
fn gif_frames(path: &Path) -> (usize, Vec<(u16, u16)>) {
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = options
        .read_info(std::fs::File::open(path).unwrap())
        .unwrap();
    let mut sizes = Vec::new();
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        sizes.push((frame.width, frame.height));
    }
    assert_eq!((decoder.width(), decoder.height()), sizes[0]);
    (sizes.len(), sizes)
}

/// A one-epoch FetchReach run: enough of a policy to evaluate and film.
fn train_fetch_reach(run_dir: &Path) {
    succeeded(&dynagoal(&[
        "train",
        "--env",
        "FetchReach-v4",
        "--seed",
        "3",
        "--epochs",
        "1",
        "--set",
        "schedule.cycles_per_epoch=1",
        "--set",
        "schedule.eval_episodes=1",
        "--set",
        "agent.updates_per_cycle=2",
        "--run-dir",
        run_dir.to_str().unwrap(),
        "--quiet",
        "--no-tensorboard",
    ]));
}

#[test]
fn eval_states_its_interval_prints_json_and_films_the_episodes() {
    let root = temp_dir("eval");
    let run_dir = root.join("reach");
    train_fetch_reach(&run_dir);
    let run = run_dir.to_str().unwrap();

    let text = succeeded(&dynagoal(&["eval", run, "--episodes", "4"]));
    for expected in [
        "success rate",
        "95% CI",
        "Wilson",
        "over 4 episodes",
        "mean return",
        "mean goal distance",
        "at the start and",
    ] {
        assert!(text.contains(expected), "missing {expected:?} in {text}");
    }

    let json = succeeded(&dynagoal(&["eval", run, "--episodes", "4", "--json"]));
    assert_eq!(json.lines().count(), 1, "one JSON object: {json}");
    let report: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(report["env_id"], "FetchReach-v4");
    assert_eq!(report["episodes"], 4);
    let rate = report["success_rate"].as_f64().unwrap();
    let successes = report["successes"].as_u64().unwrap();
    assert_eq!(rate, successes as f64 / 4.0);
    let interval: Vec<f64> = report["success_interval_95"]
        .as_array()
        .unwrap()
        .iter()
        .map(|value| value.as_f64().unwrap())
        .collect();
    assert!(interval[0] <= rate && rate <= interval[1] && interval[1] - interval[0] > 0.3);
    // FetchReach: 50 steps of -1 or 0; the goal is at most ~0.3 m from the gripper's start.
    let mean_return = report["mean_return"].as_f64().unwrap();
    assert!((-50.0..=0.0).contains(&mean_return), "{report}");
    let distance = report["mean_final_goal_distance"].as_f64().unwrap();
    assert!(distance > 0.0 && distance < 1.0, "{report}");
    let initial = report["mean_initial_goal_distance"].as_f64().unwrap();
    assert!(initial > 0.0 && initial < 0.4, "{report}");
    assert_eq!(
        report["terminated_without_success"], 0,
        "FetchReach never terminates"
    );
    // The same seed gives the same episodes; with the video the numbers are the same too.
    let video = root.join("reach.gif");
    let filmed = succeeded(&dynagoal(&[
        "eval",
        run,
        "--episodes",
        "4",
        "--json",
        "--video",
        video.to_str().unwrap(),
        "--width",
        "64",
        "--height",
        "48",
        "--every",
        "10",
    ]));
    assert_eq!(filmed, json);
    // Per 50-step episode: the reset and steps 10, 20, 30, 40, 50.
    let (frames, sizes) = gif_frames(&video);
    assert_eq!(frames, 4 * 6);
    assert!(sizes.iter().all(|&size| size == (64, 48)), "{sizes:?}");

    failed_with(
        &dynagoal(&[
            "eval",
            run,
            "--episodes",
            "1",
            "--video",
            root.join("reach.avi").to_str().unwrap(),
        ]),
        "must end in .gif",
    );
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn env_render_writes_one_frame_per_state() {
    let root = temp_dir("render");
    let actions = root.join("actions.txt");
    std::fs::write(
        &actions,
        "# push right, then down\n1 0 0 0\n0 0 -1 0\n0.5 0.5 0 1\n",
    )
    .unwrap();
    let video = root.join("push.gif");
    let output = succeeded(&dynagoal(&[
        "env",
        "render",
        "--env",
        "FetchPush-v4",
        "--seed",
        "2",
        "--actions",
        actions.to_str().unwrap(),
        "--video",
        video.to_str().unwrap(),
        "--width",
        "80",
        "--height",
        "60",
    ]));
    assert!(output.contains("4 frames"), "{output}");
    let (frames, sizes) = gif_frames(&video);
    assert_eq!(frames, 4, "the reset and three steps");
    assert!(sizes.iter().all(|&size| size == (80, 60)), "{sizes:?}");

    // Random actions for a whole maze episode (700 steps), every 100th step kept.
    let maze = root.join("maze.gif");
    succeeded(&dynagoal(&[
        "env",
        "render",
        "--env",
        "AntMaze_UMaze-v5",
        "--video",
        maze.to_str().unwrap(),
        "--width",
        "32",
        "--height",
        "32",
        "--every",
        "100",
    ]));
    assert_eq!(gif_frames(&maze).0, 8);

    // MP4 goes through ffmpeg; without it, the error says so and names the alternative.
    let without_ffmpeg = Command::new(env!("CARGO_BIN_EXE_dynagoal"))
        .args([
            "env",
            "render",
            "--env",
            "FetchReach-v4",
            "--width",
            "32",
            "--height",
            "32",
        ])
        .arg("--video")
        .arg(root.join("reach.mp4"))
        .env("PATH", "")
        .output()
        .unwrap();
    failed_with(&without_ffmpeg, "an MP4 needs ffmpeg on PATH");
    failed_with(&without_ffmpeg, "or write a .gif");
    failed_with(
        &dynagoal(&[
            "env",
            "render",
            "--env",
            "PointReach-v0",
            "--video",
            video.to_str().unwrap(),
        ]),
        "cannot be rendered",
    );
    failed_with(
        &dynagoal(&[
            "env",
            "render",
            "--env",
            "FetchPush-v4",
            "--video",
            video.to_str().unwrap(),
            "--width",
            "4",
        ]),
        "between 16 and 4096",
    );
    failed_with(
        &dynagoal(&[
            "env",
            "render",
            "--env",
            "FetchPush-v4",
            "--video",
            video.to_str().unwrap(),
            "--fps",
            "100",
        ]),
        "--fps 100",
    );
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn completions_are_printed_for_each_shell() {
    for (shell, marker) in [
        ("bash", "complete -F"),
        ("zsh", "#compdef dynagoal"),
        ("fish", "complete -c dynagoal"),
    ] {
        let script = succeeded(&dynagoal(&["completions", shell]));
        assert!(script.contains(marker), "{shell}: {script:.200}");
        assert!(
            script.contains("rollout") && script.contains("video"),
            "{shell} knows the subcommands and options"
        );
    }
    failed_with(&dynagoal(&["completions", "tcsh"]), "invalid value 'tcsh'");
}

#[test]
fn help_ends_with_worked_examples() {
    for command in [
        &["train", "--help"][..],
        &["eval", "--help"],
        &["env", "render", "--help"],
    ] {
        let help = succeeded(&dynagoal(command));
        let examples = help
            .split("Examples:")
            .nth(1)
            .unwrap_or_else(|| panic!("{command:?}: {help}"));
        assert!(
            examples
                .lines()
                .filter(|line| line.trim_start().starts_with("dynagoal "))
                .count()
                >= 2,
            "{examples}"
        );
    }
}
