//! Maze maps and geometry, after gymnasium-robotics 1.4.2 `envs/maze/maps.py` and the `Maze`
//! class of `envs/maze/maze_v4.py`.
//!
//! Maps are data ([`MazeMap`] consts, one per registered map; AntMaze and PointMaze share them, and
//! a custom `maze_map` is the same cells). [`Maze`] checks a map and turns it into
//! world coordinates (cell `(i, j)` -> `x = (j + 0.5) s - W s / 2`, `y = H s / 2 - (i + 0.5) s` for
//! scaling `s`, width `W` and height `H` in cells), the lists of goal and reset cell centres, and
//! the MJCF text of the walls that `Maze.make_maze` appends to the robot's `<worldbody>`.

use std::fmt::Write as _;

/// One maze cell (`maps.py`: `1`, `0`, `"r"`, `"g"`, `"c"`); the same type as a parsed
/// `maze_map` keyword argument.
pub use dynagoal_core::env_kwargs::MazeCell as Cell;

const W: Cell = Cell::Wall;
const O: Cell = Cell::Empty;
const R: Cell = Cell::Reset;
const G: Cell = Cell::Goal;
const C: Cell = Cell::Combined;

/// A registered maze: its Gymnasium name stem, its cells and its size class (which, with the
/// robot, gives the registered `max_episode_steps`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MazeMap {
    /// The part of the id after `AntMaze_` / `PointMaze_`, e.g. `UMaze` or `Medium_Diverse_G`.
    pub name: &'static str,
    /// Rows `i` from the top (+y) down, columns `j` from left (-x) to right.
    pub cells: &'static [&'static [Cell]],
    pub size: MazeSize,
}

/// The four map sizes; each robot registers one episode length per size.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MazeSize {
    UMaze,
    Open,
    Medium,
    Large,
}

impl MazeMap {
    /// The cells as an owned grid (what [`Maze::new`] takes).
    pub fn grid(&self) -> Vec<Vec<Cell>> {
        self.cells.iter().map(|row| row.to_vec()).collect()
    }
}

pub const U_MAZE: MazeMap = MazeMap {
    name: "UMaze",
    cells: &[
        &[W, W, W, W, W],
        &[W, O, O, O, W],
        &[W, W, W, O, W],
        &[W, O, O, O, W],
        &[W, W, W, W, W],
    ],
    size: MazeSize::UMaze,
};

pub const OPEN: MazeMap = MazeMap {
    name: "Open",
    cells: &[
        &[W, W, W, W, W, W, W],
        &[W, O, O, O, O, O, W],
        &[W, O, O, O, O, O, W],
        &[W, O, O, O, O, O, W],
        &[W, W, W, W, W, W, W],
    ],
    size: MazeSize::Open,
};

pub const OPEN_DIVERSE_G: MazeMap = MazeMap {
    name: "Open_Diverse_G",
    cells: &[
        &[W, W, W, W, W, W, W],
        &[W, R, G, G, G, G, W],
        &[W, G, G, G, G, G, W],
        &[W, G, G, G, G, G, W],
        &[W, W, W, W, W, W, W],
    ],
    size: MazeSize::Open,
};

pub const OPEN_DIVERSE_GR: MazeMap = MazeMap {
    name: "Open_Diverse_GR",
    cells: &[
        &[W, W, W, W, W, W, W],
        &[W, C, C, C, C, C, W],
        &[W, C, C, C, C, C, W],
        &[W, C, C, C, C, C, W],
        &[W, W, W, W, W, W, W],
    ],
    size: MazeSize::Open,
};

pub const MEDIUM_MAZE: MazeMap = MazeMap {
    name: "Medium",
    cells: &[
        &[W, W, W, W, W, W, W, W],
        &[W, O, O, W, W, O, O, W],
        &[W, O, O, W, O, O, O, W],
        &[W, W, O, O, O, W, W, W],
        &[W, O, O, W, O, O, O, W],
        &[W, O, W, O, O, W, O, W],
        &[W, O, O, O, W, O, O, W],
        &[W, W, W, W, W, W, W, W],
    ],
    size: MazeSize::Medium,
};

