//! Sums and means in numpy's order (pairwise summation, 8-way unrolled), so that our floats match the
//! official scorer's to the last bit where the inputs agree.

/// numpy's block size below which the pairwise sum is a plain 8-way unrolled loop.
const PW_BLOCKSIZE: usize = 128;

/// `np.sum` of a contiguous float64 array.
pub(crate) fn np_sum(a: &[f64]) -> f64 {
    let n = a.len();
    if n < 8 {
        let mut res = 0.0;
        for &x in a {
            res += x;
        }
        res
    } else if n <= PW_BLOCKSIZE {
        let mut r = [0.0f64; 8];
        r.copy_from_slice(&a[..8]);
        let mut i = 8;
        while i < n - (n % 8) {
            for j in 0..8 {
                r[j] += a[i + j];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        while i < n {
            res += a[i];
            i += 1;
        }
        res
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        np_sum(&a[..n2]) + np_sum(&a[n2..])
    }
}

/// `np.mean` of a contiguous float64 array (0 for an empty one, where numpy would give NaN).
pub(crate) fn np_mean(a: &[f64]) -> f64 {
    if a.is_empty() {
        return 0.0;
    }
    np_sum(a) / a.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_numpy_order_and_value() {
        // Ten values: eight unrolled accumulators combined as a tree, then the rest one by one.
        let a: Vec<f64> = (1..=10).map(|i| 0.1 * i as f64).collect();
        let pw = ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7])) + a[8] + a[9];
        assert_eq!(np_sum(&a).to_bits(), pw.to_bits());
        // Eighteen: the accumulators take a[8..16] too.
        let b: Vec<f64> = (1..=18).map(|i| 1.0 / i as f64).collect();
        let r: Vec<f64> = (0..8).map(|j| b[j] + b[j + 8]).collect();
        let pw = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7])) + b[16] + b[17];
        assert_eq!(np_sum(&b).to_bits(), pw.to_bits());
        let big: Vec<f64> = (0..1000).map(|i| i as f64 * 0.5).collect();
        assert_eq!(np_sum(&big), 0.5 * 999.0 * 1000.0 / 2.0);
        assert_eq!(np_mean(&[1.0, 2.0, 6.0]), 3.0);
        assert_eq!(np_mean(&[]), 0.0);
    }
}
