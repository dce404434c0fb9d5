//! `dynagoal report DIR...`: a Markdown summary of run directories on stdout, one table per env
//! with one row per goal method (seeds aggregated). The definitions printed under each table are
//! the contract; [`render`] implements exactly them.

use crate::runs::{self, RunInfo};
use crate::stats;
use anyhow::{Context, ensure};
use clap::Args;
use std::fmt::Write;
use std::path::PathBuf;

#[derive(Args)]
pub struct ReportArgs {
    /// Run directories, or directories with run directories up to 3 levels below.
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// The lower test-success level whose env steps are reported.
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    threshold_low: f64,
    /// The higher test-success level whose env steps are reported.
    #[arg(long, default_value_t = 0.9, allow_negative_numbers = true)]
    threshold_high: f64,
}

pub fn run(args: ReportArgs) -> anyhow::Result<()> {
    print!(
        "{}",
        render(&args.dirs, [args.threshold_low, args.threshold_high])?
    );
    Ok(())
}

/// The report for the runs under `inputs`, with env steps to each of `thresholds`.
pub fn render(inputs: &[PathBuf], thresholds: [f64; 2]) -> anyhow::Result<String> {
    for threshold in thresholds {
        ensure!(
            (0.0..=1.0).contains(&threshold),
            "threshold {threshold} is not a success rate in [0, 1]"
        );
    }
    let groups = runs::read_groups(inputs)?;
    let count: usize = groups
        .values()
        .flat_map(|methods| methods.values())
        .map(Vec::len)
        .sum();
    let sources: Vec<String> = inputs
        .iter()
        .map(|input| input.display().to_string())
        .collect();
    let [low, high] = thresholds.map(percent);

    let mut out = String::new();
    writeln!(
        out,
        "# Training report\n\n{count} runs from {}.",
        sources.join(", ")
    )?;
    // Each cell's bootstrap gets its own stream, so a cell's interval depends only on its data.
    let mut stream = 0;
    for (env_id, methods) in &groups {
        writeln!(out, "\n## {env_id}\n")?;
        writeln!(
            out,
            "| method | seeds | epochs | final test success | final test success, IQM | area under curve | env steps to {low} | env steps to {high} | wall time |"
        )?;
        writeln!(out, "|---|---|---|---|---|---|---|---|---|")?;
        for (method, seeds) in methods {
            let row = MethodRow::of(seeds, thresholds, &mut stream)?;
            writeln!(
                out,
                "| {method} | {} | {} | {} | {} | {} | {} | {} | {} |",
                seeds.len(),
                row.epochs,
                row.final_success,
                row.final_iqm,
                row.area,
                row.steps_to[0],
                row.steps_to[1],
                row.wall_time
            )?;
        }
        writeln!(out, "\n{DEFINITIONS}")?;
        let with_coverage: Vec<_> = methods
            .iter()
            .filter(|(_, seeds)| seeds.iter().all(|run| run.column("coverage").is_ok()))
            .collect();
        if !with_coverage.is_empty() {
            writeln!(
                out,
                "\nCoverage from the fixed start (`coverage`, `coverage_far` in metrics.csv):\n"
            )?;
            writeln!(
                out,
                "| method | seeds | final coverage | final far-region coverage | area under coverage curve | env steps to {low} coverage |"
            )?;
            writeln!(out, "|---|---|---|---|---|---|")?;
            for (method, seeds) in with_coverage {
                let (common, _) = runs::common_epochs(seeds);
                let mut cells = Vec::new();
                for column in ["coverage", "coverage_far"] {
                    let finals = seeds
                        .iter()
                        .map(|run| Ok(last_evaluated(&run.column(column)?[..common])))
                        .collect::<anyhow::Result<Vec<f64>>>()?;
                    stream += 1;
                    cells.push(stats::bootstrap_95(&finals, stats::mean, stream).format(3));
                }
                let areas = seeds
                    .iter()
                    .map(|run| {
                        let evaluated: Vec<f64> = run.column("coverage")?[..common]
                            .iter()
                            .copied()
                            .filter(|value| value.is_finite())
                            .collect();
                        Ok(stats::area_under_curve(&evaluated))
                    })
                    .collect::<anyhow::Result<Vec<f64>>>()?;
                stream += 1;
                cells.push(stats::bootstrap_95(&areas, stats::mean, stream).format(3));
                cells.push(steps_to_cell(
                    seeds,
                    "coverage",
                    thresholds[0],
                    &mut stream,
                )?);
                writeln!(
                    out,
                    "| {method} | {} | {} | {} | {} | {} |",
                    seeds.len(),
                    cells[0],
                    cells[1],
                    cells[2],
                    cells[3]
                )?;
            }
            writeln!(out, "\n{COVERAGE_DEFINITIONS}")?;
        }
        let evaluated = methods
            .iter()
            .map(|(method, seeds)| Ok((method, final_evaluations(seeds)?)))
            .collect::<anyhow::Result<Vec<_>>>()?;
        if evaluated
            .iter()
            .any(|(_, evaluations)| !evaluations.is_empty())
        {
            writeln!(
                out,
                "\nFinal policies, evaluated apart (`dynagoal eval RUN --episodes N --json > RUN/evalN.json`):\n"
            )?;
            writeln!(
                out,
                "| method | seeds evaluated | episodes each | success | per seed | mean final goal distance |"
            )?;
            writeln!(out, "|---|---|---|---|---|---|")?;
            for (method, evaluations) in evaluated.iter().filter(|(_, e)| !e.is_empty()) {
                stream += 1;
                writeln!(out, "{}", evaluation_row(method, evaluations, stream))?;
            }
            writeln!(out, "\n{EVALUATION_DEFINITIONS}")?;
        }
    }
    Ok(out)
}

