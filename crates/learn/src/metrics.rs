//! Per-epoch metrics and where they go. [`MetricSink`] is the seam (CSV here; the binary adds a
//! progress bar); the training loop fills one [`EpochMetrics`] per epoch.
//!
//! Columns: the loop's own ([`EpochMetrics::LEADING_COLUMNS`]), the agent's named statistics
//! (DDPG: `critic_loss`, `actor_loss`, `mean_q`), the loop's rates and counts
//! ([`EpochMetrics::TRAILING_COLUMNS`]), then the goal diagnostics and the proposer's columns.
//! Readers find columns by name, so no sink or reader knows an algorithm.

use std::io::Write;
use std::path::Path;

/// One row of `metrics.csv`. Counters and times are cumulative; rates are over the epoch.
#[derive(Clone, Debug, PartialEq)]
pub struct EpochMetrics {
    pub epoch: usize,
    pub env_steps: u64,
    pub wall_time_s: f64,
    /// Success (is_success at the last step) of this epoch's training episodes, on their goals.
    pub train_success: f64,
    /// Success of the deterministic policy on the env's own goals.
    pub test_success: f64,
    /// The agent's statistics, averaged over the epoch's updates, in the agent's order.
    pub statistics: Vec<(String, f64)>,
    pub env_steps_per_s: f64,
    /// MuJoCo warnings (instability, full arena) seen this epoch.
    pub sim_warnings: u64,
    /// Where the epoch's wall time went.
    pub phase_times: PhaseTimes,
    /// Curriculum columns (`ddf_*`), in a fixed order per run.
    pub extra: Vec<(String, f64)>,
}

impl EpochMetrics {
    pub const LEADING_COLUMNS: [&'static str; 5] = [
        "epoch",
        "env_steps",
        "wall_time_s",
        "train_success",
        "test_success",
    ];
    pub const TRAILING_COLUMNS: [&'static str; 5] = [
        "env_steps_per_s",
        "sim_warnings",
        "collect_time_s",
        "update_time_s",
        "evaluate_time_s",
    ];

    /// The header of this row's table.
    pub fn column_names(&self) -> Vec<&str> {
        let mut names: Vec<&str> = Self::LEADING_COLUMNS.to_vec();
        names.extend(self.statistics.iter().map(|(name, _)| name.as_str()));
        names.extend(Self::TRAILING_COLUMNS);
        names.extend(self.extra.iter().map(|(name, _)| name.as_str()));
        names
    }

    /// The statistic called `name`, if the agent reports one.
    pub fn statistic(&self, name: &str) -> Option<f64> {
        self.statistics
            .iter()
            .find(|(candidate, _)| candidate == name)
            .map(|(_, value)| *value)
    }

    fn values(&self) -> Vec<String> {
        let mut values = vec![
            self.epoch.to_string(),
            self.env_steps.to_string(),
            format!("{:.3}", self.wall_time_s),
            self.train_success.to_string(),
            self.test_success.to_string(),
        ];
        values.extend(self.statistics.iter().map(|(_, value)| value.to_string()));
        values.push(format!("{:.1}", self.env_steps_per_s));
        values.push(self.sim_warnings.to_string());
        let PhaseTimes {
            collect_s,
            update_s,
            evaluate_s,
        } = self.phase_times;
        values.extend([collect_s, update_s, evaluate_s].map(|seconds| format!("{seconds:.3}")));
        values.extend(self.extra.iter().map(|(_, value)| value.to_string()));
        values
    }
}

/// Seconds of an epoch's wall time the loop spent collecting training episodes, updating the
/// agent (with the overlapped schedule: the updates and the next cycle's collection beside
/// them), and evaluating; the rest is storing, the proposer's refit, snapshots and saving. Like
/// the wall time, not restored on resume: a resumed epoch counts from the restart.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PhaseTimes {
    pub collect_s: f64,
    pub update_s: f64,
    pub evaluate_s: f64,
}

pub trait MetricSink {
    fn epoch(&mut self, metrics: &EpochMetrics) -> std::io::Result<()>;

    /// Progress inside an epoch; most sinks ignore it.
    fn cycle(&mut self, _epoch: usize, _cycle: usize) {}
}

/// Appends rows to `metrics.csv`, flushing each so a crash loses at most the current epoch.
pub struct CsvSink {
    file: std::fs::File,
    header_written: bool,
}

impl CsvSink {
    pub fn create(path: &Path) -> std::io::Result<Self> {
        Ok(Self {
            file: std::fs::File::create(path)?,
            header_written: false,
        })
    }

    /// Continues a resumed run's `metrics.csv`: keeps the header and the rows of epochs before
    /// `next_epoch` (later rows were written after the checkpoint and will be written again).
    pub fn resume(path: &Path, next_epoch: usize) -> std::io::Result<Self> {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        let kept = keep_rows_before_epoch(&text, next_epoch);
        crate::policy::write_atomically(path, kept.as_bytes())?;
        let file = std::fs::OpenOptions::new().append(true).open(path)?;
        Ok(Self {
            file,
            header_written: !kept.is_empty(),
        })
    }
}

/// The header and the rows whose first column (the epoch) is below `next_epoch`.
pub fn keep_rows_before_epoch(text: &str, next_epoch: usize) -> String {
    let mut kept = String::new();
    for (index, line) in text.lines().enumerate() {
        let epoch = line
            .split(',')
            .next()
            .and_then(|field| field.parse::<usize>().ok());
        if index == 0 || epoch.is_some_and(|epoch| epoch < next_epoch) {
            kept.push_str(line);
            kept.push('\n');
        }
    }
    kept
}

impl MetricSink for CsvSink {
    fn epoch(&mut self, metrics: &EpochMetrics) -> std::io::Result<()> {
        if !self.header_written {
            writeln!(self.file, "{}", metrics.column_names().join(","))?;
            self.header_written = true;
        }
        writeln!(self.file, "{}", metrics.values().join(","))?;
        self.file.flush()
    }
}

/// Fans one row out to several sinks.
impl MetricSink for Vec<Box<dyn MetricSink + '_>> {
    fn epoch(&mut self, metrics: &EpochMetrics) -> std::io::Result<()> {
        self.iter_mut().try_for_each(|sink| sink.epoch(metrics))
    }
    fn cycle(&mut self, epoch: usize, cycle: usize) {
        self.iter_mut().for_each(|sink| sink.cycle(epoch, cycle));
    }
}
