//! Coverage plans for the mazes: GoalGAN's grid of goals over every free cell, from a fixed
//! start ([`dynagoal_core::coverage`]).
//!
//! Goals are placed where Gymnasium could place them: within `POSITION_NOISE_RANGE` cell widths
//! of a free cell's centre, on a `K x K` lattice centred in that square (`K = 1`: the centre).
//! The far region is the cells at least two thirds of the longest shortest path (in cells, four
//! neighbours) from the start's cell, so it names the end of the maze the start faces.

use crate::maze::{Cell, Maze};
use crate::maze_env::POSITION_NOISE_RANGE;
use crate::{MakeError, maze_task};
use dynagoal_core::{CoveragePlan, CoveragePoint, EnvKwargs};
use std::collections::VecDeque;

/// Why a coverage plan cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum CoverageError {
    #[error(
        "coverage needs a maze env (AntMaze_* or PointMaze_*), and {id} is not one: set \
         coverage.enabled = false"
    )]
    NotAMaze { id: String },
    #[error(
        "coverage.points_per_cell_side is 0: give at least 1 (1 = each free cell's centre, 4 = \
         GoalGAN's 4 x 4 grid per cell)"
    )]
    ZeroPoints,
    #[error(
        "coverage start [{x}, {y}] is not in a free cell of {id}'s map: give a start inside a \
         0, \"r\", \"g\" or \"c\" cell (cell centres of this map: {centres})"
    )]
    StartNotFree {
        id: String,
        x: f64,
        y: f64,
        centres: String,
    },
    #[error(
        "coverage needs a fixed start and {id}'s map marks no \"r\" cell (episodes start in any \
         of its {count} free cells): give one, e.g. --set coverage.start=[{x}, {y}] (a cell \
         centre), or a maze_map with an \"r\" cell"
    )]
    NoFixedStart {
        id: String,
        count: usize,
        x: f64,
        y: f64,
    },
    #[error(transparent)]
    Env(#[from] MakeError),
}

/// The coverage plan of maze `id` (with Gymnasium kwargs `kwargs`): `points_per_cell_side`^2
/// goals in every free cell, from `start` if given, else from each of the map's `"r"` cells.
pub fn coverage_plan(
    id: &str,
    kwargs: &EnvKwargs,
    points_per_cell_side: usize,
    start: Option<[f64; 2]>,
) -> Result<CoveragePlan, CoverageError> {
    let task = match maze_task(id, kwargs) {
        Ok(task) => task,
        Err(MakeError::UnknownId { .. }) if crate::valid_ids().iter().any(|valid| valid == id) => {
            return Err(CoverageError::NotAMaze { id: id.to_string() });
        }
        Err(error) => return Err(error.into()),
    };
    if points_per_cell_side == 0 {
        return Err(CoverageError::ZeroPoints);
    }
    let maze =
        Maze::new(task.cells, task.robot.scaling(), task.robot.wall_height()).map_err(|error| {
            MakeError::Kwargs {
                id: id.to_string(),
                source: error.into(),
            }
        })?;
    let free_cells: Vec<[usize; 2]> = maze
        .cells()
        .iter()
        .enumerate()
        .flat_map(|(row, cells)| {
            cells
                .iter()
                .enumerate()
                .filter(|(_, cell)| **cell != Cell::Wall)
                .map(move |(col, _)| [row, col])
        })
        .collect();
    let starts: Vec<[f64; 2]> = match start {
        Some(xy) => {
            let free = maze
                .xy_cell(xy)
                .is_some_and(|(row, col)| maze.cell(row, col) != Cell::Wall);
            if !free {
                let centres = free_cells
                    .iter()
                    .map(|&[row, col]| {
                        let [x, y] = maze.cell_xy(row, col);
                        format!("[{x}, {y}]")
                    })
                    .collect::<Vec<_>>()
                    .join(", ");
                return Err(CoverageError::StartNotFree {
                    id: id.to_string(),
                    x: xy[0],
                    y: xy[1],
                    centres,
                });
            }
            vec![xy]
        }
        None => {
            let marked: Vec<[f64; 2]> = free_cells
                .iter()
                .filter(|&&[row, col]| maze.cell(row, col) == Cell::Reset)
                .map(|&[row, col]| maze.cell_xy(row, col))
                .collect();
            if marked.is_empty() {
                let [row, col] = free_cells[0];
                let [x, y] = maze.cell_xy(row, col);
                return Err(CoverageError::NoFixedStart {
                    id: id.to_string(),
                    count: free_cells.len(),
                    x,
                    y,
                });
            }
            marked
        }
    };

    let start_cells: Vec<[usize; 2]> = starts
        .iter()
        .map(|&xy| {
            let (row, col) = maze.xy_cell(xy).expect("starts lie in free cells");
            [row, col]
        })
        .collect();
    let steps = path_lengths(maze.cells(), &start_cells);
    let longest = free_cells
        .iter()
        .filter_map(|&[row, col]| steps[row][col])
        .max()
        .unwrap_or(0);
    // Unreachable cells count as far: nothing reaches them sooner.
    let is_far = |row: usize, col: usize| {
        steps[row][col].is_none_or(|steps| longest > 0 && 3 * steps >= 2 * longest)
    };

    let scaling = maze.scaling();
    let side = points_per_cell_side;
    // Lattice offsets in cell widths, centred in Gymnasium's noise square.
    let offset = |index: usize| {
        (-POSITION_NOISE_RANGE + 2.0 * POSITION_NOISE_RANGE * (index as f64 + 0.5) / side as f64)
            * scaling
    };
    let mut points = Vec::with_capacity(starts.len() * free_cells.len() * side * side);
    for &start in &starts {
        for &[row, col] in &free_cells {
            let [x, y] = maze.cell_xy(row, col);
            for down in 0..side {
                for right in 0..side {
                    points.push(CoveragePoint {
                        start,
                        goal: vec![x + offset(right), y - offset(down)],
                        cell: [row, col],
                        far: is_far(row, col),
                    });
                }
            }
        }
    }
    Ok(CoveragePlan { points })
}