const EVALUATION_DEFINITIONS: &str = "*Success*: mean over seeds of each final policy's success rate \
    in its evaluation file, with a 95% percentile-bootstrap interval over seeds (for one run, the 95% \
    Wilson interval over its episodes); *per seed*: seed: success rate; a run with several `eval*.json` \
    files counts the one with the most episodes. *Mean final goal distance*: mean over seeds of the \
    files' `mean_final_goal_distance`.";

/// What `report` reads of an `eval*.json` file (`dynagoal eval --json`'s output).
#[derive(serde::Deserialize)]
struct FinalEvaluation {
    episodes: u64,
    successes: u64,
    mean_final_goal_distance: f64,
    #[serde(skip)]
    seed: u64,
}

/// Each run's evaluation file with the most episodes (`RUN/eval*.json`), for the runs that have
/// one.
fn final_evaluations(seeds: &[RunInfo]) -> anyhow::Result<Vec<FinalEvaluation>> {
    let mut evaluations = Vec::new();
    for run in seeds {
        let mut files: Vec<PathBuf> = std::fs::read_dir(&run.dir)
            .with_context(|| format!("cannot list {}", run.dir.display()))?
            .filter_map(|entry| entry.ok().map(|entry| entry.path()))
            .filter(|path| {
                path.file_name()
                    .and_then(|name| name.to_str())
                    .is_some_and(|name| name.starts_with("eval") && name.ends_with(".json"))
            })
            .collect();
        files.sort();
        let mut best: Option<FinalEvaluation> = None;
        for file in files {
            let text = std::fs::read_to_string(&file)
                .with_context(|| format!("cannot read {}", file.display()))?;
            let evaluation: FinalEvaluation = serde_json::from_str(&text).with_context(|| {
                format!(
                    "{} is not the output of `dynagoal eval --json` (move it, or rewrite it with \
                     `dynagoal eval {} --episodes N --json`)",
                    file.display(),
                    run.dir.display()
                )
            })?;
            if evaluation.episodes > best.as_ref().map_or(0, |best| best.episodes) {
                best = Some(FinalEvaluation {
                    seed: run.seed,
                    ..evaluation
                });
            }
        }
        evaluations.extend(best);
    }
    Ok(evaluations)
}

