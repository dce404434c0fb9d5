//! `plot goals`: where a curriculum put its goals, from the run's `goals.csv`.
//!
//! `goals.csv` (header `epoch,env_steps,kind,x,y,z`) holds snapshots appended during training:
//! the goals proposed at one epoch share that epoch, and the `initial_gripper` /
//! `initial_achieved_goal` rows give the start state they were proposed from; `env_goal` rows
//! are the env's own goals at the same epoch. The proposed goals are drawn, or the env's goals
//! for a run that proposes none (`--goals env`). `z` is empty for
//! 2-D goal spaces. The figure has a top view (x-y) and, for 3-D goals, a side view (x-z), with
//! equal scales on both axes, the goals coloured from the first to the last snapshot's epoch.

use super::raster::PngBackend;
use super::style::{FONT, draw_legend, ramp, register_fonts};
use crate::runs::{self, CsvTable, RunConfig};
use anyhow::{Context, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Size of `goals.png`: two views and the colour bar for 3-D goals, one view for 2-D goals.
pub const GOALS_SIZE_3D: (u32, u32) = (1300, 600);
pub const GOALS_SIZE_2D: (u32, u32) = (760, 600);
const COLOUR_BAR_WIDTH: u32 = 120;
const TITLE_FONT_SIZE: u32 = 22;
// Chart layout in pixels, also used to give both axes of a view the same scale.
const CHART_MARGIN: u32 = 16;
const CAPTION_FONT_SIZE: u32 = 19;
const X_LABEL_AREA: u32 = 46;
const Y_LABEL_AREA: u32 = 68;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum GoalKind {
    InitialGripper,
    InitialAchievedGoal,
    EnvGoal,
    ProposedGoal,
}

impl GoalKind {
    fn parse(text: &str) -> Option<Self> {
        match text {
            "initial_gripper" => Some(Self::InitialGripper),
            "initial_achieved_goal" => Some(Self::InitialAchievedGoal),
            "env_goal" => Some(Self::EnvGoal),
            "proposed_goal" => Some(Self::ProposedGoal),
            _ => None,
        }
    }
}

#[derive(Clone, Debug)]
struct GoalRow {
    epoch: u64,
    kind: GoalKind,
    /// x, y and, for 3-D goal spaces, z.
    position: Vec<f64>,
}

/// The rows of a `goals.csv`; the goals all have `dimension` (2 or 3) coordinates.
#[derive(Debug)]
struct GoalSnapshots {
    rows: Vec<GoalRow>,
    dimension: usize,
    /// The goals drawn: the proposed ones, or the env's when none were proposed.
    plotted: GoalKind,
}

impl GoalSnapshots {
    fn read(path: &Path) -> anyhow::Result<Self> {
        let text = match std::fs::read_to_string(path) {
            Ok(text) => text,
            Err(error) if error.kind() == std::io::ErrorKind::NotFound => bail!(
                "{}: not found; runs write goal snapshots every snapshots.every epochs (run with --set snapshots.every=1)",
                path.display()
            ),
            Err(error) => {
                return Err(error).with_context(|| format!("cannot read {}", path.display()));
            }
        };
        Self::parse(&text).with_context(|| format!("{}: malformed goal snapshots", path.display()))
    }

    fn parse(text: &str) -> anyhow::Result<Self> {
        let table = CsvTable::parse(text)?.context("empty file")?;
        let [epoch, kind, x, y, z] =
            ["epoch", "kind", "x", "y", "z"].map(|name| table.column(name));
        let (epoch, kind, x, y, z) = (epoch?, kind?, x?, y?, z?);
        let mut rows = Vec::with_capacity(table.rows.len());
        let mut dimension = None;
        for row in &table.rows {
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
            let kind = GoalKind::parse(row.fields[kind]).with_context(|| {
                format!(
                    "line {}: kind {:?} is none of initial_gripper, initial_achieved_goal, env_goal, proposed_goal",
                    row.line, row.fields[kind]
                )
            })?;
            let mut position = vec![number(x)?, number(y)?];
            if !row.fields[z].is_empty() {
                position.push(number(z)?);
            }
            // The initial rows may differ (a 3-D gripper in a 2-D goal space): views skip them.
            let is_goal = matches!(kind, GoalKind::ProposedGoal | GoalKind::EnvGoal);
            match dimension.filter(|_| is_goal) {
                None if is_goal => dimension = Some(position.len()),
                None => {}
                Some(dimension) if dimension != position.len() => {
                    bail!(
                        "line {}: z is given on some goals and empty on others",
                        row.line
                    )
                }
                Some(_) => {}
            }
            let epoch = row.fields[epoch].parse().map_err(|_| {
                anyhow::anyhow!(
                    "line {}, column epoch: {:?} is not an epoch",
                    row.line,
                    row.fields[epoch]
                )
            })?;
            rows.push(GoalRow {
                epoch,
                kind,
                position,
            });
        }
        let plotted = if rows.iter().any(|row| row.kind == GoalKind::ProposedGoal) {
            GoalKind::ProposedGoal
        } else if rows.iter().any(|row| row.kind == GoalKind::EnvGoal) {
            GoalKind::EnvGoal
        } else {
            bail!("no proposed_goal or env_goal rows");
        };
        Ok(Self {
            rows,
            dimension: dimension.unwrap_or(2),
            plotted,
        })
    }

    fn of_kind(&self, kind: GoalKind) -> impl Iterator<Item = &GoalRow> {
        self.rows.iter().filter(move |row| row.kind == kind)
    }

    /// The distinct positions of `kind`: every snapshot repeats the (fixed) initial state.
    fn distinct_positions(&self, kind: GoalKind) -> Vec<&[f64]> {
        let mut positions: Vec<&[f64]> = Vec::new();
        for row in self.of_kind(kind) {
            if !positions.contains(&row.position.as_slice()) {
                positions.push(&row.position);
            }
        }
        positions
    }
}

/// One panel: which coordinates go right and up.
struct View {
    title: &'static str,
    horizontal: usize,
    vertical: usize,
    vertical_label: &'static str,
}

const TOP_VIEW: View = View {
    title: "top view (x-y)",
    horizontal: 0,
    vertical: 1,
    vertical_label: "y (m)",
};
const SIDE_VIEW: View = View {
    title: "side view (x-z)",
    horizontal: 0,
    vertical: 2,
    vertical_label: "z (m)",
};

/// Draws `goals.png` into `run_dir` from its `goals.csv`; returns the PNG's path.
pub fn plot_goals(run_dir: &Path) -> anyhow::Result<PathBuf> {
    let snapshots = GoalSnapshots::read(&run_dir.join(runs::GOALS_FILE))?;
    let (views, size) = match snapshots.dimension {
        3 => (vec![TOP_VIEW, SIDE_VIEW], GOALS_SIZE_3D),
        _ => (vec![TOP_VIEW], GOALS_SIZE_2D),
    };
    // The title only names the run; a run directory without a readable config still plots.
    let config = RunConfig::read(run_dir).ok();
    let title = match (&config, snapshots.plotted) {
        (Some(config), GoalKind::ProposedGoal) => format!(
            "{}: goals proposed by the {} curriculum (seed {})",
            config.env_id, config.goals, config.seed
        ),
        (Some(config), _) => format!(
            "{}: the env's own goals, {} run (seed {})",
            config.env_id, config.goals, config.seed
        ),
        (None, _) => format!("{}: goals", run_dir.display()),
    };
    // Mazes get their walls under the goals.
    let walls = runs::maze_walls(config.as_ref());
    let png = run_dir.join("goals.png");
    register_fonts()?;
    draw(
        PngBackend::new(&png, size)?.into_drawing_area(),
        &snapshots,
        &views,
        &walls,
        &title,
    )
    .with_context(|| format!("cannot draw {}", png.display()))?;
    Ok(png)
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    snapshots: &GoalSnapshots,
    views: &[View],
    walls: &[[f64; 4]],
    title: &str,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let body = root.titled(title, (FONT, TITLE_FONT_SIZE))?;
    let (body_width, _) = body.dim_in_pixel();
    let (plots, colour_bar) = body.split_horizontally(body_width.saturating_sub(COLOUR_BAR_WIDTH));

    let epochs: Vec<u64> = snapshots
        .of_kind(snapshots.plotted)
        .map(|row| row.epoch)
        .collect();
    let (first, last) = (
        *epochs.iter().min().unwrap_or(&0),
        *epochs.iter().max().unwrap_or(&0),
    );
    let colour_of = |epoch: u64| {
        let span = (last - first).max(1) as f64;
        ramp((epoch - first) as f64 / span)
    };
    // Later snapshots are drawn over earlier ones.
    let mut proposed: Vec<&GoalRow> = snapshots.of_kind(snapshots.plotted).collect();
    let goals_name = match snapshots.plotted {
        GoalKind::ProposedGoal => "proposed goals",
        _ => "env goals",
    };
    proposed.sort_by_key(|row| row.epoch);

    for (view, area) in views.iter().zip(plots.split_evenly((1, views.len()))) {
        // Rows without the view's coordinates (a 2-D initial row in a side view) are not drawn.
        let point = |position: &[f64]| {
            Some((
                *position.get(view.horizontal)?,
                *position.get(view.vertical)?,
            ))
        };
        let markers = |kind| {
            snapshots
                .distinct_positions(kind)
                .into_iter()
                .filter_map(point)
                .collect::<Vec<_>>()
        };
        let (grippers, achieved_goals) = (
            markers(GoalKind::InitialGripper),
            markers(GoalKind::InitialAchievedGoal),
        );
        let in_maze = !walls.is_empty();
        // Walls are x-y rectangles: top view only, and the whole maze stays in frame.
        let walls = if view.vertical == TOP_VIEW.vertical {
            walls
        } else {
            &[]
        };
        let wall_corners = walls
            .iter()
            .flat_map(|&[x_min, y_min, x_max, y_max]| [(x_min, y_min), (x_max, y_max)]);
        let all_points = snapshots
            .rows
            .iter()
            .filter_map(|row| point(&row.position))
            .chain(wall_corners);
        let (x_range, y_range) = equal_scale_ranges(all_points, area.dim_in_pixel());
        let mut chart = ChartBuilder::on(&area)
            .caption(view.title, (FONT, CAPTION_FONT_SIZE))
            .margin(CHART_MARGIN)
            .x_label_area_size(X_LABEL_AREA)
            .y_label_area_size(Y_LABEL_AREA)
            .build_cartesian_2d(x_range, y_range)?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc(view.vertical_label)
            .x_labels(7)
            .y_labels(7)
            .x_label_formatter(&|value| format!("{value:.2}"))
            .y_label_formatter(&|value| format!("{value:.2}"))
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .light_line_style(TRANSPARENT)
            .bold_line_style(BLACK.mix(0.12))
            .draw()?;
        if !walls.is_empty() {
            let wall_style = RGBColor(179, 128, 77).mix(0.55).filled();
            chart
                .draw_series(walls.iter().map(|&[x_min, y_min, x_max, y_max]| {
                    Rectangle::new([(x_min, y_min), (x_max, y_max)], wall_style)
                }))?
                .label("maze walls")
                .legend(move |(x, y)| {
                    Rectangle::new([(x + 4, y - 5), (x + 16, y + 5)], wall_style)
                });
        }
        let middle = colour_of(first + (last - first) / 2);
        chart
            .draw_series(proposed.iter().filter_map(|row| {
                Some(Circle::new(
                    point(&row.position)?,
                    4,
                    colour_of(row.epoch).mix(0.85).filled(),
                ))
            }))?
            .label(format!("{goals_name} (epochs {first}–{last})"))
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, middle.filled()));
        // With a gripper elsewhere the achieved goal is an object's position (Push, Slide, ...);
        // otherwise it is the agent's own (Reach, mazes). The gripper is drawn last, on top.
        let is_object =
            !grippers.is_empty() && achieved_goals.iter().any(|at| !grippers.contains(at));
        let (name, legend) = match is_object {
            true => ("object", "initial object (achieved goal)"),
            false => ("achieved goal", "initial achieved goal"),
        };
        let label_background = WHITE.mix(0.75).filled();
        let object_style = RGBColor(214, 39, 40).filled();
        if !achieved_goals.is_empty() {
            chart
                .draw_series(achieved_goals.iter().map(|&at| {
                    EmptyElement::at(at)
                        + TriangleMarker::new((0, 0), 9, object_style)
                        + Rectangle::new(label_box(name, (10, 4)), label_background)
                        + Text::new(name, (10, 4), (FONT, 14))
                }))?
                .label(legend)
                .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 7, object_style));
        }
        let gripper_style = BLACK.stroke_width(3);
        // In a maze the "gripper" column holds the robot's own start (ant torso, ball).
        let (agent, agent_legend) = match in_maze {
            false => ("gripper", "initial gripper"),
            true => ("start", "start position"),
        };
        if !grippers.is_empty() {
            chart
                .draw_series(grippers.iter().map(|&at| {
                    EmptyElement::at(at)
                        + Cross::new((0, 0), 7, gripper_style)
                        + Rectangle::new(label_box(agent, (10, -20)), label_background)
                        + Text::new(agent, (10, -20), (FONT, 14))
                }))?
                .label(agent_legend)
                .legend(move |(x, y)| Cross::new((x + 10, y), 6, gripper_style));
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 14)?;
    }

    let distinct_epochs = {
        let mut distinct = epochs.clone();
        distinct.sort();
        distinct.dedup();
        distinct
    };
    draw_colour_bar(&colour_bar, first, last, &distinct_epochs)?;
    root.present()?;
    Ok(())
}

