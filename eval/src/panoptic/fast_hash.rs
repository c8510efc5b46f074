//! A small multiplicative hasher for integer keys (the per-scan segment maps), much cheaper than SipHash.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// Hashes integer keys by one multiply (Fx-style); not for untrusted keys of an attacker's choosing.
#[derive(Default, Clone, Copy)]
pub struct IntHasher(u64);

impl Hasher for IntHasher {
    #[inline]
    fn finish(&self) -> u64 {
        self.0
    }

    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }

    #[inline]
    fn write_u32(&mut self, v: u32) {
        self.write_u64(v as u64);
    }

    #[inline]
    fn write_u64(&mut self, v: u64) {
        // Mix then multiply by an odd constant; the high bits feed hashbrown's control bytes.
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

/// A `HashMap` keyed by integers with [`IntHasher`].
pub type IntMap<K, V> = HashMap<K, V, BuildHasherDefault<IntHasher>>;

/// Counts of u64 keys in an open-addressing table (linear probing, power-of-two size): the per-scan
/// (gt label, pred label) histogram, the scorer's hot loop. Iteration order depends only on the keys.
pub struct PairCounter {
    keys: Vec<u64>,
    counts: Vec<u32>, // 0 marks an empty slot: every stored key has a count >= 1
    len: usize,
    shift: u32,
}

impl PairCounter {
    /// An empty table with room for about `capacity` keys before it grows.
    pub fn with_capacity(capacity: usize) -> Self {
        let slots = (2 * capacity.max(8)).next_power_of_two();
        PairCounter {
            keys: vec![0; slots],
            counts: vec![0; slots],
            len: 0,
            shift: 64 - slots.trailing_zeros(),
        }
    }

    /// Number of distinct keys.
    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.len
    }

    /// Adds `n >= 1` to the count of `key`.
    #[inline(always)]
    pub fn add(&mut self, key: u64, n: u32) {
        let mask = self.keys.len() - 1;
        let mut h = (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> self.shift) as usize & mask;
        // The common case, a key already in its home slot, is one predictable compare.
        while self.keys[h] != key || self.counts[h] == 0 {
            if self.counts[h] == 0 {
                self.insert_new(h, key, n);
                return;
            }
            h = (h + 1) & mask;
        }
        self.counts[h] += n;
    }

    #[cold]
    #[inline(never)]
    fn insert_new(&mut self, h: usize, key: u64, n: u32) {
        self.keys[h] = key;
        self.counts[h] = n;
        self.len += 1;
        if 2 * self.len > self.keys.len() {
            self.grow();
        }
    }

    fn grow(&mut self) {
        let mut bigger = PairCounter::with_capacity(self.keys.len());
        for (k, n) in self.iter() {
            bigger.add(k, n);
        }
        *self = bigger;
    }

    /// The (key, count) pairs, in slot order.
    pub fn iter(&self) -> impl Iterator<Item = (u64, u32)> + '_ {
        self.keys
            .iter()
            .zip(&self.counts)
            .filter(|(_, &n)| n > 0)
            .map(|(&k, &n)| (k, n))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pair_counter_counts_and_grows() {
        let mut c = PairCounter::with_capacity(2);
        let keys = [0u64, u64::MAX, 5, 1 << 40, 7, 5, 0, u64::MAX];
        for (i, &k) in keys.iter().enumerate() {
            c.add(k, i as u32 + 1);
        }
        for k in 100..200u64 {
            c.add(k << 32, 1);
        }
        assert_eq!(c.len(), 5 + 100);
        let got: std::collections::BTreeMap<u64, u32> = c.iter().collect();
        assert_eq!(got[&0], 1 + 7);
        assert_eq!(got[&u64::MAX], 2 + 8);
        assert_eq!(got[&5], 3 + 6);
        assert_eq!(got[&(150 << 32)], 1);
    }
}
