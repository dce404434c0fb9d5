//! What every CLI test file uses: the binary run as a user runs it, its stderr and JSON lines,
//! a fresh temporary directory, metrics without the wall-clock columns.
// Each test file compiles this module on its own and uses only part of it.
#![allow(dead_code)]

use std::process::{Command, Output};

pub fn dynagoal(args: &[&str], stdin: Option<&str>) -> Output {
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

pub fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// The command failed, and its stderr names every one of `fragments` (the problem and the fix
/// a user is told); the panic names the first fragment missing.
pub fn assert_fails_with(output: &Output, fragments: &[&str]) {
    let message = stderr(output);
    assert!(!output.status.success(), "succeeded; stderr: {message}");
    for fragment in fragments {
        assert!(message.contains(fragment), "no {fragment:?} in: {message}");
    }
}

/// `env rollout`'s stdout: one JSON object per line.
pub fn json_lines(output: &Output) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(&output.stdout)
        .lines()
        .map(|line| serde_json::from_str(line).unwrap())
        .collect()
}

pub fn temp_dir(label: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("dynagoal-cli-{label}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// metrics.csv without the wall-clock columns, which legitimately differ between runs.
pub fn metrics_without_wall_clock(run_dir: &std::path::Path) -> Vec<String> {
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

/// `dynagoal train --env PointReach-v0 --run-dir RUN_DIR --quiet` with `args` after it: the tiny
/// env most CLI tests train on.
pub fn train_point_reach(run_dir: &str, args: &[&str]) -> Output {
    let mut all = vec![
        "train",
        "--env",
        "PointReach-v0",
        "--run-dir",
        run_dir,
        "--quiet",
    ];
    all.extend_from_slice(args);
    dynagoal(&all, None)
}