/// The corners of a pale box behind a marker's `name` drawn at `offset` pixels from it, so that
/// the name reads over the goals.
fn label_box(name: &str, (x, y): (i32, i32)) -> [(i32, i32); 2] {
    // DejaVu Sans at the labels' size averages under 8 px a character.
    let width = 8 * name.chars().count() as i32;
    [(x - 2, y - 1), (x + width, y + 16)]
}

/// A vertical ramp from the first epoch (bottom) to the last (top), with a tick per snapshot.
fn draw_colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    first: u64,
    last: u64,
    snapshot_epochs: &[u64],
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let (_, height) = area.dim_in_pixel();
    let (left, right) = (14, 38);
    let (top, bottom) = (
        CHART_MARGIN as i32 + 60,
        height as i32 - CHART_MARGIN as i32 - X_LABEL_AREA as i32,
    );
    area.draw(&Text::new("epoch", (left - 4, top - 34), (FONT, 16)))?;
    let span = (bottom - top).max(1);
    for offset in 0..span {
        let t = f64::from(span - 1 - offset) / f64::from(span - 1).max(1.0);
        area.draw(&Rectangle::new(
            [(left, top + offset), (right, top + offset + 1)],
            ramp(t).filled(),
        ))?;
    }
    area.draw(&Rectangle::new(
        [(left, top), (right, bottom)],
        BLACK.mix(0.5),
    ))?;
    let y_of = |epoch: u64| match last - first {
        0 => top,
        range => bottom - ((epoch - first) as f64 / range as f64 * f64::from(span)).round() as i32,
    };
    for &epoch in snapshot_epochs {
        let y = y_of(epoch);
        area.draw(&PathElement::new(
            vec![(right, y), (right + 5, y)],
            BLACK.stroke_width(1),
        ))?;
    }
    let label = |epoch: u64| Text::new(epoch.to_string(), (right + 8, y_of(epoch) - 8), (FONT, 15));
    area.draw(&label(last))?;
    if last != first {
        area.draw(&label(first))?;
    }
    Ok(())
}

