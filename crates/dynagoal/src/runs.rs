//! Reading run directories (written by `dynagoal train`) for `dynagoal plot` and `dynagoal report`.
//!
//! A run directory holds `config.toml` (the resolved config; only `env_id`, `goals` and `seed`
//! are read here) and `metrics.csv` (one row per epoch). Columns are always found by header name,
//! never by position, so new columns (`ddf_*`) never break a reader. Every error names the file.

use anyhow::{Context, bail};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub const CONFIG_FILE: &str = "config.toml";
pub const METRICS_FILE: &str = "metrics.csv";
pub const GOALS_FILE: &str = "goals.csv";

/// How many directory levels below an argument are searched for run directories.
pub const MAX_SEARCH_DEPTH: usize = 3;

/// One run directory, read.
#[derive(Clone, Debug)]
pub struct RunInfo {
    pub dir: PathBuf,
    pub env_id: String,
    /// The method: the run's `label` where it has one (a DDF variant, say), else its goal
    /// source (`env`, `ddf`, ...) as written in `config.toml`, with `+sac` / `+tqc` for those
    /// backbones. Kept as text: plots and reports
    /// only label and group by it, and must read runs of methods this build lacks.
    pub goals: String,
    pub seed: u64,
    /// Evaluation episodes per epoch (`schedule.eval_episodes`), when the config says.
    pub eval_episodes: Option<u64>,
    pub metrics: Metrics,
}

/// The top-level keys of `config.toml` that plots and reports need; other keys are ignored.
#[derive(Clone, Debug, Deserialize)]
pub struct RunConfig {
    pub env_id: String,
    pub goals: String,
    pub seed: u64,
    #[serde(default)]
    pub label: Option<String>,
    #[serde(default)]
    pub config: Option<RunTrainConfig>,
}

/// The parts of `config.toml`'s `[config]` table that reports and plots read.
#[derive(Clone, Debug, Deserialize)]
pub struct RunTrainConfig {
    pub schedule: Option<RunSchedule>,
    /// The env kwargs (for drawing a custom maze's walls).
    #[serde(default)]
    pub env: dynagoal_core::EnvKwargs,
    /// The backbone (runs from before SAC have none: DDPG).
    pub agent: Option<RunAgent>,
}

#[derive(Clone, Debug, Deserialize)]
pub struct RunAgent {
    pub algo: Option<String>,
}

#[derive(Clone, Debug, Deserialize)]
pub struct RunSchedule {
    pub eval_episodes: Option<u64>,
}

impl RunConfig {
    pub fn read(dir: &Path) -> anyhow::Result<Self> {
        let path = dir.join(CONFIG_FILE);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        toml::from_str(&text).with_context(|| format!("{}: not a run config", path.display()))
    }

    /// The run's method as reports and plots name it: its label, else its goal source with a
    /// non-DDPG backbone appended (as `ResolvedConfig::method` names it, from the text alone).
    pub fn method(&self) -> String {
        let algo = self
            .config
            .as_ref()
            .and_then(|config| config.agent.as_ref())
            .and_then(|agent| agent.algo.as_deref())
            .filter(|algo| *algo != "ddpg");
        match (&self.label, algo) {
            (Some(label), _) => label.clone(),
            (None, None) => self.goals.clone(),
            (None, Some(algo)) => format!("{}+{algo}", self.goals),
        }
    }
}

impl RunInfo {
    pub fn read(dir: &Path) -> anyhow::Result<Self> {
        let config = RunConfig::read(dir)?;
        let metrics = Metrics::read(&dir.join(METRICS_FILE))?;
        let goals = config.method();
        Ok(Self {
            dir: dir.to_path_buf(),
            env_id: config.env_id,
            goals,
            seed: config.seed,
            eval_episodes: config
                .config
                .and_then(|config| config.schedule)
                .and_then(|schedule| schedule.eval_episodes),
            metrics,
        })
    }

    /// A column of this run's metrics; the error names the file.
    pub fn column(&self, name: &str) -> anyhow::Result<&[f64]> {
        self.metrics
            .column(name)
            .with_context(|| format!("{}", self.dir.join(METRICS_FILE).display()))
    }
}

/// A numeric table (`metrics.csv`): named columns of equal length, one row per epoch.
#[derive(Clone, Debug, PartialEq)]
pub struct Metrics {
    names: Vec<String>,
    /// Column-major: `columns[i]` holds the values of `names[i]`, one per row.
    columns: Vec<Vec<f64>>,
}

