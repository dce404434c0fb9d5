//! Gymnasium's environment keyword arguments (`gym.make(id, maze_map=..., ...)`) as one typed
//! value: given on the command line as JSON (`--env-kwargs`), in a config file as an `[env]`
//! table, and saved in every run's resolved config, so that a resumed, evaluated or swept run
//! rebuilds the same environment.
//!
//! This is vocabulary only: which keys an env takes and which maps it accepts is checked where
//! the env is built (`dynagoal_envs::make_with`), with errors naming the key and the rule.

use serde::de::{self, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;

/// The keyword arguments of a Gymnasium `make` call; `None` keeps the registered value.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvKwargs {
    /// Mazes only: rows from the top (+y) down, of `1` (wall), `0` (free), `"r"` (a start
    /// cell), `"g"` (a goal cell), `"c"` (both), as Gymnasium-Robotics' `maze_map`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub maze_map: Option<Vec<Vec<MazeCell>>>,
    /// Mazes only (registered: true): when false, an episode terminates at the goal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub continuing_task: Option<bool>,
    /// Mazes only (registered: false): with `continuing_task`, a reached goal is replaced.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reset_target: Option<bool>,
    /// Mazes and Fetch tasks: `"sparse"` or `"dense"` (registered: the id's; `...Dense` ids are
    /// dense).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reward_type: Option<RewardType>,
    /// Every env: the `TimeLimit` (registered: the id's episode length).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_episode_steps: Option<usize>,
    /// `AntMaze_*-v5` only, forwarded to Gymnasium's Ant-v5 (registered: true): whether the
    /// observation ends with the 78 clipped contact forces (false: 27 values, as v4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub include_cfrc_ext_in_observation: Option<bool>,
    /// `AntMaze_*-v5` only, forwarded to Gymnasium's Ant-v5 (registered: 5): MuJoCo steps per
    /// env step, so `dt = frame_skip x 0.01 s`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_skip: Option<usize>,
    /// AntMaze only, and dynagoal's extension, not a Gymnasium kwarg (registered: false): end
    /// the episode (`terminated`) once the Ant's torso is upside down. Gymnasium-Robotics'
    /// AntMaze discards Ant-v5's own `terminate_when_unhealthy`, so a flipped Ant spends the rest
    /// of its episode on its back; Gymnasium's `AntMaze` rejects this key.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub terminate_when_flipped: Option<bool>,
}

impl EnvKwargs {
    /// Whether every key is left at the registered value.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }

    /// The keys that are set, in declaration order (for error messages).
    pub fn keys(&self) -> Vec<&'static str> {
        let mut keys = Vec::new();
        if self.maze_map.is_some() {
            keys.push("maze_map");
        }
        if self.continuing_task.is_some() {
            keys.push("continuing_task");
        }
        if self.reset_target.is_some() {
            keys.push("reset_target");
        }
        if self.reward_type.is_some() {
            keys.push("reward_type");
        }
        if self.max_episode_steps.is_some() {
            keys.push("max_episode_steps");
        }
        if self.include_cfrc_ext_in_observation.is_some() {
            keys.push("include_cfrc_ext_in_observation");
        }
        if self.frame_skip.is_some() {
            keys.push("frame_skip");
        }
        if self.terminate_when_flipped.is_some() {
            keys.push("terminate_when_flipped");
        }
        keys
    }

    /// `self` with every key `overlay` sets replaced by the overlay's value.
    pub fn overlaid_with(&self, overlay: &EnvKwargs) -> EnvKwargs {
        EnvKwargs {
            maze_map: overlay.maze_map.clone().or_else(|| self.maze_map.clone()),
            continuing_task: overlay.continuing_task.or(self.continuing_task),
            reset_target: overlay.reset_target.or(self.reset_target),
            reward_type: overlay.reward_type.or(self.reward_type),
            max_episode_steps: overlay.max_episode_steps.or(self.max_episode_steps),
            include_cfrc_ext_in_observation: overlay
                .include_cfrc_ext_in_observation
                .or(self.include_cfrc_ext_in_observation),
            frame_skip: overlay.frame_skip.or(self.frame_skip),
            terminate_when_flipped: overlay
                .terminate_when_flipped
                .or(self.terminate_when_flipped),
        }
    }
}

