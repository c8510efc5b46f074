//! The soft confusion matrix of paper section III-C: `S[i][j]` = mean over the points of ground-truth
//! object i of their softmax probability for cluster j, so every row sums to 1 ("% conf. matrix").
//! Built from tape ops (gather the object points, softmax, scatter-add per object, divide by the size),
//! each already gradient-checked; only the object points enter, so it costs little beside the network.

use super::targets::Objects;
use autograd::{Error, Float, Result, Tensor, Var};

fn check<T: Float>(op: &str, logits: &Var<T>, objects: &Objects) -> Result<(usize, usize)> {
    let (n, k) = match logits.shape() {
        [n, k] if *k > 0 => (*n, *k),
        s => return Err(Error::new(op, format!("instance logits of shape {s:?}, expected [N, clusters]"))),
    };
    if objects.is_empty() {
        return Err(Error::new(op, "the scan has no ground-truth object"));
    }
    if let Some(&p) = objects.points.iter().find(|&&p| p as usize >= n) {
        return Err(Error::new(op, format!("object point {p} is out of range for {n} logits rows")));
    }
    Ok((n, k))
}

/// `S [G, clusters]` from instance logits `[N, clusters]` and the scan's objects (G >= 1).
pub fn soft_confusion<T: Float>(inst_logits: &Var<T>, objects: &Objects) -> Result<Var<T>> {
    check("soft_confusion", inst_logits, objects)?;
    let g = objects.len();
    let sizes: Vec<T> = objects.sizes.iter().map(|&s| T::from_f64(s as f64)).collect();
    let sizes = Var::constant(Tensor::new(sizes, &[g, 1])?);
    inst_logits.gather_rows(&objects.points)?.softmax()?.scatter_add_rows(&objects.object_of, g)?.div(&sizes)
}

/// Which clusters are the arg-max (first on ties) of at least one object point: the columns that count
/// under `fragment_columns = active`.
pub fn active_columns<T: Float>(inst_logits: &Var<T>, objects: &Objects) -> Result<Vec<bool>> {
    let (_, k) = check("active_columns", inst_logits, objects)?;
    let z = inst_logits.value().data();
    let mut active = vec![false; k];
    for &p in objects.points.iter() {
        let row = &z[p as usize * k..(p as usize + 1) * k];
        let best = (1..k).fold(0, |b, j| if row[j] > row[b] { j } else { b });
        active[best] = true;
    }
    Ok(active)
}

#[cfg(test)]
mod tests {
    use super::*;
    use autograd::check_op;
    use autograd::gradcheck::uniform;

    #[test]
    fn rows_sum_to_one_and_gradients() {
        // Points 0, 2, 3 in object "a", 5 in "b"; 1 and 4 are stuff.
        let ids = [1, 9, 1, 1, 10, 6];
        let labels = [10 | 3 << 16, 40, 10 | 3 << 16, 10 | 3 << 16, 44, 30 | 1 << 16];
        let obj = Objects::from_labels(&ids, &labels).unwrap();
        let s = soft_confusion(&Var::<f64>::constant(uniform(&[6, 4], -2.0, 2.0, 1)), &obj).unwrap();
        assert_eq!(s.shape(), &[2, 4]);
        for r in s.value().data().chunks(4) {
            assert!((r.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        }
        check_op!("soft_confusion", vec![uniform(&[6, 4], -2.0, 2.0, 2)], |v| soft_confusion(&v[0], &obj)).unwrap();
        let empty = Objects::from_labels(&[9, 9], &[40, 40]).unwrap();
        let z = Var::<f64>::constant(Tensor::zeros(&[2, 4]));
        assert!(soft_confusion(&z, &empty).unwrap_err().to_string().contains("no ground-truth"));
    }

    #[test]
    fn active_columns_are_argmaxes_of_object_points() {
        let obj = Objects::from_labels(&[1, 9, 2], &[7, 40, 8]).unwrap();
        let z = Tensor::new(vec![0.0, 5.0, 1.0, 9.0, 0.0, 0.0, 2.0, 2.0, 0.0], &[3, 3]).unwrap();
        let a = active_columns(&Var::<f64>::constant(z), &obj).unwrap();
        assert_eq!(a, vec![true, true, false]);
    }
}
