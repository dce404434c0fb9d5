//! `plot coverage`: the maze with each coverage goal coloured by whether the policy reached it,
//! one panel per chosen epoch, from the run's `coverage.csv` (header
//! `epoch,env_steps,point,start_x,start_y,goal_x,goal_y,row,col,far,success`), so a user sees
//! the reachable region grow.

use super::raster::PngBackend;
use super::style::{FONT, draw_legend, register_fonts};
use crate::runs::{self, CsvTable, RunConfig};
use anyhow::{Context, bail};
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const PANEL_SIZE: (u32, u32) = (460, 500);
const TITLE_FONT_SIZE: u32 = 22;
/// Panels drawn when no epochs are asked for: the first, the last and evenly spaced between.
const DEFAULT_PANELS: usize = 4;

#[derive(Clone, Debug, PartialEq)]
struct CoverageRow {
    epoch: u64,
    env_steps: u64,
    start: (f64, f64),
    goal: (f64, f64),
    far: bool,
    success: bool,
}

fn parse(text: &str) -> anyhow::Result<Vec<CoverageRow>> {
    let table = CsvTable::parse(text)?.context("empty file")?;
    let columns = [
        "epoch",
        "env_steps",
        "start_x",
        "start_y",
        "goal_x",
        "goal_y",
        "far",
        "success",
    ]
    .map(|name| table.column(name));
    let mut indices = [0usize; 8];
    for (index, column) in indices.iter_mut().zip(columns) {
        *index = column?;
    }
    let [
        epoch,
        env_steps,
        start_x,
        start_y,
        goal_x,
        goal_y,
        far,
        success,
    ] = indices;
    table
        .rows
        .iter()
        .map(|row| {
            let number = |index: usize| -> anyhow::Result<f64> {
                let field = row.fields[index];
                field.parse().map_err(|_| {
                    anyhow::anyhow!(
                        "line {}, column {}: {field:?} is not a number",
                        row.line,
                        table.header[index]
                    )
                })
            };
            Ok(CoverageRow {
                epoch: number(epoch)? as u64,
                env_steps: number(env_steps)? as u64,
                start: (number(start_x)?, number(start_y)?),
                goal: (number(goal_x)?, number(goal_y)?),
                far: number(far)? != 0.0,
                success: number(success)? != 0.0,
            })
        })
        .collect()
}

