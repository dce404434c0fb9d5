//! Maze maps and geometry, after gymnasium-robotics 1.4.2 `envs/maze/maps.py` and the `Maze`
//! class of `envs/maze/maze_v4.py`.
//!
//! Maps are data ([`MazeMap`] consts, one per registered AntMaze map). [`Maze`] turns a map into
//! world coordinates (cell `(i, j)` -> `x = (j + 0.5) s - W s / 2`, `y = H s / 2 - (i + 0.5) s` for
//! scaling `s`, width `W` and height `H` in cells), the lists of goal and reset cell centres, and
//! the MJCF text of the walls that `Maze.make_maze` appends to the robot's `<worldbody>`.

use std::fmt::Write as _;

/// One maze cell (`maps.py`: `1`, `0`, `R`, `G`, `C`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cell {
    /// `1`: an unmovable block.
    Wall,
    /// `0`: free space; a goal or reset cell only when the map names none of that kind.
    Empty,
    /// `R`: where the agent may start.
    Reset,
    /// `G`: where goals may be.
    Goal,
    /// `C`: both.
    Combined,
}

const W: Cell = Cell::Wall;
const O: Cell = Cell::Empty;
const R: Cell = Cell::Reset;
const G: Cell = Cell::Goal;
const C: Cell = Cell::Combined;

/// A registered maze: its Gymnasium name stem and the `max_episode_steps` it is registered with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MazeMap {
    /// The part of the id after `AntMaze_`, e.g. `UMaze` or `Medium_Diverse_G`.
    pub name: &'static str,
    /// Rows `i` from the top (+y) down, columns `j` from left (-x) to right.
    pub cells: &'static [&'static [Cell]],
    pub max_episode_steps: usize,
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
    max_episode_steps: 700,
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
    max_episode_steps: 700,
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
    max_episode_steps: 700,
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
    max_episode_steps: 700,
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
    max_episode_steps: 1000,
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
    max_episode_steps: 1000,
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
    max_episode_steps: 1000,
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
    max_episode_steps: 1000,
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
    max_episode_steps: 1000,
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
    max_episode_steps: 1000,
};

/// Every map registered as an AntMaze id, in `gymnasium_robotics/__init__.py` order.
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

/// A map placed in the world: cell centres, goal and reset locations, wall geometry.
#[derive(Clone, Debug, PartialEq)]
pub struct Maze {
    map: MazeMap,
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
    /// every empty cell is one (exactly the fallbacks of `make_maze`).
    pub fn new(map: &MazeMap, scaling: f64, height: f64) -> Self {
        let rows = map.cells.len();
        let cols = map.cells.first().map_or(0, |row| row.len());
        let mut maze = Self {
            map: *map,
            scaling,
            height,
            x_map_center: cols as f64 / 2.0 * scaling,
            y_map_center: rows as f64 / 2.0 * scaling,
            goal_locations: Vec::new(),
            reset_locations: Vec::new(),
        };
        let mut empty = Vec::new();
        let mut combined = Vec::new();
        for (i, row) in map.cells.iter().enumerate() {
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
            combined = empty;
        } else if no_reset && combined.is_empty() {
            maze.reset_locations = empty;
        } else if no_goal && combined.is_empty() {
            maze.goal_locations = empty;
        }
        maze.goal_locations.extend_from_slice(&combined);
        maze.reset_locations.extend_from_slice(&combined);
        maze
    }

    pub fn map(&self) -> &MazeMap {
        &self.map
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
        let rows = self.map.cells.len();
        let cols = self.map.cells.first().map_or(0, |r| r.len());
        (inside(row, rows) && inside(col, cols)).then_some((row as usize, col as usize))
    }

    pub fn cell(&self, row: usize, col: usize) -> Cell {
        self.map.cells[row][col]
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
        for (i, row) in self.map.cells.iter().enumerate() {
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
        for (i, row) in self.map.cells.iter().enumerate() {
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
        let maze = Maze::new(&U_MAZE, 4.0, 0.5);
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
        let maze = Maze::new(&MEDIUM_MAZE_DIVERSE_G, 4.0, 0.5);
        assert_eq!(maze.reset_locations(), &[maze.cell_xy(1, 1)]);
        assert_eq!(
            maze.goal_locations(),
            &[maze.cell_xy(2, 6), maze.cell_xy(5, 1), maze.cell_xy(6, 5)]
        );
        let gr = Maze::new(&LARGE_MAZE_DIVERSE_GR, 4.0, 0.5);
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
        let maze = Maze::new(&U_MAZE, 4.0, 0.5);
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
}
