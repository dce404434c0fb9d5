//! The one place that speaks safetensors: named little-endian f32/f64 vectors plus a string map
//! of metadata, as policies and checkpoints store them. Reading never panics on bad bytes; every
//! problem comes back as a message for the caller's "corrupt file" error.
//!
//! Integrity: every file written carries, in the metadata entry `checksums`, a CRC-32 of each
//! tensor (its name, dtype, shape and bytes) and one of the rest of the metadata; parsing checks
//! all of them, so a flipped or truncated byte anywhere is an error, never data. Files written
//! before checksums existed have no such entry: they parse as [`Integrity::Unchecked`] and the
//! caller decides (its format version says whether the entry is required). CRC-32 (`crc32fast`,
//! already in the dependency tree) was the fastest of crc32c, xxh3, blake3 and crc32fast on a
//! full replay buffer (docs/implementation-notes.md has the numbers); it detects every burst
//! error up to 32 bits and misses random damage with probability 2^-32, which is what a
//! corruption check needs (it is not a defence against a forger).

use crate::fs::{write_atomically, write_temporary_with};
use safetensors::tensor::{Dtype, TensorView};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// The metadata entry holding the checksums.
pub const CHECKSUMS_KEY: &str = "checksums";
const CHECKSUM_ALGORITHM: &str = "crc32";

/// Whether a parsed file's checksums were checked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Integrity {
    /// Every tensor and the metadata matched their checksums.
    Verified,
    /// The file has no checksums (written before they existed); nothing could be checked.
    Unchecked,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Checksums {
    algorithm: String,
    /// Of every metadata entry but this one, in key order.
    metadata: String,
    tensors: BTreeMap<String, String>,
}

fn hex(checksum: u32) -> String {
    format!("{checksum:08x}")
}

fn dtype_width(dtype: Dtype) -> usize {
    if dtype == Dtype::F32 { 4 } else { 8 }
}

fn dtype_name(dtype: Dtype) -> String {
    format!("{dtype:?}")
}

/// Each field is length-prefixed so that moving bytes between fields changes the checksum.
fn update_field(hasher: &mut crc32fast::Hasher, bytes: &[u8]) {
    hasher.update(&(bytes.len() as u64).to_le_bytes());
    hasher.update(bytes);
}

fn tensor_checksum(name: &str, dtype: Dtype, shape: &[usize], bytes: &[u8]) -> String {
    let mut hasher = crc32fast::Hasher::new();
    update_field(&mut hasher, name.as_bytes());
    update_field(&mut hasher, dtype_name(dtype).as_bytes());
    for &extent in shape {
        hasher.update(&(extent as u64).to_le_bytes());
    }
    update_field(&mut hasher, bytes);
    hex(hasher.finalize())
}

fn metadata_checksum(metadata: &HashMap<String, String>) -> String {
    let mut entries: Vec<(&String, &String)> = metadata
        .iter()
        .filter(|(key, _)| key.as_str() != CHECKSUMS_KEY)
        .collect();
    entries.sort();
    let mut hasher = crc32fast::Hasher::new();
    for (key, value) in entries {
        update_field(&mut hasher, key.as_bytes());
        update_field(&mut hasher, value.as_bytes());
    }
    hex(hasher.finalize())
}

/// Collects tensors and metadata, then writes them atomically. Tensors are borrowed where the
/// host is little-endian (the file's byte order): a checkpoint's replay arrays, hundreds of MB
/// for AntMaze, go from the buffer to the file without a copy.
#[derive(Default)]
pub struct TensorWriter<'a> {
    tensors: Vec<(String, Dtype, Cow<'a, [u8]>)>,
    metadata: HashMap<String, String>,
}

/// `values` as little-endian bytes: a view on little-endian hosts, a copy elsewhere.
fn little_endian_bytes<'a, T: bytemuck::Pod, const WIDTH: usize>(
    values: &'a [T],
    to_le_bytes: impl Fn(&T) -> [u8; WIDTH],
) -> Cow<'a, [u8]> {
    if cfg!(target_endian = "little") {
        Cow::Borrowed(bytemuck::cast_slice(values))
    } else {
        Cow::Owned(values.iter().flat_map(to_le_bytes).collect())
    }
}

impl<'a> TensorWriter<'a> {
    pub fn f32s(&mut self, name: impl Into<String>, values: &'a [f32]) {
        let bytes = little_endian_bytes(values, |v| v.to_le_bytes());
        self.tensors.push((name.into(), Dtype::F32, bytes));
    }

    pub fn f64s(&mut self, name: impl Into<String>, values: &'a [f64]) {
        let bytes = little_endian_bytes(values, |v| v.to_le_bytes());
        self.tensors.push((name.into(), Dtype::F64, bytes));
    }