pub const MEDIUM_MAZE_DIVERSE_G: MazeMap = MazeMap {
    name: "Medium_Diverse_G",
    cells: &[
        &[W, W, W, W, W, W, W, W],
        &[W, R, O, W, W, O, O, W],
        &[W, O, O, W, O, O, G, W],
        &[W, W, O, O, O, W, W, W],
        &[W, O, O, W, O, O, O, W],
        &[W, G, W, O, O, W, O, W],
        &[W, O, O, O, W, G, O, W],
        &[W, W, W, W, W, W, W, W],
    ],
    size: MazeSize::Medium,
};

pub const MEDIUM_MAZE_DIVERSE_GR: MazeMap = MazeMap {
    name: "Medium_Diverse_GR",
    cells: &[
        &[W, W, W, W, W, W, W, W],
        &[W, C, O, W, W, O, O, W],
        &[W, O, O, W, O, O, C, W],
        &[W, W, O, O, O, W, W, W],
        &[W, O, O, W, O, O, O, W],
        &[W, C, W, O, O, W, O, W],
        &[W, O, O, O, W, C, O, W],
        &[W, W, W, W, W, W, W, W],
    ],
    size: MazeSize::Medium,
};

pub const LARGE_MAZE: MazeMap = MazeMap {
    name: "Large",
    cells: &[
        &[W, W, W, W, W, W, W, W, W, W, W, W],
        &[W, O, O, O, O, W, O, O, O, O, O, W],
        &[W, O, W, W, O, W, O, W, O, W, O, W],
        &[W, O, O, O, O, O, O, W, O, O, O, W],
        &[W, O, W, W, W, W, O, W, W, W, O, W],
        &[W, O, O, W, O, W, O, O, O, O, O, W],
        &[W, W, O, W, O, W, O, W, O, W, W, W],
        &[W, O, O, W, O, O, O, W, O, O, O, W],
        &[W, W, W, W, W, W, W, W, W, W, W, W],
    ],
    size: MazeSize::Large,
};

pub const LARGE_MAZE_DIVERSE_G: MazeMap = MazeMap {
    name: "Large_Diverse_G",
    cells: &[
        &[W, W, W, W, W, W, W, W, W, W, W, W],
        &[W, R, O, O, O, W, G, O, O, O, O, W],
        &[W, O, W, W, O, W, O, W, O, W, O, W],
        &[W, O, O, O, O, G, O, W, O, O, G, W],
        &[W, O, W, W, W, W, O, W, W, W, O, W],
        &[W, O, G, W, O, W, O, O, O, O, O, W],
        &[W, W, O, W, O, W, O, W, O, W, W, W],
        &[W, O, O, W, G, O, G, W, O, G, O, W],
        &[W, W, W, W, W, W, W, W, W, W, W, W],
    ],
    size: MazeSize::Large,
};

pub const LARGE_MAZE_DIVERSE_GR: MazeMap = MazeMap {
    name: "Large_Diverse_GR",
    cells: &[
        &[W, W, W, W, W, W, W, W, W, W, W, W],
        &[W, C, O, O, O, W, C, O, O, O, O, W],
        &[W, O, W, W, O, W, O, W, O, W, O, W],
        &[W, O, O, O, O, C, O, W, O, O, C, W],
        &[W, O, W, W, W, W, O, W, W, W, O, W],
        &[W, O, C, W, O, W, O, O, O, O, O, W],
        &[W, W, O, W, O, W, O, W, O, W, W, W],
        &[W, O, O, W, C, O, C, W, O, C, O, W],
        &[W, W, W, W, W, W, W, W, W, W, W, W],
    ],
    size: MazeSize::Large,
};

