//! Hot paths of coadapt's networks: forward+backward of a 3×200 ReLU net at SAC's batch size,
//! and chunked inference at the design search's batch sizes.

use coadapt_nn::{DropoutMasks, DropoutSpec, Grads, Matrix, Mlp, MlpSpec, Precision, Tape};
use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn random_matrix(rows: usize, cols: usize, rng: &mut impl Rng) -> Matrix {
    Matrix::from_vec(rows, cols, (0..rows * cols).map(|_| rng.random::<f32>() * 2.0 - 1.0).collect())
}

/// (name, input, output): the critic Q(s, a, ξ) and the policy π(s, ξ) of the cheetah.
const NETS: [(&str, usize, usize); 2] = [("q_29x200x3x1", 29, 1), ("policy_23x200x3x12", 23, 12)];

fn training(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut group = c.benchmark_group("train_b256");
    for (name, input, output) in NETS {
        let net = Mlp::new(&MlpSpec::rlkit(input, vec![200; 3], output), &mut rng);
        let x = random_matrix(256, input, &mut rng);
        let g = random_matrix(256, output, &mut rng);
        let mut tape = Tape::new();
        let mut grads = Grads::zeros_like(&net);
        let mut grad_x = Matrix::default();
        group.bench_function(format!("{name}/forward"), |b| b.iter(|| black_box(net.forward(&x, None, &mut tape).data[0])));
        net.forward(&x, None, &mut tape);
        group.bench_function(format!("{name}/backward"), |b| b.iter(|| net.backward(&tape, &g, &mut grads, None)));
        group.bench_function(format!("{name}/backward_with_input_grad"), |b| {
            b.iter(|| net.backward(&tape, &g, &mut grads, Some(&mut grad_x)))
        });
        group.bench_function(format!("{name}/backward_input_only"), |b| b.iter(|| net.backward_input(&mut tape, &g, &mut grad_x)));
        group.bench_function(format!("{name}/forward_backward"), |b| {
            b.iter(|| {
                net.forward(&x, None, &mut tape);
                net.backward(&tape, &g, &mut grads, Some(&mut grad_x));
            })
        });
        let spec = DropoutSpec { p: 0.1, last_hidden: true };
        let mut masks = DropoutMasks::sample(&spec, &net, 256, &mut rng);
        group.bench_function(format!("{name}/dropout_sample_per_row"), |b| b.iter(|| masks.resample(&spec, &net, 256, &mut rng)));
        group.bench_function(format!("{name}/forward_backward_dropout"), |b| {
            b.iter(|| {
                net.forward(&x, Some(&masks), &mut tape);
                net.backward(&tape, &g, &mut grads, Some(&mut grad_x));
            })
        });
    }
    group.finish();
}

/// The individual batch is 230 individual + 26 population rows, evaluated as two passes.
fn split_batch(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let net = Mlp::new(&MlpSpec::rlkit(29, vec![200; 3], 1), &mut rng);
    let mut tape = Tape::new();
    let mut grads = Grads::zeros_like(&net);
    let parts: Vec<(Matrix, Matrix)> = [230, 26].iter().map(|&n| (random_matrix(n, 29, &mut rng), random_matrix(n, 1, &mut rng))).collect();
    c.bench_function("train_b230+26/q_29x200x3x1/forward_backward", |b| {
        b.iter(|| {
            for (x, g) in &parts {
                net.forward(x, None, &mut tape);
                net.backward(&tape, g, &mut grads, None);
            }
        })
    });
}

fn inference(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut group = c.benchmark_group("predict");
    group.sample_size(20);
    for (name, input, output) in NETS {
        let net = Mlp::new(&MlpSpec::rlkit(input, vec![200; 3], output), &mut rng);
        let mut scratch = Tape::new();
        let mut out = Matrix::default();
        // PSO: 700 particles × 32 start states; ×10 dropout passes for Q′.
        for rows in [22_400, 224_000] {
            let x = random_matrix(rows, input, &mut rng);
            group.bench_function(format!("{name}/{rows}"), |b| b.iter(|| net.predict(&x, None, &mut out, &mut scratch)));
            group.bench_function(format!("{name}/{rows}_par"), |b| b.iter(|| net.predict_par(&x, None, &mut out, &mut scratch)));
            if rows == 224_000 {
                let spec = DropoutSpec { p: 0.1, last_hidden: true };
                let masks = DropoutMasks::sample(&spec, &net, 10, &mut rng);
                group.bench_function(format!("{name}/{rows}_dropout10"), |b| {
                    b.iter(|| net.predict(&x, Some(&masks), &mut out, &mut scratch))
                });
            }
        }
    }
    group.finish();
}

/// fp32 and bf16 side by side in one process: Q's training pass at SAC's batch and the design
/// search's inference batch (700 particles × 32 start states), on 1 and on all threads.
fn precision(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut group = c.benchmark_group("precision");
    group.sample_size(20);
    let q = Mlp::new(&MlpSpec::rlkit(29, vec![200; 3], 1), &mut rng);
    let (x, g) = (random_matrix(256, 29, &mut rng), random_matrix(256, 1, &mut rng));
    let search = random_matrix(22_400, 29, &mut rng);
    for precision in [Precision::F32, Precision::Bf16] {
        let net = q.clone().with_precision(precision);
        let name = format!("{precision:?}").to_lowercase();
        let (mut tape, mut grads, mut grad_x) = (Tape::new(), Grads::zeros_like(&net), Matrix::default());
        group.bench_function(format!("q_forward_backward_b256/{name}"), |b| {
            b.iter(|| {
                net.forward(&x, None, &mut tape);
                net.backward(&tape, &g, &mut grads, Some(&mut grad_x));
            })
        });
        let mut out = Matrix::default();
        group.bench_function(format!("q_predict_22400/{name}"), |b| b.iter(|| net.predict(&search, None, &mut out, &mut tape)));
        group.bench_function(format!("q_predict_22400_par/{name}"), |b| b.iter(|| net.predict_par(&search, None, &mut out, &mut tape)));
    }
    group.finish();
}

criterion_group!(benches, training, split_batch, inference, precision);
criterion_main!(benches);
