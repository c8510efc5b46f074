//! The image sizes the 2-D op benchmarks measure (criterion's `ops` bench and `panoster bench`'s
//! `conv2d-salsanext`): SalsaNext's layers on a 64 x 2048 range image.

use super::conv2d::Conv2dSpec;

/// One SalsaNext convolution: (name, H, W, Cin, Cout, spec).
pub type ConvCase = (&'static str, usize, usize, usize, usize, Conv2dSpec);

/// Representative SalsaNext convolutions (the widest at each resolution, each kernel shape).
pub fn salsanext_conv_cases() -> Vec<ConvCase> {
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
pub fn salsanext_image_cases() -> Vec<(&'static str, usize, usize, usize)> {
    vec![("res1 out 64ch @64x2048", 64, 2048, 64), ("up1 in 256ch @4x128", 4, 128, 256)]
}