/// Shortest path lengths in cells (four neighbours) from the nearest of `sources` to every cell;
/// `None` for walls and unreachable cells.
fn path_lengths(cells: &[Vec<Cell>], sources: &[[usize; 2]]) -> Vec<Vec<Option<usize>>> {
    let mut steps: Vec<Vec<Option<usize>>> =
        cells.iter().map(|row| vec![None; row.len()]).collect();
    let mut queue = VecDeque::new();
    for &[row, col] in sources {
        if steps[row][col].is_none() {
            steps[row][col] = Some(0);
            queue.push_back([row, col]);
        }
    }
    while let Some([row, col]) = queue.pop_front() {
        let next = steps[row][col].expect("queued cells have a length") + 1;
        let neighbours = [
            row.checked_sub(1).map(|r| [r, col]),
            Some([row + 1, col]),
            col.checked_sub(1).map(|c| [row, c]),
            Some([row, col + 1]),
        ];
        for [r, c] in neighbours.into_iter().flatten() {
            let free = cells
                .get(r)
                .and_then(|cells| cells.get(c))
                .is_some_and(|cell| *cell != Cell::Wall);
            if free && steps[r][c].is_none() {
                steps[r][c] = Some(next);
                queue.push_back([r, c]);
            }
        }
    }
    steps
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maze::U_MAZE;

    fn fixed_u_maze() -> EnvKwargs {
        let mut cells = U_MAZE.grid();
        cells[1][1] = Cell::Reset;
        EnvKwargs {
            maze_map: Some(cells),
            ..Default::default()
        }
    }

    #[test]
    fn the_grid_has_k_by_k_points_in_every_free_cell_and_none_in_walls() {
        for (id, scaling) in [("PointMaze_UMaze-v3", 1.0), ("AntMaze_UMaze-v5", 4.0)] {
            for side in [1, 2, 4] {
                let plan = coverage_plan(id, &fixed_u_maze(), side, None).unwrap();
                // The U-maze has 7 free cells.
                assert_eq!(plan.points.len(), 7 * side * side, "{id} K={side}");
                let maze = Maze::new(U_MAZE.grid(), scaling, 1.0).unwrap();
                let mut per_cell = std::collections::BTreeMap::new();
                for point in &plan.points {
                    let (row, col) = maze.xy_cell([point.goal[0], point.goal[1]]).unwrap();
                    assert_eq!([row, col], point.cell, "a goal lies in its own cell");
                    assert_ne!(maze.cell(row, col), Cell::Wall, "no goal in a wall");
                    let [cx, cy] = maze.cell_xy(row, col);
                    // Where Gymnasium's goal noise could put it.
                    for delta in [point.goal[0] - cx, point.goal[1] - cy] {
                        assert!(delta.abs() <= POSITION_NOISE_RANGE * scaling);
                    }
                    *per_cell.entry(point.cell).or_insert(0) += 1;
                    assert_eq!(point.start, maze.cell_xy(1, 1), "the map's \"r\" cell");
                }
                assert!(per_cell.values().all(|&count| count == side * side));
                assert_eq!(per_cell.len(), 7);
            }
        }
        let centre = coverage_plan("PointMaze_UMaze-v3", &fixed_u_maze(), 1, None).unwrap();
        assert_eq!(
            centre.points[0].goal,
            vec![-1.0, 1.0],
            "K = 1 is the cell centre"
        );
    }

    #[test]
    fn the_far_region_is_the_end_of_the_u_opposite_the_start() {
        let plan = coverage_plan("PointMaze_UMaze-v3", &fixed_u_maze(), 1, None).unwrap();
        let far: Vec<[usize; 2]> = plan
            .points
            .iter()
            .filter(|point| point.far)
            .map(|point| point.cell)
            .collect();
        // From (1, 1) the path lengths are 0, 1, 2 along the top, 3 down the side, 4, 5, 6
        // back along the bottom: lengths >= 4 are far.
        assert_eq!(far, vec![[3, 1], [3, 2], [3, 3]]);
    }

    #[test]
    fn bad_input_is_an_error_naming_the_key() {
        let registered = EnvKwargs::default();
        let message = |result: Result<CoveragePlan, CoverageError>| result.unwrap_err().to_string();
        assert!(message(coverage_plan("FetchPush-v4", &registered, 2, None)).contains("not one"));
        assert!(
            message(coverage_plan(
                "PointMaze_UMaze-v3",
                &fixed_u_maze(),
                0,
                None
            ))
            .contains("points_per_cell_side")
        );
        let in_wall = message(coverage_plan(
            "PointMaze_UMaze-v3",
            &registered,
            2,
            Some([0.0, 0.0]),
        ));
        assert!(in_wall.contains("not in a free cell"), "{in_wall}");
        let no_start = message(coverage_plan("PointMaze_UMaze-v3", &registered, 2, None));
        assert!(no_start.contains("coverage.start"), "{no_start}");
        let plan = coverage_plan("PointMaze_UMaze-v3", &registered, 2, Some([-1.0, 1.0])).unwrap();
        assert_eq!(plan.points.len(), 28);
        assert!(matches!(
            coverage_plan("PointMaze_UMaze-v9", &registered, 2, None),
            Err(CoverageError::Env(MakeError::UnknownId { .. }))
        ));
    }
}
