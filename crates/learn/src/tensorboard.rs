//! A TensorBoard metric sink: one scalar per metric and epoch, at step = env steps, in the
//! TFRecord event-file format TensorBoard reads (`tensorboard --logdir runs/` shows every run
//! directory as a run). Hand-encoded protobuf, so no TensorFlow or protobuf dependency.
//!
//! A file is a sequence of records: `u64` length (little endian), masked CRC-32C of those 8
//! bytes, the payload (a serialised `tensorflow.Event`), masked CRC-32C of the payload.
//! A resumed run starts a new file whose first event is a `SessionLog` START at the checkpoint's
//! step: TensorBoard then drops the points an interrupted run wrote after that checkpoint, the
//! ones the resumed run writes again.

use crate::metrics::{EpochMetrics, MetricSink};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The prefix TensorBoard looks for in a log directory.
pub const EVENT_FILE_PREFIX: &str = "events.out.tfevents.";

pub struct TensorBoardSink {
    file: std::fs::File,
    path: PathBuf,
}

impl TensorBoardSink {
    /// Starts a new event file in `run_dir`. `resumed_at` is the env-step count of the checkpoint
    /// a resumed run continues from.
    pub fn create(run_dir: &Path, resumed_at: Option<u64>) -> std::io::Result<Self> {
        let now = unix_time_s();
        // Seconds and pid keep names unique and in creation order, which TensorBoard reads in.
        let path = run_dir.join(format!(
            "{EVENT_FILE_PREFIX}{:010}.dynagoal.{}",
            now as u64,
            std::process::id()
        ));
        let mut file = std::fs::File::create(&path)?;
        write_record(&mut file, &file_version_event(now))?;
        if let Some(env_steps) = resumed_at {
            // Points at steps >= this are purged from earlier files; the checkpoint's own
            // epoch row, logged at exactly its env steps, is kept.
            write_record(&mut file, &session_start_event(now, env_steps + 1))?;
        }
        file.flush()?;
        Ok(Self { file, path })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl MetricSink for TensorBoardSink {
    fn epoch(&mut self, metrics: &EpochMetrics) -> std::io::Result<()> {
        let event = scalar_event(unix_time_s(), metrics.env_steps, &scalars(metrics));
        write_record(&mut self.file, &event)?;
        self.file.flush()
    }
}

/// A serialised `Event` with a `Summary` of one `simple_value` per tag.
pub fn scalar_event(wall_time_s: f64, step: u64, scalars: &[(String, f64)]) -> Vec<u8> {
    let mut summary = Vec::new();
    for (tag, value) in scalars {
        let mut entry = length_delimited(1, tag.as_bytes());
        entry.push(SIMPLE_VALUE_TAG);
        entry.extend((*value as f32).to_le_bytes());
        summary.extend(length_delimited(1, &entry));
    }
    let mut event = event_header(wall_time_s, step);
    event.extend(length_delimited(5, &summary));
    event
}

/// The TensorBoard tags of a row: `section/name`, with the `ddf_` columns under `ddf/`.
pub fn scalars(metrics: &EpochMetrics) -> Vec<(String, f64)> {
    let mut scalars = vec![
        ("test/success_rate".to_string(), metrics.test_success),
        ("train/success_rate".to_string(), metrics.train_success),
    ];
    scalars.extend(
        metrics
            .statistics
            .iter()
            .map(|(name, value)| (format!("train/{name}"), *value)),
    );
    scalars.extend([
        ("time/epoch".to_string(), metrics.epoch as f64),
        ("time/wall_time_s".to_string(), metrics.wall_time_s),
        ("time/env_steps_per_s".to_string(), metrics.env_steps_per_s),
        ("env/sim_warnings".to_string(), metrics.sim_warnings as f64),
        ("time/collect_s".to_string(), metrics.phase_times.collect_s),
        ("time/update_s".to_string(), metrics.phase_times.update_s),
        (
            "time/evaluate_s".to_string(),
            metrics.phase_times.evaluate_s,
        ),
    ]);
    scalars.extend(metrics.extra.iter().map(|(name, value)| {
        let tag = match name.split_once('_') {
            Some((section, rest)) => format!("{section}/{rest}"),
            None => format!("curriculum/{name}"),
        };
        (tag, *value)
    }));
    scalars
}

const SESSION_LOG_START: u64 = 1;
/// `Summary.Value.simple_value`: field 2, wire type 5 (32-bit).
const SIMPLE_VALUE_TAG: u8 = (2 << 3) | 5;

fn unix_time_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |elapsed| elapsed.as_secs_f64())
}

