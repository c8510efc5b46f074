//! Panoptic fusion (paper section III-D): semantic class = arg-max of the semantic logits; instance id =
//! arg-max of the instance logits + 1 on points whose class is a thing (1..=8), 0 on stuff.

use crate::loss::is_thing;
use autograd::{Error, Float, Result, Tensor};

/// Per-point panoptic prediction.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Panoptic {
    /// Training id 1..=classes of every point.
    pub semantic: Vec<u32>,
    /// Instance id: cluster + 1 on thing points, 0 on stuff.
    pub instance: Vec<u32>,
}

/// Arg-max of each row (first on ties).
pub(crate) fn argmax_rows<T: Float>(x: &Tensor<T>) -> Vec<usize> {
    let (rows, cols) = x.rows_cols();
    let d = x.data();
    (0..rows)
        .map(|r| {
            let row = &d[r * cols..(r + 1) * cols];
            (1..cols).fold(0, |b, j| if row[j] > row[b] { j } else { b })
        })
        .collect()
}

/// The training id (1..=classes) of each row of semantic logits `[N, classes]`.
pub(crate) fn semantic_ids<T: Float>(sem_logits: &Tensor<T>) -> Vec<u32> {
    argmax_rows(sem_logits).iter().map(|&c| c as u32 + 1).collect()
}

/// Fuses semantic logits `[N, classes]` and instance logits `[N, clusters]` into panoptic labels.
pub fn panoptic_fusion<T: Float>(sem_logits: &Tensor<T>, inst_logits: &Tensor<T>) -> Result<Panoptic> {
    let ok = matches!((sem_logits.shape(), inst_logits.shape()), ([n, c], [m, k]) if n == m && *c > 0 && *k > 0);
    if !ok {
        return Err(Error::shapes(
            "panoptic_fusion (semantic vs instance logits)",
            sem_logits.shape(),
            inst_logits.shape(),
        ));
    }
    let semantic = semantic_ids(sem_logits);
    let instance = argmax_rows(inst_logits)
        .iter()
        .zip(&semantic)
        .map(|(&k, &c)| if is_thing(c) { k as u32 + 1 } else { 0 })
        .collect();
    Ok(Panoptic { semantic, instance })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn things_keep_their_cluster_stuff_gets_zero() {
        // Point 0: class 1 (car), cluster 2; point 1: class 9 (road); point 2: class 8, cluster 0.
        let mut sem = vec![0.0f32; 3 * 19];
        sem[0] = 5.0;
        sem[19 + 8] = 5.0;
        sem[2 * 19 + 7] = 5.0;
        let inst = vec![0.0, 1.0, 3.0, 0.0, 4.0, 0.0, 2.0, 1.0, 1.0];
        let p = panoptic_fusion(&Tensor::new(sem, &[3, 19]).unwrap(), &Tensor::new(inst, &[3, 3]).unwrap()).unwrap();
        assert_eq!(p.semantic, vec![1, 9, 8]);
        assert_eq!(p.instance, vec![3, 0, 1]);
        assert!(panoptic_fusion(&Tensor::<f32>::zeros(&[2, 19]), &Tensor::zeros(&[3, 60])).is_err());
    }
}