/// The epochs to draw: `asked` if given (each must have been evaluated), else up to
/// [`DEFAULT_PANELS`] evenly spaced from the first to the last evaluated.
fn chosen_epochs(evaluated: &[u64], asked: &[u64]) -> anyhow::Result<Vec<u64>> {
    if !asked.is_empty() {
        if let Some(missing) = asked.iter().find(|epoch| !evaluated.contains(epoch)) {
            bail!(
                "epoch {missing} has no coverage evaluation in this run; evaluated epochs: {}",
                evaluated
                    .iter()
                    .map(u64::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        return Ok(asked.to_vec());
    }
    if evaluated.len() <= DEFAULT_PANELS {
        return Ok(evaluated.to_vec());
    }
    let last = evaluated.len() - 1;
    let mut chosen: Vec<u64> = (0..DEFAULT_PANELS)
        .map(|panel| evaluated[panel * last / (DEFAULT_PANELS - 1)])
        .collect();
    chosen.dedup();
    Ok(chosen)
}

/// Draws `coverage.png` into `run_dir` from its `coverage.csv`, one panel per epoch of `epochs`
/// (default: up to four from first to last); returns the PNG's path.
pub fn plot_coverage(run_dir: &Path, epochs: &[u64]) -> anyhow::Result<PathBuf> {
    let path = run_dir.join(dynagoal_learn::coverage::COVERAGE_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(text) => text,
        Err(error) if error.kind() == std::io::ErrorKind::NotFound => bail!(
            "{}: not found; runs write it when coverage is on (a fixed-start maze preset, or \
             --set coverage.enabled=true); `dynagoal eval RUN --coverage` evaluates a saved policy",
            path.display()
        ),
        Err(error) => return Err(error).with_context(|| format!("cannot read {}", path.display())),
    };
    let rows =
        parse(&text).with_context(|| format!("{}: malformed coverage results", path.display()))?;
    let mut by_epoch: BTreeMap<u64, Vec<&CoverageRow>> = BTreeMap::new();
    for row in &rows {
        by_epoch.entry(row.epoch).or_default().push(row);
    }
    if by_epoch.is_empty() {
        bail!("{}: no coverage results yet", path.display());
    }
    let evaluated: Vec<u64> = by_epoch.keys().copied().collect();
    let chosen = chosen_epochs(&evaluated, epochs)?;
    let config = RunConfig::read(run_dir).ok();
    let walls = runs::maze_walls(config.as_ref());
    let title = match &config {
        Some(config) => format!(
            "{}: coverage from a fixed start, {} run (seed {})",
            config.env_id,
            config.method(),
            config.seed
        ),
        None => format!("{}: coverage", run_dir.display()),
    };

    let png = run_dir.join("coverage.png");
    register_fonts()?;
    let size = (PANEL_SIZE.0 * chosen.len() as u32, PANEL_SIZE.1 + 40);
    // The backend borrows the path until it is dropped, at the end of this block.
    {
        let root = PngBackend::new(&png, size)?.into_drawing_area();
        root.fill(&WHITE)?;
        let body = root.titled(&title, (FONT, TITLE_FONT_SIZE))?;
        let (mut x_low, mut x_high, mut y_low, mut y_high) =
            (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        let corners = walls
            .iter()
            .flat_map(|&[x0, y0, x1, y1]| [(x0, y0), (x1, y1)])
            .chain(rows.iter().flat_map(|row| [row.goal, row.start]));
        for (x, y) in corners {
            (x_low, x_high, y_low, y_high) =
                (x_low.min(x), x_high.max(x), y_low.min(y), y_high.max(y));
        }
        let pad = 0.05 * (x_high - x_low).max(y_high - y_low).max(1e-3);
        // An empty band under the maze for the legend: mazes fill their panel, and a legend drawn
        // over the bottom-right cell would hide that cell's goals.
        let legend_band = 0.25 * (y_high - y_low).max(1e-3);
        let reached_style = RGBColor(44, 160, 44).filled();
        let missed_style = RGBColor(214, 39, 40).filled();
        let wall_style = RGBColor(179, 128, 77).mix(0.55).filled();
        for (epoch, area) in chosen.iter().zip(body.split_evenly((1, chosen.len()))) {
            let points = &by_epoch[epoch];
            let reached = points.iter().filter(|row| row.success).count();
            let far: Vec<_> = points.iter().filter(|row| row.far).collect();
            let far_reached = far.iter().filter(|row| row.success).count();
            let caption = format!(
                "epoch {epoch} ({}k steps): {:.0}%, far {:.0}%",
                points[0].env_steps / 1000,
                100.0 * reached as f64 / points.len() as f64,
                100.0 * far_reached as f64 / far.len().max(1) as f64,
            );
            let mut chart = ChartBuilder::on(&area)
                .caption(caption, (FONT, 17))
                .margin(12)
                .x_label_area_size(34)
                .y_label_area_size(44)
                .build_cartesian_2d(
                    x_low - pad..x_high + pad,
                    y_low - pad - legend_band..y_high + pad,
                )?;
            chart
                .configure_mesh()
                .x_labels(5)
                .y_labels(5)
                .x_label_formatter(&|value| format!("{value:.1}"))
                .y_label_formatter(&|value| format!("{value:.1}"))
                .label_style((FONT, 13))
                .light_line_style(TRANSPARENT)
                .bold_line_style(BLACK.mix(0.08))
                .draw()?;
            chart.draw_series(
                walls
                    .iter()
                    .map(|&[x0, y0, x1, y1]| Rectangle::new([(x0, y0), (x1, y1)], wall_style)),
            )?;
            chart
                .draw_series(
                    points
                        .iter()
                        .filter(|row| row.success)
                        .map(|row| Circle::new(row.goal, 4, reached_style)),
                )?
                .label("goal reached")
                .legend(move |(x, y)| Circle::new((x + 8, y), 4, reached_style));
            chart
                .draw_series(
                    points
                        .iter()
                        .filter(|row| !row.success)
                        .map(|row| Circle::new(row.goal, 4, missed_style)),
                )?
                .label("goal missed")
                .legend(move |(x, y)| Circle::new((x + 8, y), 4, missed_style));
            let mut starts: Vec<(f64, f64)> = points.iter().map(|row| row.start).collect();
            starts.sort_by(|a, b| a.partial_cmp(b).expect("finite starts"));
            starts.dedup();
            let start_style = BLACK.stroke_width(3);
            chart
                .draw_series(starts.iter().map(|&at| Cross::new(at, 7, start_style)))?
                .label("start")
                .legend(move |(x, y)| Cross::new((x + 8, y), 6, start_style));
            draw_legend(&mut chart, SeriesLabelPosition::LowerRight, 12)?;
        }
        root.present()
            .with_context(|| format!("cannot draw {}", png.display()))?;
    }
    Ok(png)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coverage_csv_parses_and_epochs_default_to_first_last_and_between() {
        let text = "epoch,env_steps,point,start_x,start_y,goal_x,goal_y,row,col,far,success\n\
                    0,1200,0,-1,1,-1.125,1.125,1,1,0,1\n\
                    0,1200,1,-1,1,-0.875,1.125,1,1,1,0\n";
        let rows = parse(text).unwrap();
        assert_eq!(rows.len(), 2);
        assert!(rows[0].success && !rows[0].far);
        assert!(!rows[1].success && rows[1].far);
        assert_eq!(rows[1].goal, (-0.875, 1.125));
        assert!(parse("epoch,env_steps\n0,1\n").is_err(), "missing columns");

        let evaluated: Vec<u64> = (0..10).collect();
        assert_eq!(chosen_epochs(&evaluated, &[]).unwrap(), vec![0, 3, 6, 9]);
        assert_eq!(chosen_epochs(&[2, 5], &[]).unwrap(), vec![2, 5]);
        assert_eq!(chosen_epochs(&evaluated, &[4]).unwrap(), vec![4]);
        let missing = chosen_epochs(&[2, 5], &[3]).unwrap_err().to_string();
        assert!(
            missing.contains("epoch 3") && missing.contains("2, 5"),
            "{missing}"
        );
    }
}