/// Every registered map (for AntMaze and PointMaze alike), in `gymnasium_robotics/__init__.py`
/// order.
pub const MAPS: [&MazeMap; 10] = [
    &U_MAZE,
    &OPEN,
    &OPEN_DIVERSE_G,
    &OPEN_DIVERSE_GR,
    &MEDIUM_MAZE,
    &MEDIUM_MAZE_DIVERSE_G,
    &MEDIUM_MAZE_DIVERSE_GR,
    &LARGE_MAZE,
    &LARGE_MAZE_DIVERSE_G,
    &LARGE_MAZE_DIVERSE_GR,
];

/// Why a maze map is refused: the rules Gymnasium-Robotics' `Maze.make_maze` and `MazeEnv.reset`
/// rely on (and assert, or hang without).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum MazeMapError {
    #[error("maze_map has no cells: give a list of rows, e.g. [[1, 1, 1], [1, 0, 1], [1, 1, 1]]")]
    Empty,
    #[error(
        "maze_map row {row} has {got} cells but row 0 has {expected}: a maze map is rectangular"
    )]
    Ragged {
        row: usize,
        expected: usize,
        got: usize,
    },
    #[error(
        "maze_map has no free cell: every cell is 1 (a wall); mark free cells 0, \"r\", \"g\" or \"c\""
    )]
    NoFreeCell,
    #[error(
        "maze_map leaves no {kind} cell (Gymnasium asserts there is one): with \"{named}\" cells \
         and no \"c\" cell, {kind}s are drawn from the 0 cells, and this map has none; add a 0, \
         \"{missing}\" or \"c\" cell"
    )]
    NoLocation {
        kind: &'static str,
        named: &'static str,
        missing: &'static str,
    },
    #[error(
        "maze_map's only start cell ({row}, {col}) is also a goal cell: Gymnasium draws starts \
         until one is more than half a cell from the goal, which would never end for a goal drawn \
         there; add another \"r\" or \"c\" cell, or make ({row}, {col}) \"r\""
    )]
    OnlyStartIsGoal { row: usize, col: usize },
}

/// A map placed in the world: cell centres, goal and reset locations, wall geometry.
#[derive(Clone, Debug, PartialEq)]
pub struct Maze {
    cells: Vec<Vec<Cell>>,
    scaling: f64,
    height: f64,
    x_map_center: f64,
    y_map_center: f64,
    goal_locations: Vec<[f64; 2]>,
    reset_locations: Vec<[f64; 2]>,
}

