//! The design search's Q of the mean action does not depend on how many threads run it.

use coadapt_design::{PolicyQ, QFunction};
use coadapt_nn::{Matrix, Mlp, MlpSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const OBS: usize = 17;
const ACTION: usize = 6;

/// A policy (mean ++ log-std) and Q with the paper's 3×256 hidden layers.
fn nets() -> (Mlp, Mlp) {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let spec = |input, output| MlpSpec { last_init: 0.3, ..MlpSpec::rlkit(input, vec![256; 3], output) };
    (Mlp::new(&spec(OBS, 2 * ACTION), &mut rng), Mlp::new(&spec(OBS + ACTION, 1), &mut rng))
}

/// `PolicyQ` run inside a rayon pool of `threads` threads.
fn q_with_threads(threads: usize, policy: &Mlp, q: &Mlp, observations: &Matrix) -> Vec<f32> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let mut values = Vec::new();
        PolicyQ::new(policy, q, ACTION).unwrap().q_of_mean_action(observations, &mut values);
        values
    })
}

/// Bug: the rows were split into equal parts per thread (1200 rows on 2 threads: 600 each), and
/// each part into 512-row blocks from its own start, so the blocks of 2 threads (0..512,
/// 512..600, 600..1112, …) were not those of 1 thread (0..512, 512..1024, …): a row's Q came
/// from another GEMM shape and differed in the last bits, and with it the chosen design. Parts
/// are now whole blocks, as in `Mlp::predict_par`.
#[test]
fn policy_q_is_bit_identical_on_one_two_and_three_threads() {
    let (policy, q) = nets();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for rows in [1200, 2500, 22_400] {
        let observations = Matrix::from_vec(rows, OBS, (0..rows * OBS).map(|_| rng.random_range(-1.0..1.0)).collect());
        let serial = q_with_threads(1, &policy, &q, &observations);
        for threads in [2, 3] {
            let parallel = q_with_threads(threads, &policy, &q, &observations);
            let differing = serial.iter().zip(&parallel).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
            assert_eq!(differing, 0, "{rows} rows on {threads} threads: {differing} values differ from 1 thread");
        }
    }
}
