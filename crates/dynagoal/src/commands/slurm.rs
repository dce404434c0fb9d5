//! `dynagoal sweep --launcher slurm`: one Slurm job array per submission, one array task per
//! cell (task i trains cell i of `manifest.json`), from a generated, readable batch script kept
//! as `OUT/sweep.sbatch`. A shared file system between the nodes is assumed: every task reads
//! and writes its run directory under OUT, and runs the dynagoal executable that submitted it.
//!
//! Preemption and time limits: the script asks Slurm for SIGUSR1 `warning_seconds` before the
//! time limit (`--signal=B:USR1@...`, to the batch shell only), passes it on to `dynagoal train`
//! as SIGTERM (which finishes the cycle, checkpoints and exits 130, as Ctrl-C does) and requeues
//! the task itself, since Slurm does not requeue at a time limit. Preemption, `scontrol requeue`
//! and `scancel` send SIGTERM to every process of the task, so `train` checkpoints the same way
//! and Slurm requeues it (`--requeue`) or not. A requeued task starts the script again, which
//! resumes from the run directory's checkpoint; results equal an uninterrupted run's.
//!
//! Slurm tells the two apart by signal: USR1 only ever comes from `--signal`, so only then does
//! the script requeue; after a SIGTERM it leaves the decision to Slurm.

use super::cells::Cell;
use anyhow::{Context, bail};
use clap::Args;
use dynagoal_learn::checkpoint::{CHECKPOINT_FILE, PREVIOUS_CHECKPOINT_FILE};
use dynagoal_run::SUMMARY_FILE;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::ffi::OsString;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The batch script of the latest submission, kept in the sweep directory.
pub const SCRIPT_FILE: &str = "sweep.sbatch";

/// Where a sweep's cells run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Launcher {
    /// Child processes on this machine, `--jobs` at a time.
    #[default]
    Local,
    /// One Slurm job array, submitted with sbatch.
    Slurm,
}

/// Slurm options as flags; each overrides the same key of `--slurm-config`'s `[slurm]` table.
#[derive(Args, Clone, Debug, Default)]
pub struct SlurmArgs {
    /// A TOML file with a [slurm] table: partition, time, cpus_per_task, memory, account,
    /// sbatch_args (a list), warning_seconds.
    #[arg(long, value_name = "FILE")]
    slurm_config: Option<PathBuf>,
    /// Slurm partition (sbatch --partition).
    #[arg(long)]
    partition: Option<String>,
    /// Time limit per cell in Slurm's format, e.g. 04:00:00 or 2-00:00:00 (sbatch --time).
    #[arg(long)]
    time: Option<String>,
    /// CPUs per cell (sbatch --cpus-per-task); match schedule.rollout_threads.
    #[arg(long)]
    cpus_per_task: Option<u32>,
    /// Memory per cell in Slurm's format, e.g. 8G (sbatch --mem).
    #[arg(long)]
    mem: Option<String>,
    /// Account to charge (sbatch --account).
    #[arg(long)]
    account: Option<String>,
    /// Another sbatch argument, repeatable: --sbatch-arg=--qos=long.
    #[arg(long = "sbatch-arg", value_name = "ARG", allow_hyphen_values = true)]
    sbatch_args: Vec<String>,
}

/// The `[slurm]` table; every field optional.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlurmOptions {
    pub partition: Option<String>,
    pub time: Option<String>,
    pub cpus_per_task: Option<u32>,
    pub memory: Option<String>,
    pub account: Option<String>,
    pub sbatch_args: Vec<String>,
    /// How long before its time limit a task is told to checkpoint and requeue itself; long
    /// enough to finish a cycle and write a checkpoint.
    pub warning_seconds: u32,
}