fn evaluation_row(method: &str, evaluations: &[FinalEvaluation], stream: u64) -> String {
    let rates: Vec<f64> = evaluations
        .iter()
        .map(|evaluation| evaluation.successes as f64 / evaluation.episodes as f64)
        .collect();
    let mut episodes: Vec<u64> = evaluations.iter().map(|e| e.episodes).collect();
    episodes.sort_unstable();
    episodes.dedup();
    let episodes = episodes
        .iter()
        .map(u64::to_string)
        .collect::<Vec<_>>()
        .join(", ");
    let success = match evaluations {
        [one] => stats::wilson(one.successes, one.episodes, stats::Z_95).format(3),
        _ => stats::bootstrap_95(&rates, stats::mean, stream).format(3),
    };
    let per_seed = evaluations
        .iter()
        .zip(&rates)
        .map(|(evaluation, rate)| format!("{}: {rate:.3}", evaluation.seed))
        .collect::<Vec<_>>()
        .join(", ");
    let distances: Vec<f64> = evaluations
        .iter()
        .map(|evaluation| evaluation.mean_final_goal_distance)
        .collect();
    format!(
        "| {method} | {} | {episodes} | {success} | {per_seed} | {:.3} |",
        evaluations.len(),
        stats::mean(&distances)
    )
}

/// What every number in the table means; printed under each table.
const DEFINITIONS: &str = "*Final test success*: mean over seeds of `test_success` at the last epoch all seeds \
    reached (*epochs*: how many that is), with a 95% percentile-bootstrap confidence interval over seeds \
    (10,000 resamples); for a single run, the 95% Wilson interval over its evaluation episodes. *IQM*: the \
    interquartile mean over seeds (rliable's; the plain mean below 4 seeds), same interval. *Area under \
    curve*: a seed's mean `test_success` over those epochs (1 = solved from the first evaluation), mean \
    and interval over seeds. *Env steps to X*: `env_steps` of a seed's first epoch with `test_success` ≥ X, \
    over its whole run; mean and interval over the k of n seeds that reached X (the others never did; — if \
    none). *Wall time*: mean over seeds of `wall_time_s` in each run's last row. Success is Gymnasium's \
    `is_success` at an episode's last step.";

const COVERAGE_DEFINITIONS: &str = "*Coverage*: a run's success rate over its coverage grid \
    (coverage.points_per_cell_side^2 goals in every free cell, from the fixed start; GoalGAN's \
    measure) at the last epoch all seeds reached that evaluated it, mean over seeds with a 95% \
    percentile-bootstrap interval; *far region*: the same over the cells at least two thirds of \
    the longest path from the start. *Area*: a seed's mean coverage over its evaluated epochs. \
    *Env steps to X coverage*: as *env steps to X* above, for coverage (`--threshold-low`).";

/// `env_steps` of each seed's first epoch whose `column` reaches `threshold` (epochs that did not
/// evaluate it are NaN and never reach), as the tables print it: the mean with its interval over
/// the seeds that reached it and how many did, or — if none did.
fn steps_to_cell(
    seeds: &[RunInfo],
    column: &str,
    threshold: f64,
    stream: &mut u64,
) -> anyhow::Result<String> {
    let mut reached = Vec::new();
    for run in seeds {
        if let Some(epoch) = stats::first_reaching(run.column(column)?, threshold) {
            reached.push(run.column("env_steps")?[epoch]);
        }
    }
    let of_seeds = format!("({}/{} seeds)", reached.len(), seeds.len());
    Ok(match reached.len() {
        0 => format!("— (0/{} seeds)", seeds.len()),
        1 => format!("{} {of_seeds}", group_thousands(reached[0])),
        _ => {
            *stream += 1;
            let steps = stats::bootstrap_95(&reached, stats::mean, *stream);
            format!(
                "{} [{}, {}] {of_seeds}",
                group_thousands(steps.estimate),
                group_thousands(steps.low),
                group_thousands(steps.high)
            )
        }
    })
}

