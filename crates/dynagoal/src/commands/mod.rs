pub mod bench;
pub mod env;