impl Metrics {
    /// Reads a metrics file. An empty file (a run whose first epoch has not ended) has no rows.
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("{}: malformed metrics", path.display()))
    }

    pub fn parse(text: &str) -> anyhow::Result<Self> {
        let Some(table) = CsvTable::parse(text)? else {
            return Ok(Self {
                names: Vec::new(),
                columns: Vec::new(),
            });
        };
        let mut columns = vec![Vec::with_capacity(table.rows.len()); table.header.len()];
        for row in &table.rows {
            for ((column, field), name) in columns.iter_mut().zip(&row.fields).zip(&table.header) {
                // Rust's f64 parser accepts "NaN", "inf" and the like, as the writer prints them.
                let value = field.parse::<f64>().map_err(|_| {
                    anyhow::anyhow!(
                        "line {}, column {name}: {field:?} is not a number",
                        row.line
                    )
                })?;
                column.push(value);
            }
        }
        Ok(Self {
            names: table.header.iter().map(|name| name.to_string()).collect(),
            columns,
        })
    }

    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, Vec::len)
    }

    /// The values of the column named `name`, one per row.
    pub fn column(&self, name: &str) -> anyhow::Result<&[f64]> {
        match self.names.iter().position(|candidate| candidate == name) {
            Some(index) => Ok(&self.columns[index]),
            None => bail!("no column {name:?} (columns: {})", self.names.join(",")),
        }
    }
}

/// A comma-separated table as written by dynagoal: a header line, then rows with as many plain
/// fields (no quoting) as the header. Blank lines are skipped.
pub struct CsvTable<'a> {
    pub header: Vec<&'a str>,
    pub rows: Vec<CsvRow<'a>>,
}

pub struct CsvRow<'a> {
    /// 1-based line number in the file, for error messages.
    pub line: usize,
    pub fields: Vec<&'a str>,
}

impl<'a> CsvTable<'a> {
    /// `None` for a text without a header line (an empty file).
    pub fn parse(text: &'a str) -> anyhow::Result<Option<Self>> {
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(index, line)| (index + 1, line.trim_end_matches('\r')));
        let Some((_, header_line)) = lines.by_ref().find(|(_, line)| !line.trim().is_empty())
        else {
            return Ok(None);
        };
        let header: Vec<&str> = header_line.split(',').map(str::trim).collect();
        let mut rows = Vec::new();
        for (line, text) in lines.filter(|(_, line)| !line.trim().is_empty()) {
            let fields: Vec<&str> = text.split(',').map(str::trim).collect();
            if fields.len() != header.len() {
                bail!(
                    "line {line}: expected {} fields (as the header), got {}",
                    header.len(),
                    fields.len()
                );
            }
            rows.push(CsvRow { line, fields });
        }
        Ok(Some(Self { header, rows }))
    }

    /// The index of the column named `name`.
    pub fn column(&self, name: &str) -> anyhow::Result<usize> {
        self.header
            .iter()
            .position(|candidate| *candidate == name)
            .with_context(|| format!("no column {name:?} (columns: {})", self.header.join(",")))
    }
}

/// A directory that `dynagoal train` wrote: it has both `metrics.csv` and `config.toml`.
/// The walls of a run's maze (its id and env kwargs) as world rectangles, for drawing over;
/// empty for other envs or a run without a readable config.
pub fn maze_walls(config: Option<&RunConfig>) -> Vec<[f64; 4]> {
    config
        .and_then(|config| {
            let kwargs = config
                .config
                .as_ref()
                .map(|train| train.env.clone())
                .unwrap_or_default();
            dynagoal_envs::maze_walls(&config.env_id, &kwargs)
        })
        .unwrap_or_default()
}

pub fn is_run_dir(dir: &Path) -> bool {
    dir.join(METRICS_FILE).is_file() && dir.join(CONFIG_FILE).is_file()
}

/// The run directories named by `inputs`: each input is a run directory, or a directory whose
/// subdirectories down to [`MAX_SEARCH_DEPTH`] levels hold run directories (not searched inside
/// a run directory). Sorted by path within each input.
pub fn find_run_dirs(inputs: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut found = Vec::new();
    for input in inputs {
        if !input.is_dir() {
            bail!("{}: not a directory", input.display());
        }
        if is_run_dir(input) {
            found.push(input.clone());
            continue;
        }
        let before = found.len();
        search(input, 1, &mut found)?;
        if found.len() == before {
            bail!(
                "{}: no run directories found (a run directory has {METRICS_FILE} and {CONFIG_FILE}; searched {MAX_SEARCH_DEPTH} levels down)",
                input.display()
            );
        }
    }
    Ok(found)
}

fn search(dir: &Path, depth: usize, found: &mut Vec<PathBuf>) -> anyhow::Result<()> {
    let mut children = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))? {
        let path = entry
            .with_context(|| format!("cannot list {}", dir.display()))?
            .path();
        if path.is_dir() {
            children.push(path);
        }
    }
    children.sort();
    for child in children {
        if is_run_dir(&child) {
            found.push(child);
        } else if depth < MAX_SEARCH_DEPTH {
            search(&child, depth + 1, found)?;
        }
    }
    Ok(())
}

/// Runs grouped by env id, then by goal method; each group sorted by seed.
pub type Groups = BTreeMap<String, BTreeMap<String, Vec<RunInfo>>>;

