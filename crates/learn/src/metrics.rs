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
    path: std::path::PathBuf,
    /// The header of the rows already in the file (a resumed run's), if any.
    existing_header: Option<String>,
    header_started: bool,
}

impl CsvSink {
    pub fn create(path: &Path) -> std::io::Result<Self> {
        Ok(Self {
            file: std::fs::File::create(path)?,
            path: path.to_path_buf(),
            existing_header: None,
            header_started: false,
        })
    }

    /// Continues a resumed run's `metrics.csv`: keeps the header and the rows of epochs before
    /// `next_epoch` (later rows were written after the checkpoint and will be written again).
    pub fn resume(path: &Path, next_epoch: usize) -> std::io::Result<Self> {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        let kept = keep_rows_before_epoch(&text, next_epoch);
        crate::fs::write_atomically(path, kept.as_bytes())?;
        let file = std::fs::OpenOptions::new().append(true).open(path)?;
        Ok(Self {
            file,
            path: path.to_path_buf(),
            existing_header: kept.lines().next().map(str::to_string),
            header_started: false,
        })
    }

    /// Before the first row: writes the header, or, where the kept rows have other columns (a
    /// run started by a version with other columns), rewrites them under the new header,
    /// column by column by name, `NaN` where a column is new, so that every row of the file
    /// matches its header.
    fn start(&mut self, names: &[&str]) -> std::io::Result<()> {
        let header = names.join(",");
        match self.existing_header.take() {
            None => writeln!(self.file, "{header}"),
            Some(existing) if existing == header => Ok(()),
            Some(existing) => {
                let text = std::fs::read_to_string(&self.path)?;
                let old: Vec<&str> = existing.split(',').collect();
                let mut rewritten = format!("{header}\n");
                for line in text.lines().skip(1) {
                    let values: Vec<&str> = line.split(',').collect();
                    let row: Vec<&str> = names
                        .iter()
                        .map(|name| {
                            old.iter()
                                .position(|column| column == name)
                                .and_then(|index| values.get(index).copied())
                                .unwrap_or("NaN")
                        })
                        .collect();
                    rewritten.push_str(&row.join(","));
                    rewritten.push('\n');
                }
                crate::fs::write_atomically(&self.path, rewritten.as_bytes())?;
                self.file = std::fs::OpenOptions::new().append(true).open(&self.path)?;
                Ok(())
            }
        }
    }
}

/// A CSV file of rows whose first column is the epoch, appended as a run goes (`goals.csv`,
/// `coverage.csv`): created with its header at the first write, and for a resumed run cut back
/// to the epochs before the one it resumes at (they are written again).
pub struct EpochRowsFile {
    path: std::path::PathBuf,
    header: &'static str,
    file: Option<std::fs::File>,
}

impl EpochRowsFile {
    pub fn new(path: std::path::PathBuf, header: &'static str) -> Self {
        Self {
            path,
            header,
            file: None,
        }
    }

    /// Continues a resumed run's file, dropping the rows from `next_epoch` on.
    pub fn resume(
        path: std::path::PathBuf,
        header: &'static str,
        next_epoch: usize,
    ) -> std::io::Result<Self> {
        let Ok(text) = std::fs::read_to_string(&path) else {
            return Ok(Self::new(path, header));
        };
        let kept = keep_rows_before_epoch(&text, next_epoch);
        crate::fs::write_atomically(&path, kept.as_bytes())?;
        let file = std::fs::OpenOptions::new().append(true).open(&path)?;
        Ok(Self {
            path,
            header,
            file: Some(file),
        })
    }

    /// The file to append rows to, created with its header if there is none yet.
    pub fn writer(&mut self) -> std::io::Result<&mut std::fs::File> {
        if self.file.is_none() {
            let mut file = std::fs::File::create(&self.path)?;
            writeln!(file, "{}", self.header)?;
            self.file = Some(file);
        }
        Ok(self.file.as_mut().expect("opened above"))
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
        if !self.header_started {
            self.start(&metrics.column_names())?;
            self.header_started = true;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn row(epoch: usize) -> EpochMetrics {
        EpochMetrics {
            epoch,
            env_steps: 100 * (epoch as u64 + 1),
            wall_time_s: 1.0,
            train_success: 0.5,
            test_success: 0.25,
            statistics: vec![("critic_loss".to_string(), 2.0)],
            env_steps_per_s: 100.0,
            sim_warnings: 0,
            phase_times: PhaseTimes {
                collect_s: 0.25,
                update_s: 0.5,
                evaluate_s: 0.125,
            },
            extra: Vec::new(),
        }
    }

    /// A run started by a version with other columns resumes into a file whose every row
    /// matches its header: kept rows are re-laid under the new header by column name, NaN
    /// where a column is new; a column the new version dropped goes.
    #[test]
    fn resuming_a_file_with_other_columns_rewrites_its_rows_under_the_new_header() {
        let path = std::env::temp_dir().join(format!("dynagoal-csv-{}.csv", std::process::id()));
        std::fs::write(
            &path,
            "epoch,env_steps,critic_loss,old_column\n0,100,3,7\n1,200,4,8\n2,300,5,9\n",
        )
        .unwrap();
        let mut sink = CsvSink::resume(&path, 2).unwrap();
        sink.epoch(&row(2)).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).ok();
        let lines: Vec<&str> = text.lines().collect();
        let header: Vec<&str> = lines[0].split(',').collect();
        assert_eq!(header, row(2).column_names());
        assert_eq!(lines.len(), 4, "{text}");
        for line in &lines[1..] {
            assert_eq!(line.split(',').count(), header.len(), "{line}");
        }
        let cell = |line: &str, name: &str| {
            let index = header.iter().position(|column| *column == name).unwrap();
            line.split(',').nth(index).unwrap().to_string()
        };
        assert_eq!(cell(lines[1], "env_steps"), "100");
        assert_eq!(cell(lines[2], "critic_loss"), "4");
        assert_eq!(cell(lines[1], "update_time_s"), "NaN");
        assert_eq!(cell(lines[3], "epoch"), "2");
        assert_eq!(cell(lines[3], "update_time_s"), "0.500");
        assert!(!text.contains("old_column"));
    }

    /// The same columns: the kept rows stay byte for byte.
    #[test]
    fn resuming_a_file_with_the_same_columns_only_appends() {
        let path =
            std::env::temp_dir().join(format!("dynagoal-csv-same-{}.csv", std::process::id()));
        let mut sink = CsvSink::create(&path).unwrap();
        sink.epoch(&row(0)).unwrap();
        sink.epoch(&row(1)).unwrap();
        drop(sink);
        let before = std::fs::read_to_string(&path).unwrap();
        let mut sink = CsvSink::resume(&path, 1).unwrap();
        sink.epoch(&row(1)).unwrap();
        let after = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).ok();
        assert_eq!(after, before);
    }
}