    pub fn meta(&mut self, key: &str, value: impl Into<String>) {
        self.metadata.insert(key.to_string(), value.into());
    }

    /// Adds the checksums entry to the metadata.
    fn add_checksums(&mut self) -> std::io::Result<()> {
        let checksums = Checksums {
            algorithm: CHECKSUM_ALGORITHM.to_string(),
            metadata: metadata_checksum(&self.metadata),
            tensors: self
                .tensors
                .iter()
                .map(|(name, dtype, bytes)| {
                    let shape = [bytes.len() / dtype_width(*dtype)];
                    (name.clone(), tensor_checksum(name, *dtype, &shape, bytes))
                })
                .collect(),
        };
        self.metadata.insert(
            CHECKSUMS_KEY.to_string(),
            serde_json::to_string(&checksums).map_err(std::io::Error::other)?,
        );
        Ok(())
    }

    /// The tensors as safetensors views.
    fn views(&self) -> Vec<(String, TensorView<'_>)> {
        self.tensors
            .iter()
            .map(|(name, dtype, bytes)| {
                let view = TensorView::new(*dtype, vec![bytes.len() / dtype_width(*dtype)], bytes)
                    .expect("the shape is the byte length over the width");
                (name.clone(), view)
            })
            .collect()
    }

    /// The file's bytes, checksums included.
    pub fn to_bytes(mut self) -> std::io::Result<Vec<u8>> {
        self.add_checksums()?;
        safetensors::serialize(self.views(), Some(self.metadata.clone()))
            .map_err(|e| std::io::Error::other(e.to_string()))
    }

    /// Streams the file (checksums included) into `.<name>.tmp` beside `path`, fsynced, and
    /// returns that path for the caller to rename; on failure removes it. Nothing is copied into
    /// a whole-file buffer first.
    pub fn write_temporary(mut self, path: &Path) -> std::io::Result<PathBuf> {
        self.add_checksums()?;
        write_temporary_with(path, |temporary| {
            safetensors::serialize_to_file(self.views(), Some(self.metadata.clone()), temporary)
                .map_err(|e| std::io::Error::other(e.to_string()))
        })
    }

    /// Serialises and writes to `path` (temp file, fsync, rename).
    pub fn write(self, path: &Path) -> std::io::Result<()> {
        write_atomically(path, &self.to_bytes()?)
    }
}

/// A parsed file: look tensors and metadata up by name.
pub struct TensorReader<'a> {
    tensors: safetensors::SafeTensors<'a>,
    metadata: HashMap<String, String>,
    integrity: Integrity,
}

impl<'a> TensorReader<'a> {
    /// Parses and checks every checksum the file carries.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, String> {
        let (_, header) =
            safetensors::SafeTensors::read_metadata(bytes).map_err(|e| e.to_string())?;
        let tensors = safetensors::SafeTensors::deserialize(bytes).map_err(|e| e.to_string())?;
        let metadata = header.metadata().clone().ok_or("no metadata")?;
        let integrity = match metadata.get(CHECKSUMS_KEY) {
            None => Integrity::Unchecked,
            Some(text) => {
                verify(&tensors, &metadata, text)?;
                Integrity::Verified
            }
        };
        Ok(Self {
            tensors,
            metadata,
            integrity,
        })
    }

    pub fn integrity(&self) -> Integrity {
        self.integrity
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

/// Checks the metadata and every tensor against `checksums_text`; the file must hold exactly
/// the tensors it lists.
fn verify(
    tensors: &safetensors::SafeTensors<'_>,
    metadata: &HashMap<String, String>,
    checksums_text: &str,
) -> Result<(), String> {
    let checksums: Checksums = serde_json::from_str(checksums_text)
        .map_err(|e| format!("unreadable {CHECKSUMS_KEY} entry: {e}"))?;
    if checksums.algorithm != CHECKSUM_ALGORITHM {
        return Err(format!(
            "checksum algorithm {:?}, this build checks {CHECKSUM_ALGORITHM}",
            checksums.algorithm
        ));
    }
    if metadata_checksum(metadata) != checksums.metadata {
        return Err("the metadata does not match its checksum".into());
    }
    let names = tensors.names();
    if names.len() != checksums.tensors.len() {
        return Err(format!(
            "{} tensors, but checksums for {}",
            names.len(),
            checksums.tensors.len()
        ));
    }
    for (name, expected) in &checksums.tensors {
        let view = tensors
            .tensor(name)
            .map_err(|_| format!("no tensor {name}"))?;
        let actual = tensor_checksum(name, view.dtype(), view.shape(), view.data());
        if &actual != expected {
            return Err(format!("tensor {name} does not match its checksum"));
        }
    }
    Ok(())
}
