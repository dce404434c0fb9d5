//! `dynagoal sweep --launcher slurm` against a real Slurm: a single-node cluster on localhost
//! (scripts/slurm_local.sh). A 4-cell sweep goes through sbatch; one cell is requeued in the
//! middle of its run (`scontrol requeue`), checkpoints on the SIGTERM, resumes when it runs
//! again, and ends with the metrics.csv of an uninterrupted run. Where Slurm cannot be started
//! (not root, no package) the test says why and passes; with CI=true it fails instead.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const EPOCHS: &str = "40";
const REQUEUED_CELL: usize = 1;

fn dynagoal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dynagoal"))
        .args(args)
        .output()
        .unwrap()
}

fn text(output: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    )
}

fn slurm_script(action: &str) -> Output {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/slurm_local.sh");
    Command::new("bash")
        .arg(script)
        .arg(action)
        .output()
        .unwrap()
}

/// Starts (or reuses) the local Slurm; `None` when it cannot run here. Returns whether this
/// test started it (and so must stop it).
fn local_slurm() -> Option<bool> {
    let output = slurm_script("start");
    match output.status.code() {
        Some(0) => Some(text(&output).trim_end().ends_with("started")),
        Some(2) => {
            let reason = text(&output);
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "CI must run the Slurm test, but: {reason}"
            );
            println!("skipped: {reason}");
            None
        }
        _ => panic!("scripts/slurm_local.sh start failed: {}", text(&output)),
    }
}

/// metrics.csv without the wall-clock columns.
fn metrics_without_wall_clock(run_dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(run_dir.join("metrics.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|line| {
            line.split(',')
                .zip(&header)
                .filter(|(_, name)| {
                    !matches!(**name, "wall_time_s" | "env_steps_per_s")
                        && !name.ends_with("_time_s")
                })
                .map(|(value, _)| value)
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect()
}

fn rows(run_dir: &Path) -> usize {
    std::fs::read_to_string(run_dir.join("metrics.csv"))
        .map_or(0, |text| text.lines().count().saturating_sub(1))
}

fn wait_for(what: &str, limit: Duration, mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + limit;
    while !done() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The array task of `cell` as squeue shows it: (`JOBID_INDEX`, state).
fn queued_task(job_id: &str, cell: usize) -> Option<(String, String)> {
    let output = Command::new("squeue")
        .args(["--noheader", "--array", "--format=%i|%T", "--jobs", job_id])
        .output()
        .ok()?;
    String::from_utf8_lossy(&output.stdout)
        .lines()
        .filter_map(|line| line.trim().split_once('|'))
        .find(|(task, _)| *task == format!("{job_id}_{cell}"))
        .map(|(task, state)| (task.to_string(), state.to_string()))
}

fn sweep_args(out: &Path) -> Vec<String> {
    [
        "sweep",
        "--launcher",
        "slurm",
        "--envs",
        "PointReach-v0",
        "--seeds",
        "0-3",
        "--epochs",
        EPOCHS,
        "--cpus-per-task",
        "1",
        "--time",
        "00:10:00",
        "--out",
    ]
    .iter()
    .map(|word| word.to_string())
    .chain([out.display().to_string()])
    .collect()
}

#[test]
fn a_slurm_sweep_survives_a_requeue_and_matches_an_uninterrupted_run() {
    let Some(started_here) = local_slurm() else {
        return;
    };
    let out: PathBuf =
        std::env::temp_dir().join(format!("dynagoal-slurm-sweep-{}", std::process::id()));
    let reference = out.with_extension("reference");
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&reference);

    let args = sweep_args(&out);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let output = dynagoal(&args);
    assert!(output.status.success(), "{}", text(&output));
    let submitted = text(&output);
    let job_id = submitted
        .split("submitted slurm job ")
        .nth(1)
        .and_then(|rest| rest.split(':').next())
        .unwrap_or_else(|| panic!("no job id in {submitted}"))
        .to_string();
    assert!(out.join("sweep.sbatch").is_file());

    // The uninterrupted reference, trained meanwhile as a plain process.
    let mut reference_run = Command::new(env!("CARGO_BIN_EXE_dynagoal"))
        .args([
            "train",
            "--env",
            "PointReach-v0",
            "--seed",
            "1",
            "--epochs",
            EPOCHS,
        ])
        .args(["--quiet", "--run-dir"])
        .arg(&reference)
        .spawn()
        .unwrap();

    // Requeue the cell in the middle of its run.
    let cell_dir = out.join(format!("PointReach-v0__env__seed{REQUEUED_CELL}"));
    wait_for(
        "the cell to run a few epochs",
        Duration::from_secs(120),
        || rows(&cell_dir) >= 4,
    );
    let (task, state) = queued_task(&job_id, REQUEUED_CELL).expect("the cell's task is queued");
    assert_eq!(state, "RUNNING");
    assert!(
        !cell_dir.join("summary.json").exists(),
        "the cell finished before the requeue; make it longer"
    );
    let requeue = Command::new("scontrol")
        .args(["requeue", &task])
        .output()
        .unwrap();
    assert!(requeue.status.success(), "{}", text(&requeue));
    // Slurm holds a requeued task back for a while; let it run as soon as a CPU is free.
    wait_for(
        "the requeued task to be pending",
        Duration::from_secs(60),
        || queued_task(&job_id, REQUEUED_CELL).is_some_and(|(_, state)| state == "PENDING"),
    );
    let release = Command::new("scontrol")
        .args(["update", &format!("JobId={task}"), "StartTime=now"])
        .output()
        .unwrap();
    assert!(release.status.success(), "{}", text(&release));

    let finished = |dir: &Path| dir.join("summary.json").is_file();
    let cells: Vec<PathBuf> = (0..4)
        .map(|seed| out.join(format!("PointReach-v0__env__seed{seed}")))
        .collect();
    wait_for("every cell to finish", Duration::from_secs(300), || {
        cells.iter().all(|cell| finished(cell))
    });
    assert!(reference_run.wait().unwrap().success());

    let log = std::fs::read_to_string(
        out.join("logs")
            .join(format!("PointReach-v0__env__seed{REQUEUED_CELL}.log")),
    )
    .unwrap();
    assert!(
        log.contains("interrupted at epoch") && log.contains("== dynagoal sweep: resume"),
        "the requeued cell did not checkpoint and resume:\n{log}"
    );
    assert_eq!(
        metrics_without_wall_clock(&cell_dir),
        metrics_without_wall_clock(&reference),
        "the requeued cell differs from the uninterrupted run"
    );
    for cell in &cells {
        assert_eq!(rows(cell), 40, "{}", cell.display());
    }

    let status = dynagoal(&["sweep", "status", out.to_str().unwrap()]);
    assert!(
        status.status.success() && text(&status).contains("4 cells: 4 finished"),
        "{}",
        text(&status)
    );
    // The same sweep again submits nothing.
    let again = dynagoal(&args);
    assert!(
        again.status.success() && text(&again).contains("nothing to submit"),
        "{}",
        text(&again)
    );

    std::fs::remove_dir_all(&out).unwrap();
    std::fs::remove_dir_all(&reference).unwrap();
    if started_here {
        let stopped = slurm_script("stop");
        assert!(stopped.status.success(), "{}", text(&stopped));
    }
}
