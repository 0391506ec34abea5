//! The BLAKE3 of an input, taken from the bytes its replay reads.
//!
//! The manifest records each input's size and BLAKE3. Hashing a recording apart from its replay
//! reads it twice: from a network file system or from object storage that is twice the transfer,
//! and even from the page cache the second copy was a measurable share of a convert
//! (BENCHMARKS.md). So every read of the recording, by whichever reader, feeds the hash when it
//! goes on from where the hashed prefix ends; a replay reads a well-formed recording from its
//! start to its end in order, and only what it skipped or read out of order (a summary it
//! seeked to, chunks read by start time, the bytes after the end magic) is read again, at the
//! end, for the hash.

use std::sync::{Mutex, PoisonError};

/// The hash of a byte source's first `up_to` bytes; shared by the readers of one input.
#[derive(Default)]
pub struct PrefixHash {
    state: Mutex<Hashed>,
}

#[derive(Default)]
struct Hashed {
    hasher: blake3::Hasher,
    up_to: u64,
}

impl std::fmt::Debug for PrefixHash {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "PrefixHash(up to {})", self.up_to())
    }
}

impl PrefixHash {
    /// `bytes` were read at offset `start`: the part of them past the hashed prefix is hashed
    /// when they reach its end (a read from further on leaves a gap, and is not).
    pub fn feed(&self, start: u64, bytes: &[u8]) {
        let end = start + bytes.len() as u64;
        let mut hashed = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        if (start..end).contains(&hashed.up_to) {
            let from = (hashed.up_to - start) as usize;
            hashed.hasher.update(&bytes[from..]);
            hashed.up_to = end;
        }
    }

    /// Where the hashed prefix ends: the offset the next hashed byte must come from.
    pub fn up_to(&self) -> u64 {
        self.state
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .up_to
    }

    /// The size and hex BLAKE3 of the prefix hashed so far.
    pub fn finish(&self) -> (u64, String) {
        let hashed = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        (hashed.up_to, hashed.hasher.finalize().to_hex().to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(bytes: &[u8]) -> String {
        blake3::hash(bytes).to_hex().to_string()
    }

    #[test]
    fn reads_in_order_hash_the_whole() {
        let hash = PrefixHash::default();
        hash.feed(0, b"MCAP0\r\n");
        hash.feed(7, b"abc");
        assert_eq!(hash.finish(), (10, hex(b"MCAP0\r\nabc")));
    }

    #[test]
    fn a_read_ahead_of_the_prefix_is_left_out_and_an_overlapping_one_counts_once() {
        let hash = PrefixHash::default();
        hash.feed(0, b"0123");
        // The summary, seeked to: a gap, so not hashed.
        hash.feed(8, b"89");
        assert_eq!(hash.up_to(), 4);
        // Read again from 2: only "456" is new.
        hash.feed(2, b"23456");
        // A read entirely inside the prefix changes nothing.
        hash.feed(1, b"12");
        hash.feed(7, b"789");
        assert_eq!(hash.finish(), (10, hex(b"0123456789")));
    }

    #[test]
    fn an_empty_read_at_the_end_changes_nothing() {
        let hash = PrefixHash::default();
        hash.feed(0, b"ab");
        hash.feed(2, b"");
        assert_eq!(hash.finish(), (2, hex(b"ab")));
    }
}