impl Maze {
    /// `Maze.make_maze`'s bookkeeping: walls are `Cell::Wall`; goal and reset locations are the
    /// `G` / `R` cells plus the `C` cells, in row-major order; when a map names none of a kind,
    /// every empty cell is one (exactly the fallbacks of `make_maze`). Maps Gymnasium would
    /// refuse, fail on or hang with are errors ([`MazeMapError`]).
    pub fn new(cells: Vec<Vec<Cell>>, scaling: f64, height: f64) -> Result<Self, MazeMapError> {
        let rows = cells.len();
        let cols = cells.first().map_or(0, |row| row.len());
        if cols == 0 {
            return Err(MazeMapError::Empty);
        }
        if let Some((row, cells)) = cells.iter().enumerate().find(|(_, r)| r.len() != cols) {
            return Err(MazeMapError::Ragged {
                row,
                expected: cols,
                got: cells.len(),
            });
        }
        let mut maze = Self {
            cells,
            scaling,
            height,
            x_map_center: cols as f64 / 2.0 * scaling,
            y_map_center: rows as f64 / 2.0 * scaling,
            goal_locations: Vec::new(),
            reset_locations: Vec::new(),
        };
        let mut empty = Vec::new();
        let mut combined = Vec::new();
        for (i, row) in maze.cells.iter().enumerate() {
            for (j, &cell) in row.iter().enumerate() {
                let xy = maze.cell_xy(i, j);
                match cell {
                    Cell::Wall => {}
                    Cell::Reset => maze.reset_locations.push(xy),
                    Cell::Goal => maze.goal_locations.push(xy),
                    Cell::Combined => combined.push(xy),
                    Cell::Empty => empty.push(xy),
                }
            }
        }
        let no_goal = maze.goal_locations.is_empty();
        let no_reset = maze.reset_locations.is_empty();
        if no_goal && no_reset && combined.is_empty() {
            if empty.is_empty() {
                return Err(MazeMapError::NoFreeCell);
            }
            combined = empty;
        } else if no_reset && combined.is_empty() {
            maze.reset_locations = empty;
        } else if no_goal && combined.is_empty() {
            maze.goal_locations = empty;
        }
        maze.goal_locations.extend_from_slice(&combined);
        maze.reset_locations.extend_from_slice(&combined);
        for (kind, named, missing, locations) in [
            ("goal", "r", "g", &maze.goal_locations),
            ("start", "g", "r", &maze.reset_locations),
        ] {
            if locations.is_empty() {
                return Err(MazeMapError::NoLocation {
                    kind,
                    named,
                    missing,
                });
            }
        }
        if let [only] = maze.reset_locations[..]
            && maze.goal_locations.contains(&only)
        {
            let (row, col) = maze.xy_cell(only).expect("a cell centre is inside the map");
            return Err(MazeMapError::OnlyStartIsGoal { row, col });
        }
        Ok(maze)
    }

    /// Rows from the top (+y) down.
    pub fn cells(&self) -> &[Vec<Cell>] {
        &self.cells
    }

    /// World units per cell (`maze_size_scaling`).
    pub fn scaling(&self) -> f64 {
        self.scaling
    }

    /// Centre of cell `(row, col)` (`cell_rowcol_to_xy`).
    pub fn cell_xy(&self, row: usize, col: usize) -> [f64; 2] {
        [
            (col as f64 + 0.5) * self.scaling - self.x_map_center,
            self.y_map_center - (row as f64 + 0.5) * self.scaling,
        ]
    }

    /// The cell holding a world point (`cell_xy_to_rowcol`); `None` outside the map.
    pub fn xy_cell(&self, xy: [f64; 2]) -> Option<(usize, usize)> {
        let row = ((self.y_map_center - xy[1]) / self.scaling).floor();
        let col = ((xy[0] + self.x_map_center) / self.scaling).floor();
        let inside = |v: f64, n: usize| v >= 0.0 && v < n as f64;
        let rows = self.cells.len();
        let cols = self.cells.first().map_or(0, |r| r.len());
        (inside(row, rows) && inside(col, cols)).then_some((row as usize, col as usize))
    }

    pub fn cell(&self, row: usize, col: usize) -> Cell {
        self.cells[row][col]
    }

    /// Centres of the cells goals are drawn from (`unique_goal_locations`).
    pub fn goal_locations(&self) -> &[[f64; 2]] {
        &self.goal_locations
    }

    /// Centres of the cells the agent may start in (`unique_reset_locations`).
    pub fn reset_locations(&self) -> &[[f64; 2]] {
        &self.reset_locations
    }

    /// Every wall cell as a world rectangle `[x_min, y_min, x_max, y_max]`, row-major.
    pub fn wall_rectangles(&self) -> Vec<[f64; 4]> {
        let half = 0.5 * self.scaling;
        let mut walls = Vec::new();
        for (i, row) in self.cells.iter().enumerate() {
            for (j, &cell) in row.iter().enumerate() {
                if cell == Cell::Wall {
                    let [x, y] = self.cell_xy(i, j);
                    walls.push([x - half, y - half, x + half, y + half]);
                }
            }
        }
        walls
    }

    /// z of the target site (half the scaled wall height).
    pub fn target_height(&self) -> f64 {
        self.height / 2.0 * self.scaling
    }