/// `Event.wall_time` (field 1, double) and `Event.step` (field 2, int64; omitted when 0, as
/// protobuf writes defaults).
fn event_header(wall_time_s: f64, step: u64) -> Vec<u8> {
    let mut bytes = vec![(1 << 3) | 1];
    bytes.extend(wall_time_s.to_le_bytes());
    if step != 0 {
        bytes.extend(varint_field(2, step));
    }
    bytes
}

/// The first event of every file.
fn file_version_event(wall_time_s: f64) -> Vec<u8> {
    let mut event = event_header(wall_time_s, 0);
    event.extend(length_delimited(3, b"brain.Event:2"));
    event
}

/// Tells TensorBoard the run restarted at `step`: it drops earlier files' points from there on.
fn session_start_event(wall_time_s: f64, step: u64) -> Vec<u8> {
    let mut event = event_header(wall_time_s, step);
    event.extend(length_delimited(7, &varint_field(1, SESSION_LOG_START)));
    event
}

fn varint(mut value: u64, out: &mut Vec<u8>) {
    while value >= 0x80 {
        out.push((value as u8) | 0x80);
        value >>= 7;
    }
    out.push(value as u8);
}

fn varint_field(field: u64, value: u64) -> Vec<u8> {
    let mut bytes = Vec::new();
    varint(field << 3, &mut bytes);
    varint(value, &mut bytes);
    bytes
}

fn length_delimited(field: u64, payload: &[u8]) -> Vec<u8> {
    let mut bytes = Vec::new();
    varint((field << 3) | 2, &mut bytes);
    varint(payload.len() as u64, &mut bytes);
    bytes.extend_from_slice(payload);
    bytes
}

pub fn write_record(out: &mut impl Write, payload: &[u8]) -> std::io::Result<()> {
    let length = (payload.len() as u64).to_le_bytes();
    out.write_all(&length)?;
    out.write_all(&masked_crc32c(&length).to_le_bytes())?;
    out.write_all(payload)?;
    out.write_all(&masked_crc32c(payload).to_le_bytes())
}

