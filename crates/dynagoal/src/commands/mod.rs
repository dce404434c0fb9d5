pub mod bench;
pub mod env;
pub mod eval;
pub mod plot;
pub mod render;
pub mod report;
pub mod sweep;
pub mod train;
