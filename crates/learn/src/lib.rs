//! Learning: the neural-network core, DDPG, observation normalisers and the HER replay buffer.
//!
//! Boundary: this crate sees environments only through `dynagoal_core` (specs, the pure goal
//! reward, the `GoalEnv` trait). It never links MuJoCo.

pub mod ddpg;
pub mod nn;
pub mod normalizer;
pub mod replay;
