//! `dynagoal plot`: figures from run directories, drawn with plotters and a font compiled into
//! the binary, so they render the same on a headless machine without system fonts.
//!
//! - `plot curves DIR...`: test success against env steps, one panel per env, one colour per
//!   goal method, the mean over seeds with a ±1 std band -> `curves.png` and `curves.svg`.
//! - `plot goals RUN_DIR`: the goals a `--goals ddf` curriculum proposed (`goals.csv`), top and
//!   side view, coloured by epoch -> `goals.png` in the run directory.

mod curves;
mod goals;
mod style;

use clap::{Args, Subcommand};
use std::path::PathBuf;

pub use curves::{CURVES_ROW_HEIGHT, CURVES_WIDTH, plot_curves};
pub use goals::{GOALS_SIZE_2D, GOALS_SIZE_3D, plot_goals};

#[derive(Subcommand)]
pub enum PlotCommand {
    /// Test success against env steps (mean ± std over seeds), one panel per env, one colour per
    /// goal method; writes curves.png and curves.svg.
    Curves(CurvesArgs),
    /// The goals proposed by a `--goals ddf` run (its goals.csv); writes goals.png into the run.
    Goals(GoalsArgs),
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
    /// A run directory trained with `--goals ddf`.
    run_dir: PathBuf,
}

pub fn run(command: PlotCommand) -> anyhow::Result<()> {
    match command {
        PlotCommand::Curves(args) => {
            let written = plot_curves(&args.dirs, args.out.as_deref())?;
            for note in &written.notes {
                eprintln!("note: {note}");
            }
            println!("wrote {} and {}", written.png.display(), written.svg.display());
        }
        PlotCommand::Goals(args) => {
            let png = plot_goals(&args.run_dir)?;
            println!("wrote {}", png.display());
        }
    }
    Ok(())
}
