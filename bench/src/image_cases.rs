//! PanosterS's 2-D op benchmark cases, each forward + backward at SalsaNext's layer sizes on a 64 x 2048
//! range image: `conv2d-salsanext` (the convolutions `scripts/salsanext_torch_bench.py` races),
//! `avg-pool2d-salsanext`, `pixel-shuffle-salsanext`, `dropout2d-salsanext` (`panoster bench` group
//! `salsanext`, criterion groups of the same names in `cargo bench -p ops`).

use crate::case::{Case, Output, Prepared, Setup, Size, Work};
use crate::Result;
use autograd::gradcheck::uniform;
use autograd::{Tape, Tensor, Var};
use ops::image::{avg_pool2d, conv2d, dropout2d, pixel_shuffle, Conv2dSpec, PoolSpec};

/// The image cases.
pub(crate) fn image_cases() -> Vec<Case> {
    let case = |name, prepare| Case { name, group: "salsanext", criterion: (10, 5), prepare };
    vec![
        case("conv2d-salsanext", conv2d_cases),
        case("avg-pool2d-salsanext", |s| image_op_cases(s, ImageOp::AvgPool)),
        case("pixel-shuffle-salsanext", |s| image_op_cases(s, ImageOp::PixelShuffle)),
        case("dropout2d-salsanext", |s| image_op_cases(s, ImageOp::Dropout)),
    ]
}

/// One SalsaNext convolution: (name, H, W, Cin, Cout, spec).
type ConvShape = (&'static str, usize, usize, usize, usize, Conv2dSpec);

/// Representative SalsaNext convolutions (the widest at each resolution, each kernel shape).
fn salsanext_convolutions() -> Vec<ConvShape> {
    vec![
        ("context 3x3 32->32 @64x2048", 64, 2048, 32, 32, Conv2dSpec::square(3, 1, 1)),
        ("res1 dilated 3x3 64->64 @64x2048", 64, 2048, 64, 64, Conv2dSpec::square(3, 2, 2)),
        ("res1 dilated 2x2 64->64 @64x2048", 64, 2048, 64, 64, Conv2dSpec::square(2, 1, 2)),
        ("up4 3x3 80->32 @64x2048", 64, 2048, 80, 32, Conv2dSpec::square(3, 1, 1)),
        ("res3 3x3 128->256 @16x512", 16, 512, 128, 256, Conv2dSpec::square(3, 1, 1)),
        ("res5 dilated 3x3 256->256 @4x128", 4, 128, 256, 256, Conv2dSpec::square(3, 2, 2)),
    ]
}

/// (name, H, W, C) of the pooling, pixel-shuffle and dropout inputs: the first ResBlock's output (the
/// largest SalsaNext pools and drops) and the first UpBlock's input (the largest it shuffles, 256 ->
/// 64 channels at 2x).
fn salsanext_images() -> Vec<(&'static str, usize, usize, usize)> {
    vec![("res1 out 64ch @64x2048", 64, 2048, 64), ("up1 in 256ch @4x128", 4, 128, 256)]
}

/// The image size at `size`: SalsaNext's, or 4 x 8 with the same channels.
fn image_size(size: Size, h: usize, w: usize) -> (usize, usize) {
    match size {
        Size::Full => (h, w),
        Size::Tiny => (4, 8),
    }
}

fn conv2d_cases(setup: &Setup) -> Result<Vec<Prepared>> {
    let mut out = Vec::new();
    for (i, (name, h, w, cin, cout, spec)) in salsanext_convolutions().into_iter().enumerate() {
        let (h, w) = image_size(setup.size, h, w);
        let x: Tensor<f32> = uniform(&[h, w, cin], -1.0, 1.0, i as u64).cast();
        let wt: Tensor<f32> = uniform(&[spec.weight_rows(cin), cout], -0.1, 0.1, 100 + i as u64).cast();
        let b: Tensor<f32> = Tensor::zeros(&[cout]);
        let fma = (h * w * spec.weight_rows(cin) * cout) as f64;
        out.push(Prepared {
            op: "conv2d-salsanext",
            label: format!("conv2d fwd+bwd {name}"),
            params: vec![
                ("case", name.into()),
                ("h", h.into()),
                ("w", w.into()),
                ("cin", cin.into()),
                ("cout", cout.into()),
                ("kernel", spec.kh.into()),
                ("dilation", spec.dilation.into()),
                ("includes", "forward + input, weight, bias gradients".into()),
            ],
            work: Work::Flops(3.0 * 2.0 * fma),
            run: Box::new(move || {
                let tape = Tape::new();
                let (xv, wv, bv) = (tape.leaf(x.clone()), tape.leaf(wt.clone()), tape.leaf(b.clone()));
                let y = conv2d(&xv, &wv, Some(&bv), spec)?;
                Ok(Box::new(tape.backward(&y.sum())?) as Output)
            }),
        });
    }
    Ok(out)
}

/// The image ops other than the convolution.
#[derive(Clone, Copy)]
enum ImageOp {
    /// `avg_pool2d` 3x3, stride 2, padding 1 (SalsaNext's).
    AvgPool,
    /// `pixel_shuffle` x2.
    PixelShuffle,
    /// `dropout2d` with p = 0.2.
    Dropout,
}

impl ImageOp {
    fn apply(self, x: &Var<f32>) -> autograd::Result<Var<f32>> {
        match self {
            ImageOp::AvgPool => avg_pool2d(x, PoolSpec::SALSANEXT),
            ImageOp::PixelShuffle => pixel_shuffle(x, 2),
            ImageOp::Dropout => dropout2d(x, 0.2, 7),
        }
    }

    fn op(self) -> &'static str {
        match self {
            ImageOp::AvgPool => "avg-pool2d-salsanext",
            ImageOp::PixelShuffle => "pixel-shuffle-salsanext",
            ImageOp::Dropout => "dropout2d-salsanext",
        }
    }

    fn label(self) -> &'static str {
        match self {
            ImageOp::AvgPool => "avg_pool2d 3x3/2 fwd+bwd",
            ImageOp::PixelShuffle => "pixel_shuffle x2 fwd+bwd",
            ImageOp::Dropout => "dropout2d 0.2 fwd+bwd",
        }
    }
}

/// Forward + backward of `op` (the gradient of the sum of its output) on a random image of each size.
fn image_op_cases(setup: &Setup, op: ImageOp) -> Result<Vec<Prepared>> {
    let mut out = Vec::new();
    for (i, (name, h, w, ch)) in salsanext_images().into_iter().enumerate() {
        let (h, w) = image_size(setup.size, h, w);
        let x: Tensor<f32> = uniform(&[h, w, ch], -1.0, 1.0, 50 + i as u64).cast();
        out.push(Prepared {
            op: op.op(),
            label: format!("{} {name}", op.label()),
            params: vec![("case", name.into()), ("h", h.into()), ("w", w.into()), ("c", ch.into())],
            work: Work::Items(1.0, "images"),
            run: Box::new(move || {
                let tape = Tape::new();
                let y = op.apply(&tape.leaf(x.clone()))?;
                Ok(Box::new(tape.backward(&y.sum())?) as Output)
            }),
        });
    }
    Ok(out)
}