impl Default for SlurmOptions {
    fn default() -> Self {
        Self {
            partition: None,
            time: None,
            cpus_per_task: None,
            memory: None,
            account: None,
            sbatch_args: Vec::new(),
            warning_seconds: 120,
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SlurmFile {
    #[serde(default)]
    slurm: SlurmOptions,
}

impl SlurmArgs {
    /// The `[slurm]` table of `--slurm-config` (if any) with the flags applied over it.
    pub fn resolve(&self) -> anyhow::Result<SlurmOptions> {
        let mut options = match &self.slurm_config {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("cannot read --slurm-config {}", path.display()))?;
                toml::from_str::<SlurmFile>(&text)
                    .with_context(|| {
                        format!(
                            "{} is not a valid Slurm config (a [slurm] table with partition, time, cpus_per_task, memory, account, sbatch_args, warning_seconds)",
                            path.display()
                        )
                    })?
                    .slurm
            }
            None => SlurmOptions::default(),
        };
        let text_fields = [
            (&mut options.partition, &self.partition),
            (&mut options.time, &self.time),
            (&mut options.memory, &self.mem),
            (&mut options.account, &self.account),
        ];
        for (field, flag) in text_fields {
            if flag.is_some() {
                field.clone_from(flag);
            }
        }
        if self.cpus_per_task.is_some() {
            options.cpus_per_task = self.cpus_per_task;
        }
        options.sbatch_args.extend(self.sbatch_args.iter().cloned());
        if options.cpus_per_task == Some(0) {
            bail!("Slurm cpus_per_task must be at least 1");
        }
        let all_text = [
            &options.partition,
            &options.time,
            &options.memory,
            &options.account,
        ];
        let single_line = |value: &str| !value.contains(['\n', '\r']) && !value.is_empty();
        if !all_text
            .iter()
            .filter_map(|v| v.as_deref())
            .all(single_line)
            || !options.sbatch_args.iter().all(|arg| single_line(arg))
        {
            bail!("Slurm options must be non-empty and on one line (they become #SBATCH lines)");
        }
        Ok(options)
    }
}

/// One line per Slurm option, as `#SBATCH` directives.
fn directives(options: &SlurmOptions) -> Vec<String> {
    let mut lines = Vec::new();
    let named = [
        ("partition", &options.partition),
        ("time", &options.time),
        ("mem", &options.memory),
        ("account", &options.account),
    ];
    for (name, value) in named {
        if let Some(value) = value {
            lines.push(format!("--{name}={value}"));
        }
    }
    if let Some(cpus) = options.cpus_per_task {
        lines.push(format!("--cpus-per-task={cpus}"));
    }
    lines.extend(options.sbatch_args.iter().cloned());
    lines
}

/// `text` as one word for bash.
fn shell_quote(text: &str) -> String {
    if !text.is_empty()
        && text
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c))
    {
        return text.to_string();
    }
    format!("'{}'", text.replace('\'', r"'\''"))
}

fn quote_words(words: &[OsString]) -> String {
    words
        .iter()
        .map(|word| shell_quote(&word.to_string_lossy()))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The sweep's Slurm job name: readable, and unique to the sweep directory's absolute path so
/// that `squeue --name` finds this sweep's tasks only.
pub fn job_name(out: &Path) -> String {
    let text = out.to_string_lossy();
    // FNV-1a: a stable short tag; nothing depends on it but the name.
    let hash = text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |hash, byte| {
        (hash ^ u64::from(byte)).wrapping_mul(0x0000_0100_0000_01b3)
    });
    let base = out
        .file_name()
        .map_or("sweep".into(), |name| name.to_string_lossy().into_owned());
    format!("dynagoal-{base}-{:08x}", hash as u32)
}

/// What the batch script needs to know about the sweep.
pub struct Submission<'a> {
    /// Absolute sweep directory.
    pub out: &'a Path,
    pub cells: &'a [Cell],
    /// Indices into `cells` to submit.
    pub pending: &'a [usize],
    /// The `dynagoal` arguments that start cell i from scratch.
    pub fresh_arguments: &'a dyn Fn(usize) -> Vec<OsString>,
    /// `--epochs` of the sweep, which a resumed cell is extended to.
    pub epochs: Option<usize>,
    /// At most this many tasks at once (`--array=...%N`).
    pub jobs: Option<usize>,
}