/// The last evaluated (finite) value of a column that is NaN where nothing was evaluated.
fn last_evaluated(values: &[f64]) -> f64 {
    values
        .iter()
        .rev()
        .copied()
        .find(|value| value.is_finite())
        .unwrap_or(f64::NAN)
}

/// The cells of one method's row, formatted.
struct MethodRow {
    epochs: String,
    final_success: String,
    final_iqm: String,
    area: String,
    steps_to: [String; 2],
    wall_time: String,
}

impl MethodRow {
    fn of(seeds: &[RunInfo], thresholds: [f64; 2], stream: &mut u64) -> anyhow::Result<Self> {
        let mut interval = |values: &[f64], statistic: fn(&[f64]) -> f64| {
            *stream += 1;
            stats::bootstrap_95(values, statistic, *stream)
        };
        let (common, longest) = runs::common_epochs(seeds);
        let epochs = if common == longest {
            common.to_string()
        } else {
            format!("{common} (runs: {common}–{longest})")
        };

        // `read_groups` leaves out runs without a finished epoch, so `common >= 1`.
        let finals = seeds
            .iter()
            .map(|run| Ok(run.column("test_success")?[common - 1]))
            .collect::<anyhow::Result<Vec<f64>>>()?;
        let (final_success, final_iqm) =
            match (seeds, seeds.first().and_then(|run| run.eval_episodes)) {
                ([_], Some(episodes)) if episodes > 0 => {
                    let successes = (finals[0] * episodes as f64).round() as u64;
                    let wilson = stats::wilson(successes, episodes, stats::Z_95).format(3);
                    (format!("{wilson} ({episodes} episodes)"), "—".to_string())
                }
                _ => (
                    interval(&finals, stats::mean).format(3),
                    interval(&finals, stats::interquartile_mean).format(3),
                ),
            };

        let areas = seeds
            .iter()
            .map(|run| {
                Ok(stats::area_under_curve(
                    &run.column("test_success")?[..common],
                ))
            })
            .collect::<anyhow::Result<Vec<f64>>>()?;
        let area = interval(&areas, stats::mean).format(3);

        let steps_to = [
            steps_to_cell(seeds, "test_success", thresholds[0], stream)?,
            steps_to_cell(seeds, "test_success", thresholds[1], stream)?,
        ];

        let wall_times = seeds
            .iter()
            .map(|run| Ok(*run.column("wall_time_s")?.last().context("no rows")?))
            .collect::<anyhow::Result<Vec<f64>>>()?;
        let wall_time = format!("{:.1} min", stats::mean(&wall_times) / 60.0);
        Ok(Self {
            epochs,
            final_success,
            final_iqm,
            area,
            steps_to,
            wall_time,
        })
    }
}

/// 0.5 -> "50%", 0.875 -> "87.5%".
fn percent(threshold: f64) -> String {
    let text = format!("{:.2}", threshold * 100.0);
    format!("{}%", text.trim_end_matches('0').trim_end_matches('.'))
}

