//! `plot curves`: test success against env steps, one panel per env, one curve per goal method.
//!
//! A curve is the mean over seeds with its 95% percentile-bootstrap confidence band over seeds
//! (the report's interval, recomputed per epoch), seeds aligned by epoch index (row of `metrics.csv`). A group whose seeds ran different numbers of epochs is cut to
//! the epochs all of them have; the cut is reported as a note and in the legend.

use super::raster::PngBackend;
use super::style::{FONT, METHOD_COLOURS, format_steps_axis, register_fonts};
use crate::runs::{self, Groups, RunInfo};
use crate::stats::{self, Interval};
use anyhow::Context;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Width of `curves.png` / `curves.svg`, and the height of each row of panels, in pixels.
pub const CURVES_WIDTH: u32 = 1200;
pub const CURVES_ROW_HEIGHT: u32 = 450;
/// Panels per row, at most.
const MAX_COLUMNS: usize = 3;
/// Goal methods in colour order: the HER baseline first, then the curriculum.
const KNOWN_METHODS: [&str; 4] = ["env", "ddf", "mega", "omega"];

pub struct CurvesWritten {
    pub png: PathBuf,
    pub svg: PathBuf,
    /// Things the reader of the figure should know (groups cut to a common length).
    pub notes: Vec<String>,
}

/// Draws `curves.png` and `curves.svg` for the runs found under `inputs` into `out` (default:
/// the first input).
pub fn plot_curves(inputs: &[PathBuf], out: Option<&Path>) -> anyhow::Result<CurvesWritten> {
    let groups = runs::read_groups(inputs)?;
    let mut notes = Vec::new();
    let panels = panels(&groups, &mut notes)?;

    let out_dir = out
        .or(inputs.first().map(PathBuf::as_path))
        .context("no input directory")?;
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    let (png, svg) = (out_dir.join("curves.png"), out_dir.join("curves.svg"));
    let (columns, rows) = grid(panels.len());
    let size = (CURVES_WIDTH, CURVES_ROW_HEIGHT * rows as u32);

    register_fonts()?;
    draw(
        PngBackend::new(&png, size)?.into_drawing_area(),
        &panels,
        (rows, columns),
    )
    .with_context(|| format!("cannot draw {}", png.display()))?;
    draw(
        SVGBackend::new(&svg, size).into_drawing_area(),
        &panels,
        (rows, columns),
    )
    .with_context(|| format!("cannot draw {}", svg.display()))?;
    Ok(CurvesWritten { png, svg, notes })
}

struct Panel {
    env_id: String,
    curves: Vec<Curve>,
}

struct Curve {
    label: String,
    colour: RGBColor,
    /// (env steps, mean test success with its interval), one per common epoch with a finite
    /// mean.
    points: Vec<(f64, Interval)>,
}

fn panels(groups: &Groups, notes: &mut Vec<String>) -> anyhow::Result<Vec<Panel>> {
    // The known methods keep their colours from figure to figure; others follow, sorted.
    let mut methods: Vec<&str> = KNOWN_METHODS.to_vec();
    for method in groups.values().flat_map(|methods| methods.keys()) {
        if !methods.contains(&method.as_str()) {
            methods.push(method);
        }
    }
    methods[KNOWN_METHODS.len()..].sort();
    let colour_of = |method: &str| {
        let index = methods
            .iter()
            .position(|candidate| *candidate == method)
            .unwrap_or(0);
        METHOD_COLOURS[index % METHOD_COLOURS.len()]
    };

    let mut panels = Vec::new();
    for (env_id, by_method) in groups {
        let mut curves = Vec::new();
        for (method, seeds) in by_method {
            let (common, longest) = runs::common_epochs(seeds);
            let plural = if seeds.len() == 1 { "" } else { "s" };
            let mut label = format!("{method} ({} seed{plural}", seeds.len());
            if common < longest {
                notes.push(format!(
                    "{env_id} / {method}: seeds ran {common}–{longest} epochs; the curve shows the first {common}, which all have"
                ));
                label += &format!(", first {common} epochs");
            }
            label += ")";
            curves.push(Curve {
                label,
                colour: colour_of(method),
                points: curve_points(seeds, common)?,
            });
        }
        panels.push(Panel {
            env_id: env_id.clone(),
            curves,
        });
    }
    Ok(panels)
}

