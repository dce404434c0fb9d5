//! `dynagoal report DIR...`: a Markdown summary of run directories on stdout, one table per env
//! with one row per goal method (seeds aggregated). The definitions printed under each table are
//! the contract; [`render`] implements exactly them.

use crate::runs::{self, RunInfo};
use anyhow::{Context, ensure};
use clap::Args;
use dynagoal_learn::evaluation::{Z_95, wilson_interval};
use std::fmt::Write;
use std::path::PathBuf;

#[derive(Args)]
pub struct ReportArgs {
    /// Run directories, or directories with run directories up to 3 levels below.
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// The lower test-success level whose env steps are reported.
    #[arg(long, default_value_t = 0.5)]
    threshold_low: f64,
    /// The higher test-success level whose env steps are reported.
    #[arg(long, default_value_t = 0.9)]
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
    for (env_id, methods) in &groups {
        writeln!(out, "\n## {env_id}\n")?;
        writeln!(
            out,
            "| method | seeds | epochs | final test success | env steps to {low} | env steps to {high} | wall time |"
        )?;
        writeln!(out, "|---|---|---|---|---|---|---|")?;
        for (method, seeds) in methods {
            let row = MethodRow::of(seeds, thresholds)?;
            writeln!(
                out,
                "| {method} | {} | {} | {} | {} | {} | {} |",
                seeds.len(),
                row.epochs,
                row.final_success,
                row.steps_to[0],
                row.steps_to[1],
                row.wall_time
            )?;
        }
        writeln!(
            out,
            "\n*Final test success*: mean ± std (population, ddof 0) over seeds of `test_success` at the last \
             epoch all seeds reached (*epochs*: how many that is); for a single run, its rate with the 95% Wilson \
             interval over that epoch's test episodes. *Env steps to X*: `env_steps` of a seed's first \
             epoch with `test_success` ≥ X, over its whole run, averaged over the k of n seeds that reached X \
             (— if none). *Wall time*: mean over seeds of `wall_time_s` in each run's last row."
        )?;
    }
    Ok(out)
}

/// The cells of one method's row, formatted.
struct MethodRow {
    epochs: String,
    final_success: String,
    steps_to: [String; 2],
    wall_time: String,
}

impl MethodRow {
    fn of(seeds: &[RunInfo], thresholds: [f64; 2]) -> anyhow::Result<Self> {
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
        let final_success = match (seeds, seeds[0].eval_episodes) {
            ([_], Some(episodes)) if episodes > 0 => {
                let successes = (finals[0] * episodes as f64).round() as usize;
                let (low, high) = wilson_interval(successes, episodes, Z_95);
                format!(
                    "{:.3} (95% CI {low:.3}–{high:.3}, {episodes} episodes)",
                    finals[0]
                )
            }
            _ => {
                let (mean, std) = runs::mean_std(&finals);
                format!("{mean:.3} ± {std:.3}")
            }
        };

        let mut steps_to = [String::new(), String::new()];
        for (cell, threshold) in steps_to.iter_mut().zip(thresholds) {
            let mut reached = Vec::new();
            for run in seeds {
                let success = run.column("test_success")?;
                if let Some(epoch) = success.iter().position(|&value| value >= threshold) {
                    reached.push(run.column("env_steps")?[epoch]);
                }
            }
            *cell = match reached.is_empty() {
                true => "—".to_string(),
                false => format!(
                    "{} ({}/{} seeds)",
                    group_thousands(runs::mean_std(&reached).0),
                    reached.len(),
                    seeds.len()
                ),
            };
        }

        let wall_times = seeds
            .iter()
            .map(|run| Ok(*run.column("wall_time_s")?.last().context("no rows")?))
            .collect::<anyhow::Result<Vec<f64>>>()?;
        let wall_time = format!("{:.1} min", runs::mean_std(&wall_times).0 / 60.0);
        Ok(Self {
            epochs,
            final_success,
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
    fn a_single_run_reports_its_rate_with_the_wilson_interval() {
        let root = fixture::temp_dir("unit-report-single");
        let run = root.join("one");
        fixture::write_run(&run, &fixture::RUNS[0]);
        let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
        std::fs::write(
            run.join("config.toml"),
            format!("{config}\n[config.schedule]\neval_episodes = 10\n"),
        )
        .unwrap();
        let report = render(std::slice::from_ref(&run), [0.5, 0.9]).unwrap();
        // The run's last test success is 10 of 10 episodes: Wilson's interval is [0.722, 1].
        let expected = "| env | 1 | 5 | 1.000 (95% CI 0.722–1.000, 10 episodes) |";
        assert!(report.contains(expected), "{expected} in\n{report}");
        std::fs::remove_dir_all(&root).unwrap();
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
                section.contains("*Final test success*: mean ± std"),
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
                "| env | 2 | 5 | 0.950 ± 0.050 | 5,000 (1/2 seeds) | 5,000 (1/2 seeds) | 5.5 min |"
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
}
