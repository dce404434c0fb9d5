//! The one place that speaks safetensors: named little-endian f32/f64 vectors plus a string map
//! of metadata, as policies and checkpoints store them. Reading never panics on bad bytes; every
//! problem comes back as a message for the caller's "corrupt file" error.

use crate::policy::write_atomically;
use safetensors::tensor::{Dtype, TensorView};
use std::collections::HashMap;
use std::path::Path;

/// Collects tensors and metadata, then writes them atomically.
#[derive(Default)]
pub struct TensorWriter {
    tensors: Vec<(String, Dtype, Vec<u8>)>,
    metadata: HashMap<String, String>,
}

impl TensorWriter {
    pub fn f32s(&mut self, name: impl Into<String>, values: &[f32]) {
        let bytes = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.tensors.push((name.into(), Dtype::F32, bytes));
    }

    pub fn f64s(&mut self, name: impl Into<String>, values: &[f64]) {
        let bytes = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.tensors.push((name.into(), Dtype::F64, bytes));
    }

    pub fn meta(&mut self, key: &str, value: impl Into<String>) {
        self.metadata.insert(key.to_string(), value.into());
    }

    /// Serialises and writes to `path` (temp file, fsync, rename).
    pub fn write(self, path: &Path) -> std::io::Result<()> {
        let views: Vec<(String, TensorView<'_>)> = self
            .tensors
            .iter()
            .map(|(name, dtype, bytes)| {
                let width = if *dtype == Dtype::F32 { 4 } else { 8 };
                let view = TensorView::new(*dtype, vec![bytes.len() / width], bytes)
                    .expect("the shape is the byte length over the width");
                (name.clone(), view)
            })
            .collect();
        let bytes = safetensors::serialize(views, Some(self.metadata))
            .map_err(|e| std::io::Error::other(e.to_string()))?;
        write_atomically(path, &bytes)
    }
}

/// A parsed file: look tensors and metadata up by name.
pub struct TensorReader<'a> {
    tensors: safetensors::SafeTensors<'a>,
    metadata: HashMap<String, String>,
}

impl<'a> TensorReader<'a> {
    pub fn parse(bytes: &'a [u8]) -> Result<Self, String> {
        let (_, header) =
            safetensors::SafeTensors::read_metadata(bytes).map_err(|e| e.to_string())?;
        let tensors = safetensors::SafeTensors::deserialize(bytes).map_err(|e| e.to_string())?;
        let metadata = header.metadata().clone().ok_or("no metadata")?;
        Ok(Self { tensors, metadata })
    }

    pub fn meta(&self, key: &str) -> Result<&str, String> {
        self.metadata
            .get(key)
            .map(String::as_str)
            .ok_or_else(|| format!("metadata has no {key}"))
    }

    fn bytes(&self, name: &str, dtype: Dtype) -> Result<&[u8], String> {
        let view = self
            .tensors
            .tensor(name)
            .map_err(|_| format!("no tensor {name}"))?;
        if view.dtype() != dtype {
            return Err(format!(
                "tensor {name} has dtype {:?}, expected {dtype:?}",
                view.dtype()
            ));
        }
        Ok(view.data())
    }

    pub fn f32s(&self, name: &str) -> Result<Vec<f32>, String> {
        let bytes = self.bytes(name, Dtype::F32)?;
        Ok(bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }

    pub fn f64s(&self, name: &str) -> Result<Vec<f64>, String> {
        let bytes = self.bytes(name, Dtype::F64)?;
        Ok(bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect())
    }
}
