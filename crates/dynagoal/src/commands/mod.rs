pub mod bench;
pub mod env;
pub mod plot;
pub mod report;
pub mod sweep;
pub mod train;