/// The batch script: readable, one `case` arm per cell of the whole grid.
pub fn batch_script(
    submission: &Submission<'_>,
    options: &SlurmOptions,
    executable: &Path,
    workdir: &Path,
) -> String {
    let out = submission.out;
    let indices: Vec<String> = submission.pending.iter().map(usize::to_string).collect();
    let throttle = submission
        .jobs
        .map_or(String::new(), |jobs| format!("%{jobs}"));
    let mut script = String::new();
    let mut line = |text: String| {
        script.push_str(&text);
        script.push('\n');
    };
    line("#!/bin/bash".into());
    line(format!(
        "# Generated by `dynagoal sweep --launcher slurm` for {}; rewritten at every",
        out.display()
    ));
    line(
        "# submission. Array task i trains cell i of manifest.json (the list below): it resumes"
            .into(),
    );
    line(
        "# from the run directory's checkpoint when there is one, else starts the cell afresh."
            .into(),
    );
    line(format!("#SBATCH --job-name={}", job_name(out)));
    line(format!("#SBATCH --array={}{throttle}", indices.join(",")));
    line(format!(
        "#SBATCH --output={}",
        out.join("logs").join("slurm-%A_%a.out").display()
    ));
    line("#SBATCH --open-mode=append".into());
    line(format!("#SBATCH --chdir={}", workdir.display()));
    line("#SBATCH --ntasks=1".into());
    line("# Requeued after preemption or node failure; resumes from its checkpoint.".into());
    line("#SBATCH --requeue".into());
    line(
        "# USR1 to this shell before the time limit: checkpoint, then requeue (see below).".into(),
    );
    line(format!(
        "#SBATCH --signal=B:USR1@{}",
        options.warning_seconds
    ));
    for directive in directives(options) {
        line(format!("#SBATCH {directive}"));
    }
    line(String::new());
    line("set -u".into());
    line(format!(
        "dynagoal={}",
        shell_quote(&executable.to_string_lossy())
    ));
    line(format!("out={}", shell_quote(&out.to_string_lossy())));
    line(format!(
        "epochs={}",
        submission.epochs.map_or(String::new(), |e| e.to_string())
    ));
    line(String::new());
    line("case \"$SLURM_ARRAY_TASK_ID\" in".into());
    for (index, cell) in submission.cells.iter().enumerate() {
        line(format!("  {index}) cell={}", shell_quote(&cell.name())));
        line(format!(
            "     fresh=({}) ;;",
            quote_words(&(submission.fresh_arguments)(index))
        ));
    }
    line("  *) echo \"no cell for array task $SLURM_ARRAY_TASK_ID\" >&2; exit 2 ;;".into());
    line("esac".into());
    line(String::new());
    line("run_dir=\"$out/$cell\"".into());
    line("log=\"$out/logs/$cell.log\"".into());
    line(format!(
        "if [ -e \"$run_dir/{SUMMARY_FILE}\" ] && {{ [ -z \"$epochs\" ] || grep -Eq \"\\\"epochs\\\":$epochs[,}}]\" \"$run_dir/{SUMMARY_FILE}\"; }}; then"
    ));
    line("  exit 0  # finished (this task was requeued after its run ended)".into());
    line(format!(
        "elif [ -e \"$run_dir/{CHECKPOINT_FILE}\" ] || [ -e \"$run_dir/{PREVIOUS_CHECKPOINT_FILE}\" ]; then"
    ));
    line(
        "  arguments=(train --quiet --resume \"$run_dir\" ${epochs:+--epochs \"$epochs\"})".into(),
    );
    line("  how=resume".into());
    line("else".into());
    line(
        "  rm -rf \"$run_dir\"  # stopped before its first checkpoint, if at all: start over"
            .into(),
    );
    line("  arguments=(\"${fresh[@]}\")".into());
    line("  how=fresh".into());
    line("fi".into());
    line(String::new());
    line("echo \"== dynagoal sweep: $how on slurm job ${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}, $(hostname -s), $(date -u +%FT%TZ)\" >>\"$log\"".into());
    line("# train runs in the background so that this shell can take the signals.".into());
    line("requeue=0".into());
    line("trap 'requeue=1; kill -TERM \"$child\" 2>/dev/null' USR1".into());
    line("trap 'kill -TERM \"$child\" 2>/dev/null' TERM".into());
    line("\"$dynagoal\" \"${arguments[@]}\" >>\"$log\" 2>&1 &".into());
    line("child=$!".into());
    line("status=".into());
    line("while [ -z \"$status\" ]; do".into());
    line("  wait \"$child\"; code=$?".into());
    line(
        "  kill -0 \"$child\" 2>/dev/null || status=$code  # else a trap interrupted the wait"
            .into(),
    );
    line("done".into());
    line(format!(
        "if [ \"$requeue\" = 1 ] && [ ! -e \"$run_dir/{SUMMARY_FILE}\" ]; then"
    ));
    line(
        "  echo \"== dynagoal sweep: time limit near, checkpointed; requeueing\" >>\"$log\"".into(),
    );
    line("  scontrol requeue \"${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}\"".into());
    line("fi".into());
    line("exit \"$status\"".into());
    script
}