/// Gymnasium's `reward_type` strings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RewardType {
    Sparse,
    Dense,
}

/// One cell of a maze map, written as Gymnasium-Robotics writes it (`maps.py`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MazeCell {
    /// `1`: an unmovable block.
    Wall,
    /// `0`: free space; a goal or start cell only when the map names none of that kind.
    Empty,
    /// `"r"`: where the agent may start.
    Reset,
    /// `"g"`: where goals may be.
    Goal,
    /// `"c"`: both.
    Combined,
}

const CELL_RULE: &str =
    r#"a maze_map cell is 1 (wall), 0 (free), "r" (start), "g" (goal) or "c" (both)"#;

impl Serialize for MazeCell {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self {
            MazeCell::Wall => serializer.serialize_i64(1),
            MazeCell::Empty => serializer.serialize_i64(0),
            MazeCell::Reset => serializer.serialize_str("r"),
            MazeCell::Goal => serializer.serialize_str("g"),
            MazeCell::Combined => serializer.serialize_str("c"),
        }
    }
}

impl<'de> Deserialize<'de> for MazeCell {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct CellVisitor;

        impl Visitor<'_> for CellVisitor {
            type Value = MazeCell;

            fn expecting(&self, formatter: &mut fmt::Formatter) -> fmt::Result {
                formatter.write_str(CELL_RULE)
            }

            fn visit_i64<E: de::Error>(self, value: i64) -> Result<MazeCell, E> {
                match value {
                    1 => Ok(MazeCell::Wall),
                    0 => Ok(MazeCell::Empty),
                    other => Err(E::custom(format!("{other} is not a cell: {CELL_RULE}"))),
                }
            }

            fn visit_u64<E: de::Error>(self, value: u64) -> Result<MazeCell, E> {
                self.visit_i64(i64::try_from(value).unwrap_or(i64::MAX))
            }

            fn visit_str<E: de::Error>(self, value: &str) -> Result<MazeCell, E> {
                // Gymnasium compares with the lowercase strings only; "R" would silently be
                // neither a wall nor a sampled cell there, so it is an error here.
                match value {
                    "r" => Ok(MazeCell::Reset),
                    "g" => Ok(MazeCell::Goal),
                    "c" => Ok(MazeCell::Combined),
                    other => Err(E::custom(format!("{other:?} is not a cell: {CELL_RULE}"))),
                }
            }
        }

        deserializer.deserialize_any(CellVisitor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_read_and_write_as_gymnasium_writes_them() {
        let cells: Vec<MazeCell> = serde_json::from_str(r#"[1, 0, "r", "g", "c"]"#).unwrap();
        assert_eq!(
            cells,
            [
                MazeCell::Wall,
                MazeCell::Empty,
                MazeCell::Reset,
                MazeCell::Goal,
                MazeCell::Combined
            ]
        );
        assert_eq!(
            serde_json::to_string(&cells).unwrap(),
            r#"[1,0,"r","g","c"]"#
        );
        for bad in ["2", r#""R""#, "true", "0.5"] {
            let error = serde_json::from_str::<MazeCell>(bad)
                .unwrap_err()
                .to_string();
            assert!(
                error.contains("a maze_map cell is 1 (wall)"),
                "{bad}: {error}"
            );
        }
    }

    #[test]
    fn unknown_keys_are_named_and_overlays_replace_set_keys() {
        let error = serde_json::from_str::<EnvKwargs>(r#"{"maze_mpa": []}"#)
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("maze_mpa") && error.contains("maze_map"),
            "{error}"
        );
        let base: EnvKwargs =
            serde_json::from_str(r#"{"reward_type": "dense", "max_episode_steps": 10}"#).unwrap();
        let overlay = EnvKwargs {
            max_episode_steps: Some(20),
            ..EnvKwargs::default()
        };
        let both = base.overlaid_with(&overlay);
        assert_eq!(both.reward_type, Some(RewardType::Dense));
        assert_eq!(both.max_episode_steps, Some(20));
        assert_eq!(both.keys(), ["reward_type", "max_episode_steps"]);
        assert!(EnvKwargs::default().is_empty() && !both.is_empty());
    }
}