/// Axis ranges around `points`, padded, and widened so one metre spans as many pixels on both
/// axes of a chart laid out in `panel` pixels (as [`draw`] lays it out).
fn equal_scale_ranges(
    points: impl Iterator<Item = (f64, f64)>,
    panel: (u32, u32),
) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let (mut x_low, mut x_high, mut y_low, mut y_high) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in points.filter(|(x, y)| x.is_finite() && y.is_finite()) {
        (x_low, x_high, y_low, y_high) = (x_low.min(x), x_high.max(x), y_low.min(y), y_high.max(y));
    }
    if x_low > x_high {
        (x_low, x_high, y_low, y_high) = (0.0, 1.0, 0.0, 1.0);
    }
    // Room for the legend and the marker labels; at least 5 cm across.
    const PADDING: f64 = 0.15;
    const MIN_SPAN: f64 = 0.05;
    let x_span = ((x_high - x_low) * (1.0 + 2.0 * PADDING)).max(MIN_SPAN);
    let y_span = ((y_high - y_low) * (1.0 + 2.0 * PADDING)).max(MIN_SPAN);
    let caption_height = CAPTION_FONT_SIZE as f64 * 1.24 + CHART_MARGIN as f64;
    let width = f64::from(panel.0.saturating_sub(2 * CHART_MARGIN + Y_LABEL_AREA)).max(1.0);
    let height = (f64::from(panel.1.saturating_sub(2 * CHART_MARGIN + X_LABEL_AREA))
        - caption_height)
        .max(1.0);
    let metres_per_pixel = (x_span / width).max(y_span / height);
    let (x_span, y_span) = (metres_per_pixel * width, metres_per_pixel * height);
    let (x_centre, y_centre) = ((x_low + x_high) / 2.0, (y_low + y_high) / 2.0);
    // The legend sits in the upper left: leave the top quarter above the data.
    let y_centre = y_centre + 0.1 * y_span;
    (
        x_centre - x_span / 2.0..x_centre + x_span / 2.0,
        y_centre - y_span / 2.0..y_centre + y_span / 2.0,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn goals_csv_parses_2d_and_3d_and_rejects_mixed_rows() {
        let three_d = GoalSnapshots::parse(
            "epoch,env_steps,kind,x,y,z\n0,10,initial_gripper,1,2,3\n0,10,proposed_goal,1,2,3\n",
        )
        .unwrap();
        assert_eq!(three_d.dimension, 3);
        let two_d =
            GoalSnapshots::parse("epoch,env_steps,kind,x,y,z\n5,10,proposed_goal,1,2,\n").unwrap();
        assert_eq!((two_d.dimension, two_d.rows[0].epoch), (2, 5));
        let mixed = GoalSnapshots::parse(
            "epoch,env_steps,kind,x,y,z\n0,1,proposed_goal,1,2,3\n0,1,proposed_goal,1,2,\n",
        );
        assert!(
            mixed
                .unwrap_err()
                .to_string()
                .contains("line 3: z is given")
        );
        let gripper_in_3d =
            "epoch,env_steps,kind,x,y,z\n0,1,initial_gripper,1,2,3\n0,1,proposed_goal,1,2,\n";
        assert_eq!(GoalSnapshots::parse(gripper_in_3d).unwrap().dimension, 2);
        let bad_kind = GoalSnapshots::parse("epoch,env_steps,kind,x,y,z\n0,1,goal,1,2,3\n")
            .unwrap_err()
            .to_string();
        assert!(bad_kind.contains("line 2: kind \"goal\""), "{bad_kind}");
        let no_goals =
            GoalSnapshots::parse("epoch,env_steps,kind,x,y,z\n0,1,initial_gripper,1,2,3\n");
        assert!(
            no_goals
                .unwrap_err()
                .to_string()
                .contains("no proposed_goal or env_goal rows")
        );
        // An env-goals run draws the env's goals; a curriculum run its proposals.
        let env_only = "epoch,env_steps,kind,x,y,z\n0,1,env_goal,1,2,3\n";
        assert_eq!(
            GoalSnapshots::parse(env_only).unwrap().plotted,
            GoalKind::EnvGoal
        );
        let both = "epoch,env_steps,kind,x,y,z\n0,1,env_goal,1,2,3\n0,1,proposed_goal,1,2,3\n";
        assert_eq!(
            GoalSnapshots::parse(both).unwrap().plotted,
            GoalKind::ProposedGoal
        );
    }

    #[test]
    fn equal_scale_ranges_cover_the_points_with_one_scale() {
        let points = [(1.0, 0.5), (1.2, 0.6)];
        let (x, y) = equal_scale_ranges(points.into_iter(), (600, 500));
        assert!(x.start < 1.0 && x.end > 1.2 && y.start < 0.5 && y.end > 0.6);
        let width = f64::from(600 - 2 * CHART_MARGIN - Y_LABEL_AREA);
        let height = f64::from(500 - 2 * CHART_MARGIN - X_LABEL_AREA)
            - (CAPTION_FONT_SIZE as f64 * 1.24 + CHART_MARGIN as f64);
        let scale_x = (x.end - x.start) / width;
        let scale_y = (y.end - y.start) / height;
        assert!((scale_x - scale_y).abs() < 1e-12 * scale_x);
    }
}
