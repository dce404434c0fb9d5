//! Learning: the neural-network core, the agent seam and its backbones (DDPG, SAC, TQC),
//! observation normalisers, the HER replay buffer, the
//! goal-proposer seam and the training loop ([`train::train`]).
//!
//! Boundary: this crate sees environments only through `dynagoal_core` (specs, the pure goal
//! reward, the `GoalEnv` trait). It never links MuJoCo. Its `unsafe` lives in three leaf modules:
//! the GEMM call in `nn/matmul.rs`, the AMX tile kernel in `nn/amx.rs` and the AVX512-BF16
//! kernel in `nn/avx512_bf16.rs`.

#![deny(unsafe_code)]

pub mod agent;
pub mod checkpoint;
pub mod config;
pub mod coverage;
pub mod curriculum;
pub mod ddpg;
pub mod evaluation;
pub mod fs;
pub mod metrics;
pub mod nn;
pub mod normalizer;
pub mod policy;
pub mod progress;
pub mod registry;
pub mod replay;
pub mod sac;
pub mod state;
pub mod tensor_file;
pub mod tensorboard;
#[cfg(test)]
mod test_batch;
pub mod tqc;
pub mod train;