/// Writes the batch script into the sweep directory and submits it; returns the job id.
pub fn submit(submission: &Submission<'_>, options: &SlurmOptions) -> anyhow::Result<String> {
    if submission.pending.is_empty() {
        bail!("nothing to submit");
    }
    let executable = std::env::current_exe().context("cannot find the dynagoal executable")?;
    let workdir = std::env::current_dir().context("cannot read the working directory")?;
    let script = batch_script(submission, options, &executable, &workdir);
    let path = submission.out.join(SCRIPT_FILE);
    dynagoal_learn::fs::write_atomically(&path, script.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))?;
    let output = Command::new("sbatch")
        .arg("--parsable")
        .arg(&path)
        .output()
        .context("cannot run sbatch: is Slurm installed here (or use --launcher local)?")?;
    if !output.status.success() {
        bail!(
            "sbatch refused {}: {}",
            path.display(),
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    let stdout = String::from_utf8_lossy(&output.stdout);
    // `--parsable` prints "jobid" or "jobid;cluster".
    let job_id = stdout
        .trim()
        .split(';')
        .next()
        .unwrap_or_default()
        .to_string();
    Ok(job_id)
}

/// One array task as squeue shows it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct QueuedTask {
    /// `JOBID_INDEX`.
    pub task_id: String,
    pub state: String,
    pub reason: String,
}

impl QueuedTask {
    /// Still queued, running or winding down: its cell must not be submitted again.
    pub fn active(&self) -> bool {
        !matches!(
            self.state.as_str(),
            "COMPLETED"
                | "FAILED"
                | "CANCELLED"
                | "TIMEOUT"
                | "NODE_FAIL"
                | "PREEMPTED"
                | "BOOT_FAIL"
                | "DEADLINE"
                | "OUT_OF_MEMORY"
        )
    }
}

/// The sweep's array tasks by cell index, as squeue reports them; `None` where squeue cannot
/// be run (not a Slurm machine).
pub fn queue(out: &Path) -> Option<BTreeMap<usize, QueuedTask>> {
    let output = Command::new("squeue")
        .args(["--noheader", "--array", "--format=%i|%T|%r"])
        .arg(format!("--name={}", job_name(out)))
        .output()
        .ok()
        .filter(|output| output.status.success())?;
    Some(parse_queue(&String::from_utf8_lossy(&output.stdout)))
}

fn parse_queue(text: &str) -> BTreeMap<usize, QueuedTask> {
    let mut tasks = BTreeMap::new();
    for line in text.lines() {
        let fields: Vec<&str> = line.trim().split('|').collect();
        let [task_id, state, reason] = fields[..] else {
            continue;
        };
        let Some(index) = task_id
            .split_once('_')
            .and_then(|(_, index)| index.parse::<usize>().ok())
        else {
            continue;
        };
        let task = QueuedTask {
            task_id: task_id.to_string(),
            state: state.to_string(),
            reason: reason.to_string(),
        };
        // A requeued task can be listed twice for a moment; the active entry wins.
        if tasks
            .get(&index)
            .is_none_or(|known: &QueuedTask| !known.active())
        {
            tasks.insert(index, task);
        }
    }
    tasks
}