fn curve_points(seeds: &[RunInfo], epochs: usize) -> anyhow::Result<Vec<(f64, Interval)>> {
    let columns = |name: &str| -> anyhow::Result<Vec<&[f64]>> {
        seeds.iter().map(|run| run.column(name)).collect()
    };
    let (steps, success) = (columns("env_steps")?, columns("test_success")?);
    let mut points = Vec::with_capacity(epochs);
    for epoch in 0..epochs {
        let at_epoch = |columns: &[&[f64]]| {
            columns
                .iter()
                .map(|column| column[epoch])
                .collect::<Vec<_>>()
        };
        let env_steps = stats::mean(&at_epoch(&steps));
        let success = stats::bootstrap_95(&at_epoch(&success), stats::mean, epoch as u64);
        if env_steps.is_finite() && success.estimate.is_finite() {
            points.push((env_steps, success));
        }
    }
    Ok(points)
}

fn grid(panels: usize) -> (usize, usize) {
    let columns = match panels {
        0 => 1,
        4 => 2,
        count => count.min(MAX_COLUMNS),
    };
    (columns, panels.max(1).div_ceil(columns))
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    panels: &[Panel],
    grid: (usize, usize),
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    for (panel, area) in panels.iter().zip(root.split_evenly(grid)) {
        let x_max = panel
            .curves
            .iter()
            .flat_map(|curve| curve.points.iter().map(|point| point.0))
            .fold(1.0, f64::max);
        let mut chart = ChartBuilder::on(&area)
            .caption(&panel.env_id, (FONT, 24))
            .margin(14)
            .x_label_area_size(48)
            .y_label_area_size(62)
            .build_cartesian_2d(0.0..x_max, 0.0..1.0)?;
        chart
            .configure_mesh()
            .x_desc("env steps")
            .y_desc("test success")
            .x_labels(6)
            .y_labels(6)
            .x_label_formatter(&|steps| format_steps_axis(*steps))
            .y_label_formatter(&|success| format!("{success:.1}"))
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .light_line_style(TRANSPARENT)
            .bold_line_style(BLACK.mix(0.12))
            .draw()?;
        // Bands first, so that no band covers another method's mean line.
        for curve in &panel.curves {
            let upper = curve.points.iter().map(|&(x, success)| (x, success.high));
            let lower = curve
                .points
                .iter()
                .rev()
                .map(|&(x, success)| (x, success.low));
            let band: Vec<(f64, f64)> = upper.chain(lower).collect();
            chart.draw_series(std::iter::once(Polygon::new(
                band,
                curve.colour.mix(0.2).filled(),
            )))?;
        }
        for curve in &panel.curves {
            let colour = curve.colour;
            chart
                .draw_series(LineSeries::new(
                    curve
                        .points
                        .iter()
                        .map(|&(x, success)| (x, success.estimate)),
                    colour.stroke_width(2),
                ))?
                .label(&curve.label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3))
                });
            // A lone epoch has no line to draw: mark it.
            if let [(x, success)] = curve.points[..] {
                chart.draw_series(std::iter::once(Circle::new(
                    (x, success.estimate),
                    4,
                    colour.filled(),
                )))?;
            }
        }
        chart
            .configure_series_labels()
            .position(legend_corner(&panel.curves, x_max))
            .label_font((FONT, 15))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .draw()?;
    }
    root.present()?;
    Ok(())
}

/// The emptier of the lower-right and upper-left corners (where rising curves leave room), by
/// how many points of the curves and their bands, sampled along each segment, fall in it.
fn legend_corner(curves: &[Curve], x_max: f64) -> SeriesLabelPosition {
    const SAMPLES_PER_SEGMENT: usize = 16;
    let (mut lower_right, mut upper_left) = (0, 0);
    for curve in curves {
        for pair in curve.points.windows(2) {
            for sample in 0..SAMPLES_PER_SEGMENT {
                let t = sample as f64 / SAMPLES_PER_SEGMENT as f64;
                let x = (pair[0].0 + t * (pair[1].0 - pair[0].0)) / x_max;
                let levels: [fn(&Interval) -> f64; 3] =
                    [|band| band.low, |band| band.estimate, |band| band.high];
                for level in levels {
                    let at = |point: &(f64, Interval)| level(&point.1);
                    let y = at(&pair[0]) + t * (at(&pair[1]) - at(&pair[0]));
                    lower_right += usize::from(x > 0.5 && y < 0.3);
                    upper_left += usize::from(x < 0.5 && y > 0.7);
                }
            }
        }
    }
    if lower_right <= upper_left {
        SeriesLabelPosition::LowerRight
    } else {
        SeriesLabelPosition::UpperLeft
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_is_a_row_up_to_three_then_wraps() {
        assert_eq!(grid(1), (1, 1));
        assert_eq!(grid(2), (2, 1));
        assert_eq!(grid(3), (3, 1));
        assert_eq!(grid(4), (2, 2));
        assert_eq!(grid(5), (3, 2));
    }
}
