//! With the bf16 kernels switched off (`COADAPT_NN_BF16_KERNEL=none`, as on a CPU with neither
//! AMX nor AVX512-BF16), `Precision::Bf16` and `Auto` are the fp32 path bit for bit. Its own
//! test binary: the switch is read once per process.

mod common;

use coadapt_nn::{BF16_KERNEL_ENV, Grads, Matrix, Precision, Tape, bf16_kernel};
use common::*;

#[test]
fn without_a_bf16_kernel_bf16_is_the_fp32_path_exactly() {
    // SAFETY: the only test of this binary, run before any thread of ours reads the environment.
    unsafe { std::env::set_var(BF16_KERNEL_ENV, "none") };
    assert_eq!(bf16_kernel(), None);
    assert_eq!(Precision::Auto.resolve(), Precision::F32);
    let net = small_net(29, &[200, 200, 200], 1, 1);
    let bf16 = net.clone().with_precision(Precision::Bf16);
    assert_eq!(bf16.precision(), Precision::Bf16, "the setting stays; the kernel falls back");
    let x = random_matrix(256, 29, 1.0, &mut rng(2));
    let g = random_matrix(256, 1, 1.0, &mut rng(3));
    let run = |net: &coadapt_nn::Mlp| {
        let (mut tape, mut grads, mut gx) = (Tape::new(), Grads::zeros_like(net), Matrix::default());
        let out = net.forward(&x, None, &mut tape).clone();
        net.backward(&tape, &g, &mut grads, Some(&mut gx));
        let mut pred = Matrix::default();
        net.predict(&x, None, &mut pred, &mut tape);
        (out, pred, gx, grads.layers)
    };
    assert_eq!(run(&bf16), run(&net));
}