/// The submission summary line.
pub fn describe_submission(job_id: &str, pending: &[usize], out: &Path) -> String {
    let mut text = String::new();
    let _ = write!(
        text,
        "submitted slurm job {job_id}: {} cell(s) (array tasks {}); script {}; follow with: dynagoal sweep status {}",
        pending.len(),
        pending
            .iter()
            .map(usize::to_string)
            .collect::<Vec<_>>()
            .join(","),
        out.join(SCRIPT_FILE).display(),
        out.display()
    );
    text
}

#[cfg(test)]
mod tests {
    use super::*;
    use dynagoal_learn::config::GoalSource;

    #[test]
    fn flags_override_the_slurm_table_and_bad_values_are_refused() {
        let dir = std::env::temp_dir().join(format!("dynagoal-slurm-args-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("slurm.toml");
        std::fs::write(
            &file,
            "[slurm]\npartition = \"gpu\"\ntime = \"01:00:00\"\nsbatch_args = [\"--qos=long\"]\n",
        )
        .unwrap();
        let args = SlurmArgs {
            slurm_config: Some(file.clone()),
            time: Some("02:00:00".into()),
            sbatch_args: vec!["--exclusive".into()],
            ..SlurmArgs::default()
        };
        let options = args.resolve().unwrap();
        assert_eq!(options.partition.as_deref(), Some("gpu"));
        assert_eq!(options.time.as_deref(), Some("02:00:00"));
        assert_eq!(options.sbatch_args, ["--qos=long", "--exclusive"]);
        assert_eq!(options.warning_seconds, 120);

        std::fs::write(&file, "[slurm]\npartitoin = \"gpu\"\n").unwrap();
        let message = format!("{:#}", args.resolve().unwrap_err());
        assert!(message.contains("partitoin"), "{message}");
        let newline = SlurmArgs {
            partition: Some("a\nb".into()),
            ..SlurmArgs::default()
        };
        assert!(newline.resolve().is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_script_submits_only_pending_cells_with_the_options_and_a_quoted_command() {
        let cells = [0, 1, 2].map(|seed| Cell {
            env: "PointReach-v0".into(),
            goals: GoalSource::Env,
            seed,
        });
        let fresh = |index: usize| -> Vec<OsString> {
            vec![
                "train".into(),
                "--set".into(),
                format!("a.b='x y' {index}").into(),
            ]
        };
        let submission = Submission {
            out: Path::new("/shared/sweep"),
            cells: &cells,
            pending: &[0, 2],
            fresh_arguments: &fresh,
            epochs: Some(4),
            jobs: Some(2),
        };
        let options = SlurmOptions {
            partition: Some("short".into()),
            memory: Some("4G".into()),
            ..SlurmOptions::default()
        };
        let script = batch_script(
            &submission,
            &options,
            Path::new("/opt/dynagoal"),
            Path::new("/shared"),
        );
        for expected in [
            "#SBATCH --array=0,2%2",
            "#SBATCH --partition=short",
            "#SBATCH --mem=4G",
            "#SBATCH --requeue",
            "#SBATCH --signal=B:USR1@120",
            "epochs=4",
            "  2) cell=PointReach-v0__env__seed2",
            r#"     fresh=(train --set 'a.b='\''x y'\'' 2') ;;"#,
        ] {
            assert!(
                script.contains(expected),
                "{expected:?} missing from\n{script}"
            );
        }
    }

    #[test]
    fn squeue_lines_map_to_cells_and_an_active_entry_wins() {
        let tasks = parse_queue(
            "12_0|RUNNING|None\n12_3|PENDING|BeginTime\n11_3|COMPLETED|None\nnonsense\n",
        );
        assert_eq!(tasks.len(), 2);
        assert_eq!(tasks[&0].state, "RUNNING");
        assert!(tasks[&3].active() && tasks[&3].task_id == "12_3");
    }
}
