pub mod bench;
pub mod env;
pub mod train;
pub mod plot;
pub mod report;
pub mod sweep;
