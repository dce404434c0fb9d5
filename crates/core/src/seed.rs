//! One seed derives every random stream of a run.
//!
//! Streams are named by a stable label and derived with ChaCha's stream id, so adding a new
//! stream never shifts an existing one, and the same label always gives the same numbers.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The root of every RNG in a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SeedTree {
    pub seed: u64,
}

impl SeedTree {
    pub fn new(seed: u64) -> Self {
        Self { seed }
    }

    /// An independent generator for the stream `label` (e.g. "exploration", "replay", "env/3").
    pub fn rng(&self, label: &str) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(fnv1a(label.as_bytes()));
        rng
    }

    /// A derived u64 seed, for things seeded by number (an env's `reset(seed)`).
    pub fn derive_seed(&self, label: &str) -> u64 {
        use rand::RngCore;
        self.rng(label).next_u64()
    }
}

/// FNV-1a: tiny, stable across platforms and Rust versions (unlike `DefaultHasher`).
fn fnv1a(bytes: &[u8]) -> u64 {
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    for &byte in bytes {
        hash ^= u64::from(byte);
        hash = hash.wrapping_mul(0x0100_0000_01b3);
    }
    hash
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngCore;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let tree = SeedTree::new(7);
        assert_eq!(tree.rng("a").next_u64(), tree.rng("a").next_u64());
        assert_ne!(tree.rng("a").next_u64(), tree.rng("b").next_u64());
        assert_ne!(
            SeedTree::new(8).rng("a").next_u64(),
            tree.rng("a").next_u64()
        );
    }
}
