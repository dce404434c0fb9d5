//! `dynagoal plot`: figures from run directories, drawn with plotters and a font compiled into
//! the binary, so they render the same on a headless machine without system fonts.
//!
//! - `plot curves DIR...`: test success against env steps, one panel per env, one colour per
//!   goal method, the mean over seeds with a ±1 std band -> `curves.png` and `curves.svg`.
//! - `plot goals RUN_DIR`: the goals a curriculum proposed, or the env's (`goals.csv`), top and
//!   side view, coloured by epoch -> `goals.png` in the run directory.
//! - `plot coverage RUN_DIR`: the maze with each coverage goal coloured by success, one panel
//!   per chosen epoch (`coverage.csv`) -> `coverage.png` in the run directory.

mod coverage;
mod curves;
mod goals;
mod raster;
mod style;

use clap::{Args, Subcommand};
use std::path::PathBuf;

pub use coverage::plot_coverage;
pub use curves::plot_curves;
pub use goals::plot_goals;

#[derive(Subcommand)]
pub enum PlotCommand {
    /// Test success against env steps (mean over seeds, 95% bootstrap band), one panel per env, one colour per
    /// goal method; writes curves.png and curves.svg.
    Curves(CurvesArgs),
    /// The goals a run's curriculum proposed, or the env's own for `--goals env` (its goals.csv);
    /// writes goals.png into the run.
    Goals(GoalsArgs),
    /// A maze run's coverage from its fixed start (its coverage.csv): each goal coloured by
    /// whether the policy reached it, one panel per epoch; writes coverage.png into the run.
    Coverage(CoverageArgs),
}

#[derive(Args)]
pub struct CoverageArgs {
    /// A run directory.
    run_dir: PathBuf,
    /// The epochs to draw, e.g. 0,4,9; default: up to four from the first to the last evaluated.
    #[arg(long, value_delimiter = ',', value_name = "E,E,...")]
    epochs: Vec<u64>,
}

