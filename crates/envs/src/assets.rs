//! Where the third-party models live: fetched by `scripts/setup.sh` into `.deps/assets`, never
//! committed. The directory is found at run time from `DYNAGOAL_ASSETS_DIR`, falling back to the
//! path Cargo was configured with at build time.

use std::path::{Path, PathBuf};

/// The command that fetches the assets, named in every error about them.
pub const SETUP_COMMAND: &str = "scripts/setup.sh";

#[derive(Clone, Debug)]
pub struct AssetDir {
    root: PathBuf,
}

impl AssetDir {
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    /// `DYNAGOAL_ASSETS_DIR` at run time, else the one set in `.cargo/config.toml` at build time.
    pub fn locate() -> Self {
        let root = std::env::var_os("DYNAGOAL_ASSETS_DIR")
            .map(PathBuf::from)
            .or_else(|| option_env!("DYNAGOAL_ASSETS_DIR").map(PathBuf::from))
            .unwrap_or_else(|| PathBuf::from(".deps/assets"));
        Self { root }
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn fetch_model(&self, file: &str) -> Result<PathBuf, String> {
        let path = self.root.join("fetch").join(file);
        if path.is_file() {
            Ok(path)
        } else {
            Err(format!(
                "the Fetch model {} is missing; run {SETUP_COMMAND} (or any ./dynagoal command) to fetch the \
                 gymnasium-robotics 1.4.2 assets, or point DYNAGOAL_ASSETS_DIR at them",
                path.display()
            ))
        }
    }

    /// Gymnasium's Ant model (`gymnasium/envs/mujoco/assets/ant.xml`), the AntMaze robot.
    pub fn ant_model(&self) -> Result<PathBuf, String> {
        let path = self.root.join("ant").join("ant.xml");
        if path.is_file() {
            Ok(path)
        } else {
            Err(format!(
                "the Ant model {} is missing; run {SETUP_COMMAND} (or any ./dynagoal command) to fetch it \
                 from the gymnasium 1.4.0 wheel, or point DYNAGOAL_ASSETS_DIR at the assets",
                path.display()
            ))
        }
    }

    /// Gymnasium-Robotics' point mass (`gymnasium_robotics/envs/assets/point/point.xml`), the
    /// PointMaze robot.
    pub fn point_model(&self) -> Result<PathBuf, String> {
        let path = self.root.join("point").join("point.xml");
        if path.is_file() {
            Ok(path)
        } else {
            Err(format!(
                "the PointMaze model {} is missing; run {SETUP_COMMAND} (or any ./dynagoal command) to \
                 fetch it from the gymnasium-robotics 1.4.2 wheel, or point DYNAGOAL_ASSETS_DIR at the assets",
                path.display()
            ))
        }
    }
}
