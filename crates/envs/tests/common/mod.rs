//! Shared by the golden-trajectory tests: fixture loading and comparison.

use serde::de::DeserializeOwned;
use std::path::PathBuf;

/// Every `*.json` fixture in `tests/<dir>`, sorted by name, parsed as `T`.
pub fn fixtures<T: DeserializeOwned>(dir: &str) -> Vec<(PathBuf, T)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join(dir);
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .map(|entry| entry.unwrap().path())
        .filter(|path| path.extension().is_some_and(|ext| ext == "json"))
        .collect();
    paths.sort();
    paths
        .into_iter()
        .map(|path| {
            let text = std::fs::read_to_string(&path).unwrap();
            let fixture =
                serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            (path, fixture)
        })
        .collect()
}

/// Largest |a - b| over two equally long vectors.
pub fn max_abs_difference(a: &[f64], b: &[f64], context: &str) -> f64 {
    assert_eq!(a.len(), b.len(), "{context}: length");
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}