    /// The elements `make_maze` appends to `<worldbody>`: one box geom per wall cell (row-major),
    /// then the visual `target` site. Numbers are written in Rust's shortest round-trip form, so
    /// MuJoCo parses the same doubles as from Python's `repr`.
    pub fn worldbody_xml(&self) -> String {
        let half = 0.5 * self.scaling;
        let z = self.height / 2.0 * self.scaling;
        let mut xml = String::new();
        for (i, row) in self.cells.iter().enumerate() {
            for (j, &cell) in row.iter().enumerate() {
                if cell == Cell::Wall {
                    let [x, y] = self.cell_xy(i, j);
                    writeln!(
                        xml,
                        r#"<geom name="block_{i}_{j}" pos="{x} {y} {z}" size="{half} {half} {z}" type="box" material="" contype="1" conaffinity="1" rgba="0.7 0.5 0.3 1.0" />"#
                    )
                    .expect("writing to a String cannot fail");
                }
            }
        }
        let radius = 0.2 * self.scaling;
        writeln!(
            xml,
            r#"<site name="target" pos="0 0 {z}" size="{radius}" rgba="1 0 0 0.7" type="sphere" />"#
        )
        .expect("writing to a String cannot fail");
        xml
    }

    /// The robot's MJCF with the maze appended to its `<worldbody>` (where `ElementTree`'s
    /// `SubElement` puts it: after the robot's bodies, so the walls follow the floor among the
    /// world body's geoms). `None` if the text has no single `</worldbody>`.
    pub fn model_xml(&self, robot_xml: &str) -> Option<String> {
        const CLOSE: &str = "</worldbody>";
        let at = robot_xml.find(CLOSE)?;
        if robot_xml[at + CLOSE.len()..].contains(CLOSE) {
            return None;
        }
        let mut xml = String::with_capacity(robot_xml.len() + 4096);
        xml.push_str(&robot_xml[..at]);
        xml.push_str(&self.worldbody_xml());
        xml.push_str(&robot_xml[at..]);
        Some(xml)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn u_maze_cells_and_locations_match_the_python_maze() {
        let maze = Maze::new(U_MAZE.grid(), 4.0, 0.5).unwrap();
        // Python: Maze.make_maze(ant.xml, U_MAZE, 4, 0.5); every empty cell is combined.
        assert_eq!(maze.cell_xy(1, 1), [-4.0, 4.0]);
        assert_eq!(maze.cell_xy(3, 3), [4.0, -4.0]);
        let expected = [
            [-4.0, 4.0],
            [0.0, 4.0],
            [4.0, 4.0],
            [4.0, 0.0],
            [-4.0, -4.0],
            [0.0, -4.0],
            [4.0, -4.0],
        ];
        assert_eq!(maze.goal_locations(), &expected);
        assert_eq!(maze.reset_locations(), &expected);
        assert_eq!(maze.xy_cell([-4.9, 5.9]), Some((1, 1)));
        assert_eq!(maze.xy_cell([10.1, 0.0]), None);
        assert_eq!(maze.target_height(), 1.0);
        let walls = maze.wall_rectangles();
        assert_eq!(walls.len(), 25 - expected.len());
        assert_eq!(walls[0], [-10.0, 6.0, -6.0, 10.0]);
        // The wall inside the U, cell (2, 1).
        assert!(walls.contains(&[-6.0, -2.0, -2.0, 2.0]));
        // No wall covers a free cell's centre.
        for [x, y] in expected {
            assert!(
                walls
                    .iter()
                    .all(|w| !(w[0] < x && x < w[2] && w[1] < y && y < w[3]))
            );
        }
    }

    #[test]
    fn diverse_maps_keep_goal_and_reset_cells_apart() {
        let maze = Maze::new(MEDIUM_MAZE_DIVERSE_G.grid(), 4.0, 0.5).unwrap();
        assert_eq!(maze.reset_locations(), &[maze.cell_xy(1, 1)]);
        assert_eq!(
            maze.goal_locations(),
            &[maze.cell_xy(2, 6), maze.cell_xy(5, 1), maze.cell_xy(6, 5)]
        );
        let gr = Maze::new(LARGE_MAZE_DIVERSE_GR.grid(), 4.0, 0.5).unwrap();
        assert_eq!(gr.goal_locations(), gr.reset_locations());
        assert_eq!(gr.goal_locations().len(), 8);
    }

    #[test]
    fn maps_are_rectangular_and_walled() {
        for map in MAPS {
            let cols = map.cells[0].len();
            for row in map.cells {
                assert_eq!(row.len(), cols, "{}", map.name);
                assert_eq!((row[0], row[cols - 1]), (Cell::Wall, Cell::Wall));
            }
            assert!(
                map.cells[0].iter().all(|&c| c == Cell::Wall),
                "{}",
                map.name
            );
        }
    }

    #[test]
    fn walls_are_inserted_before_the_end_of_worldbody() {
        let maze = Maze::new(U_MAZE.grid(), 4.0, 0.5).unwrap();
        let xml = maze
            .model_xml("<mujoco><worldbody><body/></worldbody></mujoco>")
            .unwrap();
        assert!(xml.starts_with(
            "<mujoco><worldbody><body/><geom name=\"block_0_0\" pos=\"-8 8 1\" size=\"2 2 1\""
        ));
        assert!(xml.ends_with("type=\"sphere\" />\n</worldbody></mujoco>"));
        assert_eq!(xml.matches("<geom").count(), 18);
        assert!(maze.model_xml("<mujoco/>").is_none());
    }

    #[test]
    fn maps_gymnasium_would_refuse_are_errors_naming_the_rule() {
        let new = |cells: Vec<Vec<Cell>>| Maze::new(cells, 1.0, 0.4);
        assert_eq!(new(vec![]), Err(MazeMapError::Empty));
        assert_eq!(new(vec![vec![]]), Err(MazeMapError::Empty));
        assert_eq!(
            new(vec![vec![W, W, W], vec![W, O]]),
            Err(MazeMapError::Ragged {
                row: 1,
                expected: 3,
                got: 2
            })
        );
        assert_eq!(
            new(vec![vec![W, W], vec![W, W]]),
            Err(MazeMapError::NoFreeCell)
        );
        // Starts named, no goal cell and no 0 cell to draw goals from.
        let no_goal = new(vec![vec![W, W, W], vec![W, R, W]]).unwrap_err();
        assert!(no_goal.to_string().contains("no goal cell"), "{no_goal}");
        let no_start = new(vec![vec![W, G, G, W]]).unwrap_err();
        assert!(no_start.to_string().contains("no start cell"), "{no_start}");
        // Python's generate_reset_pos would loop forever for a goal drawn in the only start.
        assert_eq!(
            new(vec![vec![W, C, G, W]]),
            Err(MazeMapError::OnlyStartIsGoal { row: 0, col: 1 })
        );
        // A fixed start with goals among the 0 cells, and a single "c" next to another start.
        let fixed = new(vec![vec![W, R, O, O, W]]).unwrap();
        assert_eq!(fixed.reset_locations(), &[fixed.cell_xy(0, 1)]);
        assert_eq!(
            fixed.goal_locations(),
            &[fixed.cell_xy(0, 2), fixed.cell_xy(0, 3)]
        );
        let mixed = new(vec![vec![W, C, R, O, W]]).unwrap();
        assert_eq!(mixed.goal_locations(), &[mixed.cell_xy(0, 1)]);
        assert_eq!(
            mixed.reset_locations(),
            &[mixed.cell_xy(0, 2), mixed.cell_xy(0, 1)]
        );
        for error in [MazeMapError::Empty, MazeMapError::NoFreeCell] {
            assert!(error.to_string().starts_with("maze_map"), "{error}");
        }
    }
}
