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
    /// (key, count) per slot, side by side so that a lookup touches one cache line; count 0 marks an
    /// empty slot (every stored key has a count >= 1).
    slots: Vec<(u64, u32)>,
    len: usize,
    shift: u32,
}

impl PairCounter {
    /// An empty table with room for about `capacity` keys before it grows.
    pub fn with_capacity(capacity: usize) -> Self {
        let n = (2 * capacity.max(8)).next_power_of_two();
        PairCounter { slots: vec![(0, 0); n], len: 0, shift: 64 - n.trailing_zeros() }
    }

    /// Number of distinct keys.
    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.len
    }

    /// Adds `n >= 1` to the count of `key`.
    #[inline(always)]
    pub fn add(&mut self, key: u64, n: u32) {
        let mask = self.slots.len() - 1;
        let mut h = (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> self.shift) as usize & mask;
        // The common case, a key already in its home slot, is one predictable compare.
        loop {
            let slot = &mut self.slots[h];
            if slot.0 == key && slot.1 > 0 {
                slot.1 += n;
                return;
            }
            if slot.1 == 0 {
                self.insert_new(h, key, n);
                return;
            }
            h = (h + 1) & mask;
        }
    }

    #[cold]
    #[inline(never)]
    fn insert_new(&mut self, h: usize, key: u64, n: u32) {
        self.slots[h] = (key, n);
        self.len += 1;
        if 2 * self.len > self.slots.len() {
            let mut bigger = PairCounter::with_capacity(self.slots.len());
            for (k, c) in self.iter() {
                bigger.add(k, c);
            }
            *self = bigger;
        }
    }

    /// The (key, count) pairs, in slot order.
    pub fn iter(&self) -> impl Iterator<Item = (u64, u32)> + '_ {
        self.slots.iter().filter(|s| s.1 > 0).copied()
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
