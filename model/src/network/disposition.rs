//! The unit kernel disposition every PanosterK convolution starts from (KPConv keeps one disposition file
//! per kernel size too; each convolution still draws its own rotation and noise from the model seed).
//!
//! The disposition of KPConv's 15 points, the size of every preset, is shipped as a table: the repulsion
//! optimisation that makes it costs about 0.3 s of CPU, which every `panoster` process paid at start. A test
//! recomputes it against the table; other sizes are computed once per process.

use autograd::{Error, Result};
use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};

/// Seed of the disposition optimisation.
const DISPOSITION_SEED: u64 = 42;

/// `ops::kernel_disposition(15, DISPOSITION_SEED, &DispositionConfig::default())`.
const DISPOSITION_15: [[f64; 3]; 15] = [
    [0.0, 0.0, 0.0],
    [0.0005547248574580984, -0.4588548949970537, 0.4758113110470171],
    [-0.3729007349987541, -0.008627650169846447, -0.545704750535527],
    [-0.40484338343011844, -0.5078762364922186, -0.07616974679011033],
    [0.4048447383518388, 0.5078754436092395, 0.07616783609832657],
    [-0.6456782224461904, 0.13454611415074197, -0.04407390269846522],
    [0.6099523680979481, -0.062102701093878825, -0.24707471836670755],
    [0.1338840078034699, 0.18709192302988595, 0.6196912478164005],
    [-0.23719313899529337, 0.5292405077696453, 0.3171230154521926],
    [0.08691361441162032, -0.3758891024128337, -0.5367473925477372],
    [0.27321813969346054, -0.601338224549362, -0.025851843135439073],
    [-0.18566459026621918, 0.5752288235661558, -0.2675534366154626],
    [-0.4594204862986721, -0.09149911451209507, 0.46635145907481346],
    [0.23823247990992297, 0.2799149285468969, -0.5493787522792591],
    [0.5581005922530657, -0.1077098801989738, 0.3374095211585755],
];

/// The disposition of `k` kernel points, computed with `ops::kernel_disposition`.
fn computed(k: usize) -> Result<Vec<[f64; 3]>> {
    ops::kernel_disposition(k, DISPOSITION_SEED, &ops::DispositionConfig::default()).map_err(Error::foreign)
}

/// The unit disposition of `k` kernel points: the table for 15, else computed once per process.
pub(crate) fn unit_disposition(k: usize) -> Result<Vec<[f64; 3]>> {
    if k == DISPOSITION_15.len() {
        return Ok(DISPOSITION_15.to_vec());
    }
    static CACHE: OnceLock<Mutex<HashMap<usize, Vec<[f64; 3]>>>> = OnceLock::new();
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    let mut map = cache.lock().unwrap_or_else(|p| p.into_inner());
    if let Some(d) = map.get(&k) {
        return Ok(d.clone());
    }
    let d = computed(k)?;
    map.insert(k, d.clone());
    Ok(d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_is_the_optimised_disposition() {
        // Bit for bit on x86-64; a few ulps of room for another libm's ln and cos in the random start.
        let d = computed(15).unwrap();
        for (got, want) in d.iter().zip(&DISPOSITION_15) {
            for a in 0..3 {
                assert!((got[a] - want[a]).abs() <= 1e-12, "computed {got:?}, table {want:?}");
            }
        }
        assert_eq!(unit_disposition(15).unwrap(), DISPOSITION_15.to_vec());
        assert_eq!(unit_disposition(7).unwrap(), computed(7).unwrap());
    }
}
