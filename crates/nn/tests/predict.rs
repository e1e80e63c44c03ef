//! `predict` (chunked inference) equals `forward`, for batches below and above the block size,
//! with and without masks, and a batch equals its rows evaluated one by one.

mod common;

use coadapt_nn::{DropoutMasks, DropoutSpec, Matrix, Mlp, MlpSpec, PAR_MIN_ROWS, Tape};
use common::*;

fn q_net() -> Mlp {
    Mlp::new(&MlpSpec { last_init: 0.3, ..MlpSpec::rlkit(29, vec![200; 3], 3) }, &mut rng(1))
}

fn predict(net: &Mlp, x: &Matrix, masks: Option<&DropoutMasks>) -> Matrix {
    let mut out = Matrix::default();
    net.predict(x, masks, &mut out, &mut Tape::new());
    out
}

fn assert_same(a: &Matrix, b: &Matrix) {
    assert_eq!(a.shape(), b.shape());
    for (i, (x, y)) in a.data.iter().zip(&b.data).enumerate() {
        assert!((x - y).abs() <= 1e-6 * (1.0 + y.abs()), "value {i}: {x} vs {y}");
    }
}

#[test]
fn predict_equals_forward_small_and_large_batches() {
    let net = q_net();
    for rows in [1, 7, 256, 1300] {
        let x = random_matrix(rows, 29, 1.0, &mut rng(rows as u64));
        let mut tape = Tape::new();
        assert_same(&predict(&net, &x, None), net.forward(&x, None, &mut tape));
    }
}

#[test]
fn predict_equals_forward_with_groups_that_straddle_blocks() {
    let net = q_net();
    let spec = DropoutSpec { p: 0.3, last_hidden: true };
    // 10 groups of 130 rows: group borders fall inside predict's row blocks.
    let masks = DropoutMasks::sample(&spec, &net, 10, &mut rng(2));
    let x = random_matrix(1300, 29, 1.0, &mut rng(3));
    let mut tape = Tape::new();
    let reference = forward64(&params64(&net), &rows64(&x), Some(&masks));
    let out = predict(&net, &x, Some(&masks));
    assert_same(&out, net.forward(&x, Some(&masks), &mut tape));
    for (a, b) in out.data.iter().zip(reference.iter().flatten()) {
        assert!((f64::from(*a) - b).abs() < 1e-5 * (1.0 + b.abs()), "{a} vs f64 reference {b}");
    }
}

#[test]
fn batch_evaluation_equals_row_by_row_evaluation() {
    let net = q_net();
    let x = random_matrix(600, 29, 1.0, &mut rng(4));
    let batch = predict(&net, &x, None);
    let mut scratch = Tape::new();
    let mut one = Matrix::default();
    for r in 0..x.rows {
        net.predict(&Matrix::from_vec(1, 29, x.row(r).to_vec()), None, &mut one, &mut scratch);
        assert_same(&one, &Matrix::from_vec(1, 3, batch.row(r).to_vec()));
    }
}

#[test]
fn reused_buffers_give_the_same_result() {
    let net = q_net();
    let (big, small) = (random_matrix(900, 29, 1.0, &mut rng(5)), random_matrix(5, 29, 1.0, &mut rng(6)));
    let mut scratch = Tape::new();
    let mut out = Matrix::default();
    net.predict(&big, None, &mut out, &mut scratch);
    net.predict(&small, None, &mut out, &mut scratch);
    assert_eq!(out, predict(&net, &small, None));
    let mut tape = Tape::new();
    net.forward(&big, None, &mut tape);
    assert_eq!(net.forward(&small, None, &mut tape), &predict(&net, &small, None));
}

#[test]
fn predict_par_equals_predict() {
    let net = q_net();
    let spec = DropoutSpec { p: 0.2, last_hidden: false };
    // Uneven parts, group borders off the part borders, and a batch too small to split.
    const { assert!(7 * 600 >= 2 * PAR_MIN_ROWS, "the second case must split") };
    for (rows, groups) in [(2 * PAR_MIN_ROWS + 3, 1), (7 * 600, 7), (100, 4)] {
        let masks = DropoutMasks::sample(&spec, &net, groups, &mut rng(rows as u64));
        let x = random_matrix(rows, 29, 1.0, &mut rng(8));
        let mut out = Matrix::default();
        let mut scratch = Tape::new();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap();
        pool.install(|| net.predict_par(&x, Some(&masks), &mut out, &mut scratch));
        assert_eq!(out, predict(&net, &x, Some(&masks)), "rows {rows}");
    }
}

#[test]
fn engine_types_are_send_and_sync() {
    fn send_sync<T: Send + Sync>() {}
    send_sync::<Mlp>();
    send_sync::<Tape>();
    send_sync::<coadapt_nn::Grads>();
    send_sync::<coadapt_nn::Adam>();
    send_sync::<DropoutMasks>();
}
