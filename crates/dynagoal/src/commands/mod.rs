pub mod bench;
pub mod env;
pub mod plot;
pub mod report;
pub mod slurm;
pub mod sweep;
pub mod sweep_status;
pub mod train;