/// TFRecord's checksum: CRC-32C (Castagnoli), rotated and offset so that a CRC of data holding
/// CRCs stays well distributed.
pub fn masked_crc32c(bytes: &[u8]) -> u32 {
    let crc = crc32c(bytes);
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

pub fn crc32c(bytes: &[u8]) -> u32 {
    const POLYNOMIAL: u32 = 0x82f6_3b78; // Castagnoli, reflected
    let mut crc = !0u32;
    for &byte in bytes {
        crc ^= u32::from(byte);
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ POLYNOMIAL
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_matches_the_standard_check_value() {
        // The CRC-32C catalogue check value for the ASCII digits 1-9.
        assert_eq!(crc32c(b"123456789"), 0xe306_9283);
        assert_eq!(crc32c(b""), 0);
    }

    fn hex(bytes: &[u8]) -> String {
        bytes.iter().map(|byte| format!("{byte:02x}")).collect()
    }

    /// Bytes from TensorBoard 2.20's own protobuf classes and `RecordWriter` for the same
    /// events (`event_pb2.Event(...).SerializeToString()`, wall_time 1765530000.25).
    #[test]
    fn events_and_records_are_byte_identical_to_tensorboards() {
        let wall_time = 1_765_530_000.25;
        let scalars = [
            ("test/success_rate".to_string(), 0.75),
            ("ddf/validation_accuracy".to_string(), 0.5625),
        ];
        let event = scalar_event(wall_time, 70_000, &scalars);
        assert_eq!(
            hex(&event),
            "0900001064f64eda4110f0a2042a3a0a180a11746573742f737563636573735f72617465150000403f\
             0a1e0a176464662f76616c69646174696f6e5f6163637572616379150000103f"
        );
        assert_eq!(
            hex(&session_start_event(wall_time, 70_001)),
            "0900001064f64eda4110f1a2043a020801"
        );
        assert_eq!(
            hex(&file_version_event(wall_time)),
            "0900001064f64eda411a0d627261696e2e4576656e743a32"
        );
        let mut record = Vec::new();
        write_record(&mut record, &event).unwrap();
        let record = hex(&record);
        assert!(record.starts_with("490000000000000036250ea3"), "{record}");
        assert!(record.ends_with("fa06464a"), "{record}");
    }

    /// Splits an event file into its payloads, checking every length and CRC.
    fn records(bytes: &[u8]) -> Vec<Vec<u8>> {
        let mut records = Vec::new();
        let mut rest = bytes;
        while !rest.is_empty() {
            let length = u64::from_le_bytes(rest[..8].try_into().unwrap()) as usize;
            assert_eq!(&rest[8..12], masked_crc32c(&rest[..8]).to_le_bytes());
            let payload = &rest[12..12 + length];
            let crc = &rest[12 + length..16 + length];
            assert_eq!(crc, masked_crc32c(payload).to_le_bytes());
            records.push(payload.to_vec());
            rest = &rest[16 + length..];
        }
        records
    }

    #[test]
    fn a_resumed_file_restarts_the_run_just_after_the_checkpoint() {
        let dir = std::env::temp_dir().join(format!("dynagoal-tb-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut sink = TensorBoardSink::create(&dir, Some(1200)).unwrap();
        let metrics = EpochMetrics {
            epoch: 3,
            env_steps: 1600,
            wall_time_s: 1.0,
            train_success: 0.5,
            test_success: 0.5,
            statistics: vec![
                ("critic_loss".into(), 0.0),
                ("actor_loss".into(), 0.0),
                ("mean_q".into(), 0.0),
            ],
            env_steps_per_s: 1.0,
            sim_warnings: 0,
            phase_times: Default::default(),
            extra: Vec::new(),
        };
        sink.epoch(&metrics).unwrap();
        let records = records(&std::fs::read(sink.path()).unwrap());
        assert_eq!(records.len(), 3);
        // Wall time is the 8 bytes after the first tag; the rest must match exactly.
        assert!(records[0].ends_with(b"brain.Event:2"));
        assert_eq!(records[1][9..], session_start_event(0.0, 1201)[9..]);
        assert_eq!(
            records[2][9..],
            scalar_event(0.0, 1600, &scalars(&metrics))[9..]
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn varints_follow_protobuf() {
        let mut bytes = Vec::new();
        varint(300, &mut bytes);
        assert_eq!(bytes, [0xac, 0x02]);
        assert_eq!(varint_field(2, 1), [0x10, 0x01]);
        assert_eq!(length_delimited(3, b"ab"), [0x1a, 0x02, b'a', b'b']);
    }

    #[test]
    fn ddf_columns_go_under_their_own_section() {
        let metrics = EpochMetrics {
            epoch: 1,
            env_steps: 10,
            wall_time_s: 0.5,
            train_success: 0.25,
            test_success: 0.75,
            statistics: vec![
                ("critic_loss".into(), 0.1),
                ("actor_loss".into(), -0.2),
                ("mean_q".into(), -1.0),
            ],
            env_steps_per_s: 20.0,
            sim_warnings: 0,
            phase_times: Default::default(),
            extra: vec![("ddf_validation_accuracy".into(), 0.5)],
        };
        let scalars = scalars(&metrics);
        assert!(scalars.contains(&("test/success_rate".to_string(), 0.75)));
        assert!(scalars.contains(&("ddf/validation_accuracy".to_string(), 0.5)));
    }
}