/// A count rounded to an integer with thousands separators: 12500.4 -> "12,500".
fn group_thousands(value: f64) -> String {
    if !value.is_finite() {
        return value.to_string();
    }
    let digits = format!("{:.0}", value.abs());
    let mut grouped = String::new();
    for (index, digit) in digits.chars().enumerate() {
        if index > 0 && (digits.len() - index) % 3 == 0 {
            grouped.push(',');
        }
        grouped.push(digit);
    }
    if value < 0.0 {
        format!("-{grouped}")
    } else {
        grouped
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runs::fixture;

    #[test]
    fn numbers_are_formatted_for_people() {
        assert_eq!(percent(0.5), "50%");
        assert_eq!(percent(0.875), "87.5%");
        assert_eq!(group_thousands(0.0), "0");
        assert_eq!(group_thousands(999.6), "1,000");
        assert_eq!(group_thousands(1_234_567.0), "1,234,567");
    }

    #[test]
    fn the_command_parses_its_thresholds_and_runs() {
        use clap::Parser;
        #[derive(Parser)]
        struct Cli {
            #[command(flatten)]
            args: ReportArgs,
        }
        let root = fixture::temp_dir("unit-report-command");
        fixture::write_runs(&root);
        let cli = Cli::try_parse_from(["report".as_ref(), root.as_os_str()]).unwrap();
        assert_eq!(
            (cli.args.threshold_low, cli.args.threshold_high),
            (0.5, 0.9)
        );
        run(cli.args).unwrap();
        let cli = Cli::try_parse_from([
            "report",
            "--threshold-low",
            "0.2",
            "--threshold-high",
            "0.7",
            ".",
        ])
        .unwrap();
        assert_eq!(
            (cli.args.threshold_low, cli.args.threshold_high),
            (0.2, 0.7)
        );
    }

    #[test]
    fn the_coverage_table_has_final_area_and_steps_to_the_low_threshold() {
        let root = fixture::temp_dir("unit-report-coverage");
        // Epoch 0 did not evaluate coverage (NaN); seed 0 reaches 50% at 3,000 steps, seed 1 at
        // 2,000.
        for (seed, coverage, far) in [
            (
                0,
                ["NaN", "0.25", "0.5", "0.75"],
                ["NaN", "0", "0.5", "0.5"],
            ),
            (1, ["NaN", "0.5", "1", "1"], ["NaN", "0.25", "1", "1"]),
        ] {
            let dir = root.join(format!("PointMaze_UMaze-v3__env__seed{seed}"));
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::write(
                dir.join("config.toml"),
                format!("env_id = \"PointMaze_UMaze-v3\"\ngoals = \"env\"\nseed = {seed}\n"),
            )
            .unwrap();
            let mut metrics =
                "epoch,env_steps,wall_time_s,test_success,coverage,coverage_far\n".to_string();
            for epoch in 0..4 {
                metrics += &format!(
                    "{epoch},{},{}.0,0.5,{},{}\n",
                    (epoch + 1) * 1000,
                    (epoch + 1) * 60,
                    coverage[epoch],
                    far[epoch]
                );
            }
            std::fs::write(dir.join("metrics.csv"), metrics).unwrap();
        }
        let report = render(std::slice::from_ref(&root), [0.5, 0.9]).unwrap();
        let row = "| env | 2 | 0.875 [0.750, 1.000] | 0.750 [0.500, 1.000] | 0.667 [0.500, 0.833] | 2,500 [2,000, 3,000] (2/2 seeds) |";
        assert!(
            report.lines().any(|line| line == row),
            "missing {row:?} in\n{report}"
        );
        assert!(report.contains("| env steps to 50% coverage |"), "{report}");
        std::fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn report_rows_equal_the_hand_computed_ones() {
        let root = fixture::temp_dir("unit-report");
        fixture::write_runs(&root);
        let report = render(std::slice::from_ref(&root), [0.5, 0.9]).unwrap();
        let push = report.find("## FetchPush-v4").unwrap();
        let reach = report.find("## FetchReach-v4").unwrap();
        assert!(push < reach && !report.contains("Hidden-v0"), "{report}");
        let (push_section, reach_section) = (&report[push..reach], &report[reach..]);
        for section in [push_section, reach_section] {
            assert!(section.contains(fixture::REPORT_HEADER), "{section}");
            assert!(
                section.contains("*Final test success*: mean over seeds"),
                "{section}"
            );
        }
        for row in fixture::REPORT_PUSH_ROWS {
            assert!(
                push_section.lines().any(|line| line == row),
                "missing {row:?} in\n{push_section}"
            );
        }
        for row in fixture::REPORT_REACH_ROWS {
            assert!(
                reach_section.lines().any(|line| line == row),
                "missing {row:?} in\n{reach_section}"
            );
        }
        assert!(report.contains("8 runs from"), "{report}");

        let strict = render(&[root.join("reach")], [0.95, 1.0]).unwrap();
        assert!(
            strict.contains("| env steps to 95% | env steps to 100% |"),
            "{strict}"
        );
        assert!(
            strict.contains(
                "| env | 2 | 5 | 0.950 [0.900, 1.000] | 0.950 [0.900, 1.000] | 0.620 [0.560, 0.680] | 5,000 (1/2 seeds) | 5,000 (1/2 seeds) | 5.5 min |"
            ),
            "{strict}"
        );
        assert!(
            render(&[root], [0.5, 90.0])
                .unwrap_err()
                .to_string()
                .contains("threshold 90")
        );
    }

    #[test]
    fn a_single_run_gets_the_wilson_interval_of_its_evaluation_episodes() {
        let root = fixture::temp_dir("unit-report-single");
        let run = root.join("FetchReach-v4__env__seed0");
        fixture::write_run(&run, &fixture::RUNS[1]);
        let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
        std::fs::write(
            run.join("config.toml"),
            format!("{config}\n[config.schedule]\neval_episodes = 10\n"),
        )
        .unwrap();
        // RUNS[1] ends at 0.9: 9 of 10 episodes. Wilson 95%: centre (0.9 + 1.9208 / 10) / 1.38415
        // = 0.7890, half-width 1.41600 * sqrt(0.009 + 0.0096037) = 0.1932 -> [0.596, 0.982].
        let report = render(std::slice::from_ref(&run), [0.5, 0.9]).unwrap();
        assert!(
            report.contains("| env | 1 | 5 | 0.900 [0.596, 0.982] (10 episodes) | — |"),
            "{report}"
        );
    }

    #[test]
    fn evaluation_files_get_their_own_table() {
        let root = fixture::temp_dir("unit-report-evaluations");
        fixture::write_runs(&root);
        let reach = root.join("reach");
        let evaluation = |successes: u64, episodes: u64, distance: f64| {
            format!(
                r#"{{"env_id":"FetchReach-v4","seed":12345,"episodes":{episodes},"successes":{successes},"success_rate":0.0,"mean_return":-3.0,"mean_final_goal_distance":{distance}}}"#
            )
        };
        let write = |run: &str, file: &str, text: String| {
            std::fs::write(reach.join(run).join(file), text).unwrap();
        };
        // env: both seeds, seed 0 also with a smaller file that must be ignored; ddf: one seed.
        for (run, file, successes, episodes, distance) in [
            ("FetchReach-v4__env__seed0", "eval200.json", 180, 200, 0.02),
            ("FetchReach-v4__env__seed0", "eval10.json", 0, 10, 1.0),
            ("FetchReach-v4__env__seed1", "eval200.json", 190, 200, 0.04),
            ("FetchReach-v4__ddf__seed1", "eval100.json", 99, 100, 0.01),
        ] {
            write(run, file, evaluation(successes, episodes, distance));
        }
        let report = render(std::slice::from_ref(&reach), [0.5, 0.9]).unwrap();
        assert!(
            report.contains("| method | seeds evaluated | episodes each | success | per seed | mean final goal distance |"),
            "{report}"
        );
        // Two seeds at 0.90 and 0.95: every bootstrap resample's mean lies in [0.90, 0.95].
        assert!(
            report
                .contains("| env | 2 | 200 | 0.925 [0.900, 0.950] | 0: 0.900, 1: 0.950 | 0.030 |"),
            "{report}"
        );
        // One run: the Wilson interval of 99 of 100.
        let wilson = stats::wilson(99, 100, stats::Z_95).format(3);
        assert!(
            report.contains(&format!("| ddf | 1 | 100 | {wilson} | 1: 0.990 | 0.010 |")),
            "{report}"
        );

        write(
            "FetchReach-v4__ddf__seed0",
            "eval_notes.json",
            "{}".to_string(),
        );
        let error = format!("{:#}", render(&[reach], [0.5, 0.9]).unwrap_err());
        assert!(
            error.contains("eval_notes.json") && error.contains("dynagoal eval"),
            "{error}"
        );
    }
}
