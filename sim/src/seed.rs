//! SplitMix64, the one seed mixer of the project: the seed of every simulated scan, of every training step's
//! data, and a small generator for benchmark inputs. Its outputs are spread over all 64 bits even for
//! neighbouring inputs (0, 1, 2, ...), and it is the same on every platform.

/// The golden-ratio increment of SplitMix64.
const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// SplitMix64's output for state `z`: `z + gamma`, then its finaliser.
pub fn splitmix64(z: u64) -> u64 {
    let mut z = z.wrapping_add(GAMMA);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// An independent seed for the pair (`seed`, `word`): a scan's from (master seed, sequence and frame), a
/// step's from (run seed, step).
pub fn mix_seed(seed: u64, word: u64) -> u64 {
    splitmix64(seed ^ splitmix64(word))
}

/// SplitMix64 as a generator: a tiny deterministic stream for benchmark inputs.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// The stream that starts from state `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    /// The next value.
    pub fn next_u64(&mut self) -> u64 {
        let v = splitmix64(self.0);
        self.0 = self.0.wrapping_add(GAMMA);
        v
    }

    /// Uniform in `0..n` (from the high 32 bits).
    pub fn below(&mut self, n: u64) -> u64 {
        ((self.next_u64() >> 32) * n) >> 32
    }

    /// One of `xs`, uniformly.
    pub fn pick<T: Copy>(&mut self, xs: &[T]) -> T {
        xs[self.below(xs.len() as u64) as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_reference_values() {
        // The first outputs of Vigna's splitmix64.c from state 0.
        let mut g = SplitMix64::new(0);
        assert_eq!(g.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(g.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        assert_eq!(splitmix64(0), 0xE220_A839_7B1D_CDAF);
        assert_ne!(mix_seed(0, 1), mix_seed(1, 0));
        assert!((0..1000).all(|_| g.below(7) < 7));
    }
}
