//! Elementwise selection by a boolean mask: `where(mask, a, b)`.

use crate::element::Float;
use crate::error::{Error, Result};
use crate::parallel;
use crate::tensor::Tensor;
use crate::var::{record, Var};
use std::sync::Arc;

/// `out[i] = if mask[i] { a[i] } else { b[i] }`; `a`, `b` and the mask have one shape. The gradient goes
/// to `a` where the mask is set and to `b` elsewhere.
pub fn where_mask<T: Float>(mask: &Arc<[bool]>, a: &Var<T>, b: &Var<T>) -> Result<Var<T>> {
    if a.shape() != b.shape() {
        return Err(Error::shapes("where_mask", a.shape(), b.shape()));
    }
    if mask.len() != a.value().numel() {
        return Err(Error::new(
            "where_mask",
            format!("mask has {} elements, operands have shape {:?}", mask.len(), a.shape()),
        ));
    }
    let (ad, bd) = (a.value().data(), b.value().data());
    let y = Tensor::from_vec(parallel::map_index(mask.len(), |i| if mask[i] { ad[i] } else { bd[i] }), a.shape());
    let mask = mask.clone();
    record("where_mask", &[a, b], y, move |g, needs| {
        let pick = |keep: bool| {
            let gd = g.data();
            Tensor::from_vec(
                parallel::map_index(gd.len(), |i| if mask[i] == keep { gd[i] } else { T::ZERO }),
                g.shape(),
            )
        };
        vec![needs[0].then(|| pick(true)), needs[1].then(|| pick(false))]
    })
}

#[cfg(test)]
mod tests {
    use super::where_mask;
    use crate::check_op;
    use crate::gradcheck::uniform;
    use std::sync::Arc;

    #[test]
    fn gradient_goes_to_the_selected_side() {
        let mask: Arc<[bool]> = (0..12).map(|i| i % 3 != 1).collect::<Vec<_>>().into();
        check_op!("where_mask", vec![uniform(&[3, 4], -1.0, 1.0, 1), uniform(&[3, 4], -1.0, 1.0, 2)], |v| where_mask(
            &mask, &v[0], &v[1]
        ))
        .unwrap();
    }
}
