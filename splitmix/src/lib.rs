//! splitmix: SplitMix64, the one seed mixer of the project: the seed of every simulated scan, of every
//! training step's data, of PanosterS's dropout masks, and a small generator for benchmark inputs. Its
//! outputs are spread over all 64 bits even for neighbouring inputs (0, 1, 2, ...), and it is the same on
//! every platform.
//!
//! A crate of its own, with no dependency, because the two stacks that need it meet only in `train`: the
//! networks (`model`, over `autograd`) and the data (`sim`, over `kitti`); neither may depend on the other,
//! so the one definition sits below both. `sim` re-exports it (`sim::mix_seed`, `sim::SplitMix64`).
//!
//! Public surface: [`mix_seed`] (a seed per scan, per step), [`site_seed`] (a dropout site's seed),
//! [`splitmix64`] (the bare finaliser) and [`SplitMix64`] (`new`, `below`, `pick`: benchmark inputs).

/// The golden-ratio increment of SplitMix64.
const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;
/// The first multiplier of SplitMix64's finaliser.
const MIX_1: u64 = 0xBF58_476D_1CE4_E5B9;
/// The second multiplier of SplitMix64's finaliser.
const MIX_2: u64 = 0x94D0_49BB_1331_11EB;

/// SplitMix64's output for state `z`: `z + gamma`, then its finaliser.
pub fn splitmix64(z: u64) -> u64 {
    let mut z = z.wrapping_add(GAMMA);
    z = (z ^ (z >> 30)).wrapping_mul(MIX_1);
    z = (z ^ (z >> 27)).wrapping_mul(MIX_2);
    z ^ (z >> 31)
}

/// An independent seed for the pair (`seed`, `word`): a scan's from (master seed, sequence and frame), a
/// step's from (run seed, step).
pub fn mix_seed(seed: u64, word: u64) -> u64 {
    splitmix64(seed ^ splitmix64(word))
}

/// The seed of site `site` (a dropout layer's place in a forward pass) of a pass seeded `seed`: the two
/// words times two of SplitMix64's odd constants, xored. Cheaper than [`mix_seed`] and not a finaliser:
/// the result goes on into a generator's own seeding (ChaCha's `seed_from_u64`), which spreads it.
/// PanosterS's dropout masks are drawn from these bits, so changing it changes every PanosterS trained.
pub fn site_seed(seed: u64, site: u64) -> u64 {
    seed.wrapping_mul(GAMMA) ^ site.wrapping_mul(MIX_1)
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
    pub(crate) fn next_u64(&mut self) -> u64 {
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

    #[test]
    fn site_seeds_keep_their_bits() {
        // PanosterS's dropout masks depend on these values.
        assert_eq!(site_seed(0, 0), 0);
        assert_eq!(site_seed(1, 0), 0x9E37_79B9_7F4A_7C15);
        assert_eq!(site_seed(0, 1), 0xBF58_476D_1CE4_E5B9);
        assert_eq!(
            site_seed(3, 5),
            3u64.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 5u64.wrapping_mul(0xBF58_476D_1CE4_E5B9)
        );
        assert_ne!(site_seed(7, 1), site_seed(7, 2));
    }
}
