//! Batches shared by the SAC test files.

use coadapt_nn::Matrix;
use coadapt_sac::Batch;
use rand::Rng;

/// `rows × cols` values uniform in [-1, 1), drawn row-major from `rng`.
pub fn uniform(rng: &mut impl Rng, rows: usize, cols: usize) -> Matrix {
    Matrix::from_vec(rows, cols, (0..rows * cols).map(|_| rng.random_range(-1.0..1.0)).collect())
}

/// Uniform (s, a, s′) for `rows` transitions (drawn in that order), with the rewards and
/// terminal flags that `rest` makes from s and a (drawing from `rng` after them, if it does).
pub fn uniform_batch<R: Rng>(
    rng: &mut R,
    rows: usize,
    (obs_dim, act_dim): (usize, usize),
    rest: impl FnOnce(&Matrix, &Matrix, &mut R) -> (Vec<f32>, Vec<f32>),
) -> Batch {
    let (obs, actions, next_obs) = (uniform(rng, rows, obs_dim), uniform(rng, rows, act_dim), uniform(rng, rows, obs_dim));
    let (rewards, terminals) = rest(&obs, &actions, rng);
    Batch { obs, actions, rewards, next_obs, terminals }
}
