//! Pixel shuffle of a channels-last image, PyTorch's `PixelShuffle(r)`: `[H, W, C r r] -> [H r, W r, C]`
//! with `out[h r + i, w r + j, c] = in[h, w, c r r + i r + j]` (PyTorch's channel order, so SalsaNext's
//! weights keep their meaning). A permutation: the backward is the inverse gather.

use crate::error::OpsError;
use autograd::parallel::for_each_row;
use autograd::{record, Float, Tensor, Var};

/// Pixel shuffle by `r` on the tape.
pub fn pixel_shuffle<T: Float>(x: &Var<T>, r: usize) -> autograd::Result<Var<T>> {
    const OP: &str = "pixel_shuffle";
    let (h, w, cr) = match x.shape() {
        [h, w, c] => (*h, *w, *c),
        s => return Err(OpsError::new(OP, format!("input must be an image [H, W, C], got shape {s:?}")).into()),
    };
    if r == 0 || cr % (r * r) != 0 {
        return Err(OpsError::new(OP, format!("{cr} channels are not a multiple of r^2 = {}", r * r)).into());
    }
    let c = cr / (r * r);
    let (ho, wo) = (h * r, w * r);
    let xd = x.value().data();
    let mut y = vec![T::ZERO; ho * wo * c];
    // Output pixel (oy, ox) reads input pixel (oy / r, ox / r), channels c' r r + (oy % r) r + ox % r.
    for_each_row(&mut y, c, |p, out| {
        let (oy, ox) = (p / wo, p % wo);
        let src = &xd[((oy / r) * w + ox / r) * cr..][..cr];
        let off = (oy % r) * r + ox % r;
        out.iter_mut().enumerate().for_each(|(ch, o)| *o = src[ch * r * r + off]);
    });
    let y = Tensor::new(y, &[ho, wo, c])?;
    record(OP, &[x], y, move |g, _| {
        let gd = g.data();
        let mut dx = vec![T::ZERO; h * w * cr];
        for_each_row(&mut dx, cr, |p, out| {
            let (iy, ix) = (p / w, p % w);
            for (k, o) in out.iter_mut().enumerate() {
                let (ch, off) = (k / (r * r), k % (r * r));
                let (oy, ox) = (iy * r + off / r, ix * r + off % r);
                *o = gd[(oy * wo + ox) * c + ch];
            }
        });
        vec![Some(Tensor::new(dx, &[h, w, cr]).expect("input shape"))]
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use autograd::check_op;
    use autograd::gradcheck::uniform;

    #[test]
    fn follows_pytorch_channel_order() {
        // One pixel with 8 channels = 2 output channels x (2 x 2): channel k of output c sits at c*4 + k.
        let x = Var::constant(Tensor::new((0..8).map(|v| v as f64).collect(), &[1, 1, 8]).unwrap());
        let y = pixel_shuffle(&x, 2).unwrap();
        assert_eq!(y.shape(), &[2, 2, 2]);
        // out[i, j, c] = in[c * 4 + i * 2 + j].
        assert_eq!(y.value().data(), &[0.0, 4.0, 1.0, 5.0, 2.0, 6.0, 3.0, 7.0]);
    }

    #[test]
    fn gradients() {
        check_op!("pixel_shuffle", vec![uniform(&[3, 5, 8], -1.0, 1.0, 1)], |v| pixel_shuffle(&v[0], 2)).unwrap();
        check_op!("pixel_shuffle (large)", vec![uniform(&[16, 64, 16], -1.0, 1.0, 2)], |v| pixel_shuffle(&v[0], 2))
            .unwrap();
        assert!(pixel_shuffle(&Var::constant(Tensor::<f64>::zeros(&[2, 2, 6])), 2).is_err());
    }
}