/// Reads the run directories named by `inputs` (see [`find_run_dirs`]) and groups them. Runs
/// without a finished epoch are left out with a note on stderr.
pub fn read_groups(inputs: &[PathBuf]) -> anyhow::Result<Groups> {
    let mut groups = Groups::new();
    for dir in find_run_dirs(inputs)? {
        let run = RunInfo::read(&dir)?;
        if run.metrics.rows() == 0 {
            eprintln!(
                "note: {}: no finished epoch yet, left out",
                dir.join(METRICS_FILE).display()
            );
            continue;
        }
        groups
            .entry(run.env_id.clone())
            .or_default()
            .entry(run.goals.clone())
            .or_default()
            .push(run);
    }
    if groups.is_empty() {
        bail!("no run directory has a finished epoch in {METRICS_FILE}");
    }
    for methods in groups.values_mut() {
        for runs in methods.values_mut() {
            runs.sort_by_key(|run| run.seed);
            for pair in runs.windows(2).filter(|pair| pair[0].seed == pair[1].seed) {
                eprintln!(
                    "note: {} and {} are both {} / {} seed {}; both are counted",
                    pair[0].dir.display(),
                    pair[1].dir.display(),
                    pair[0].env_id,
                    pair[0].goals,
                    pair[0].seed
                );
            }
        }
    }
    Ok(groups)
}

/// The number of epochs every run of a group reached, and the most any reached.
pub fn common_epochs(runs: &[RunInfo]) -> (usize, usize) {
    let rows = runs.iter().map(|run| run.metrics.rows());
    (rows.clone().min().unwrap_or(0), rows.max().unwrap_or(0))
}

/// The synthetic run directories of the plot/report tests, shared with `tests/plot_report.rs`.
#[cfg(test)]
#[path = "../tests/plot_report/fixture.rs"]
pub mod fixture;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_finds_columns_by_name_and_reads_nan() {
        let metrics = Metrics::parse("epoch,test_success,ddf_loss\n0,0.5,NaN\n\n1,1,2\n").unwrap();
        assert_eq!(metrics.rows(), 2);
        assert_eq!(metrics.column("test_success").unwrap(), &[0.5, 1.0]);
        assert!(metrics.column("ddf_loss").unwrap()[0].is_nan());
        let error = metrics.column("wall_time_s").unwrap_err().to_string();
        assert!(
            error.contains("wall_time_s") && error.contains("epoch,test_success,ddf_loss"),
            "{error}"
        );
    }

    #[test]
    fn metrics_errors_name_the_line_and_column() {
        let error = Metrics::parse("epoch,test_success\n0,0.5\n1,oops\n")
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("line 3, column test_success") && error.contains("oops"),
            "{error}"
        );
        let error = Metrics::parse("epoch,test_success\n0\n")
            .unwrap_err()
            .to_string();
        assert!(error.contains("line 2: expected 2 fields"), "{error}");
        assert_eq!(Metrics::parse("").unwrap().rows(), 0);
    }

    #[test]
    fn a_label_names_the_method_instead_of_the_goal_source() {
        let root = fixture::temp_dir("unit-runs-label");
        let run = root.join("FetchReach-v4__ddf__seed0");
        fixture::write_run(&run, &fixture::RUNS[2]);
        let config = std::fs::read_to_string(run.join(CONFIG_FILE)).unwrap();
        std::fs::write(
            run.join(CONFIG_FILE),
            config.replace("seed = 0\n", "seed = 0\nlabel = \"ddf_balanced\"\n"),
        )
        .unwrap();
        let groups = read_groups(std::slice::from_ref(&root)).unwrap();
        let methods: Vec<&String> = groups["FetchReach-v4"].keys().collect();
        assert_eq!(methods, ["ddf_balanced"]);
        std::fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn sac_and_tqc_runs_are_methods_of_their_own() {
        let root = fixture::temp_dir("unit-runs-algo");
        for (name, algo) in [("ddpg", None), ("tqc", Some("tqc")), ("sac", Some("sac"))] {
            let run = root.join(format!("FetchReach-v4__ddf__{name}"));
            fixture::write_run(&run, &fixture::RUNS[2]);
            if let Some(algo) = algo {
                let config = std::fs::read_to_string(run.join(CONFIG_FILE)).unwrap();
                std::fs::write(
                    run.join(CONFIG_FILE),
                    format!("{config}\n[config.agent]\nalgo = \"{algo}\"\n"),
                )
                .unwrap();
            }
        }
        let groups = read_groups(std::slice::from_ref(&root)).unwrap();
        let methods: Vec<&String> = groups["FetchReach-v4"].keys().collect();
        assert_eq!(methods, ["ddf", "ddf+sac", "ddf+tqc"]);
        std::fs::remove_dir_all(root).unwrap();
    }
}
