//! What checkpoint checksums cost on a large replay buffer: the replay arrays of a full
//! 1e6-transition FetchPush buffer (142 MB) serialised with their CRC-32s, parsed and verified,
//! and the CRC-32 pass alone, beside writing the file (fsync included); and a whole save both
//! ways: serialised into one buffer then written, or streamed from the borrowed arrays (what
//! checkpoints do).
//! Run with `cargo bench -p dynagoal-learn --bench checkpoint`.

use dynagoal_learn::tensor_file::{TensorReader, TensorWriter};
use std::hint::black_box;
use std::time::Instant;

const REPETITIONS: usize = 5;
/// 20,000 episodes of 50 steps: observations 25 wide, goals 3, actions 4.
const SLOTS: usize = 20_000;
const STEPS: usize = 50;

fn median_ms(mut run: impl FnMut()) -> f64 {
    let mut times: Vec<f64> = (0..REPETITIONS)
        .map(|_| {
            let start = Instant::now();
            run();
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[REPETITIONS / 2]
}

fn writer<'a>(arrays: &'a [(&str, Vec<f32>)]) -> TensorWriter<'a> {
    let mut file = TensorWriter::default();
    for (name, values) in arrays {
        file.f32s(*name, values);
    }
    file.meta("format", "bench");
    file
}

fn main() {
    let values = |count: usize| -> Vec<f32> { (0..count).map(|i| (i % 1013) as f32).collect() };
    let arrays = [
        ("replay.observations", values(SLOTS * (STEPS + 1) * 25)),
        ("replay.achieved_goals", values(SLOTS * (STEPS + 1) * 3)),
        ("replay.desired_goals", values(SLOTS * STEPS * 3)),
        ("replay.actions", values(SLOTS * STEPS * 4)),
    ];
    let bytes = writer(&arrays).to_bytes().unwrap();
    let megabytes = bytes.len() as f64 / 1e6;
    let serialize = median_ms(|| {
        black_box(writer(black_box(&arrays)).to_bytes().unwrap());
    });
    let parse = median_ms(|| {
        let file = TensorReader::parse(black_box(&bytes)).unwrap();
        black_box(file.f32s("replay.observations").unwrap());
    });
    let checksum = median_ms(|| {
        black_box(crc32fast::hash(black_box(&bytes)));
    });
    let path =
        std::env::temp_dir().join(format!("dynagoal-bench-checkpoint-{}", std::process::id()));
    let write = median_ms(|| {
        dynagoal_learn::fs::write_atomically(&path, black_box(&bytes)).unwrap();
    });
    let buffered_save = median_ms(|| {
        let bytes = writer(black_box(&arrays)).to_bytes().unwrap();
        dynagoal_learn::fs::write_atomically(&path, &bytes).unwrap();
    });
    let streamed_save = median_ms(|| {
        let temporary = writer(black_box(&arrays)).write_temporary(&path).unwrap();
        std::fs::rename(temporary, &path).unwrap();
    });
    let _ = std::fs::remove_file(&path);
    println!("checkpoint of {megabytes:.0} MB (medians of {REPETITIONS}):");
    println!("  build tensors + checksums + serialise  {serialize:8.1} ms");
    println!("  parse + verify every checksum + read   {parse:8.1} ms");
    println!(
        "  CRC-32 of the whole file alone         {checksum:8.1} ms  ({:.1} GB/s)",
        megabytes / checksum
    );
    println!("  write to disk (temp, fsync, rename)    {write:8.1} ms");
    println!("  save, serialised to one buffer, written {buffered_save:8.1} ms");
    println!("  save, streamed from the borrowed arrays {streamed_save:8.1} ms");
    println!(
        "  checksum share: {:.0}% of a save (serialise + write), {:.0}% of a load",
        100.0 * checksum / (serialize + write),
        100.0 * checksum / parse
    );
}