#[derive(Args)]
pub struct CurvesArgs {
    /// Run directories, or directories with run directories up to 3 levels below.
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Where to write curves.png and curves.svg. Default: the first DIR.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

#[derive(Args)]
pub struct GoalsArgs {
    /// A run directory.
    run_dir: PathBuf,
}

pub fn run(command: PlotCommand) -> anyhow::Result<()> {
    match command {
        PlotCommand::Curves(args) => {
            let written = plot_curves(&args.dirs, args.out.as_deref())?;
            for note in &written.notes {
                eprintln!("note: {note}");
            }
            println!(
                "wrote {} and {}",
                written.png.display(),
                written.svg.display()
            );
        }
        PlotCommand::Goals(args) => {
            let png = plot_goals(&args.run_dir)?;
            println!("wrote {}", png.display());
        }
        PlotCommand::Coverage(args) => {
            let png = plot_coverage(&args.run_dir, &args.epochs)?;
            println!("wrote {}", png.display());
        }
    }
    Ok(())
}

/// The command as a user runs it, on the synthetic runs of `tests/plot_report/fixture.rs`
/// (that file's integration tests run the binary once `plot` is wired into it).
#[cfg(test)]
mod tests {
    use super::*;
    use crate::runs::fixture;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(subcommand)]
        command: PlotCommand,
    }

    fn plot(args: &[&std::ffi::OsStr]) -> anyhow::Result<()> {
        let cli =
            Cli::try_parse_from(std::iter::once("plot".as_ref()).chain(args.iter().copied()))?;
        run(cli.command)
    }

    #[test]
    fn curves_draw_one_panel_per_env_into_the_first_dir() {
        let root = fixture::temp_dir("unit-curves");
        fixture::write_runs(&root);
        plot(&["curves".as_ref(), root.as_os_str()]).unwrap();
        assert_eq!(
            fixture::png_size(&root.join("curves.png")),
            (curves::CURVES_WIDTH, curves::CURVES_ROW_HEIGHT)
        );
        let svg = std::fs::read_to_string(root.join("curves.svg")).unwrap();
        let texts = fixture::svg_texts(&svg);
        for text in [
            "FetchPush-v4",
            "FetchReach-v4",
            "env steps",
            "test success",
            "env (2 seeds)",
        ] {
            assert!(
                texts.iter().any(|candidate| candidate == text),
                "no text {text:?} in {texts:?}"
            );
        }
        assert!(
            texts
                .iter()
                .any(|text| text == "ddf (2 seeds, first 4 epochs)"),
            "the cut group says so: {texts:?}"
        );
        assert!(
            !svg.contains("Hidden-v0"),
            "runs below the search depth are not read"
        );

        let written = plot_curves(&[root.join("reach")], Some(&root.join("figures"))).unwrap();
        assert_eq!(
            fixture::png_size(&written.png),
            (curves::CURVES_WIDTH, curves::CURVES_ROW_HEIGHT)
        );
        assert!(written.notes.is_empty());
        let all = plot_curves(std::slice::from_ref(&root), None).unwrap();
        assert_eq!(all.notes.len(), 1);
        assert!(
            all.notes[0].contains("FetchPush-v4 / ddf: seeds ran 4–5 epochs"),
            "{}",
            all.notes[0]
        );
    }

    #[test]
    fn goals_draw_two_views_for_3d_goals_and_one_for_2d() {
        let root = fixture::temp_dir("unit-goals");
        let (three_d, two_d) = (root.join("three"), root.join("two"));
        fixture::write_run(&three_d, &fixture::RUNS[6]);
        fixture::write_goals_csv(&three_d, true);
        fixture::write_goals_csv(&two_d, false);
        plot(&["goals".as_ref(), three_d.as_os_str()]).unwrap();
        assert_eq!(
            fixture::png_size(&three_d.join("goals.png")),
            goals::GOALS_SIZE_3D
        );
        plot(&["goals".as_ref(), two_d.as_os_str()]).unwrap();
        assert_eq!(
            fixture::png_size(&two_d.join("goals.png")),
            goals::GOALS_SIZE_2D
        );
    }

    #[test]
    fn errors_name_the_file() {
        let root = fixture::temp_dir("unit-errors");
        let empty = root.join("empty");
        std::fs::create_dir_all(&empty).unwrap();
        let error = format!(
            "{:#}",
            plot(&["curves".as_ref(), empty.as_os_str()]).unwrap_err()
        );
        assert!(
            error.contains(&empty.display().to_string()) && error.contains("no run directories"),
            "{error}"
        );

        let error = format!(
            "{:#}",
            plot(&["goals".as_ref(), empty.as_os_str()]).unwrap_err()
        );
        assert!(
            error.contains(&empty.join("goals.csv").display().to_string())
                && error.contains("snapshots.every"),
            "{error}"
        );

        let run = root.join("run");
        fixture::write_run(&run, &fixture::RUNS[0]);
        std::fs::write(
            run.join("metrics.csv"),
            "epoch,env_steps,test_success\n0,1000,0.5\n1,2000\n",
        )
        .unwrap();
        let error = format!(
            "{:#}",
            plot(&["curves".as_ref(), run.as_os_str()]).unwrap_err()
        );
        assert!(
            error.contains(&run.join("metrics.csv").display().to_string())
                && error.contains("line 3"),
            "{error}"
        );

        std::fs::write(
            run.join("goals.csv"),
            "epoch,env_steps,kind,x,y,z\n0,1,proposed_goal,1,oops,2\n",
        )
        .unwrap();
        let error = format!(
            "{:#}",
            plot(&["goals".as_ref(), run.as_os_str()]).unwrap_err()
        );
        assert!(
            error.contains(&run.join("goals.csv").display().to_string())
                && error.contains("line 2, column y"),
            "{error}"
        );
    }
}
