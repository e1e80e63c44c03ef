//! Analyses of finished (or running) runs, read from their run directories only.
//!
//! The start-state-variance analysis (the seed's §4.2, Fig. 4.4 and 6.1): is the spread of
//! Q_pop over start states larger for designs the run never trained on? For every seen design
//! (the run's history) and as many random unseen ones, Q̄(s, ξ) (Q_pop1 averaged over A policy
//! actions) on the same N start states; their mean and standard deviation go to
//! `ssv_seen.csv` and `ssv_unseen.csv` in the run directory, which `coadapt report` draws.

use crate::checkpoint;
use crate::config::at_least;
use crate::session::saved_config;
use crate::fsio::write_atomic;
use crate::RunError;
use coadapt_design::sources::mean_and_std;
use coadapt_design::{sample_rows, StartStateVariance};
use coadapt_nn::Matrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Settings of the start-state-variance analysis.
#[derive(Clone, Debug, PartialEq)]
pub struct SsvParams {
    /// N: start states, drawn with replacement from the run's start-state buffer (seed: 500).
    pub states: usize,
    /// A: policy actions per state (seed: 50).
    pub actions: usize,
    /// Unseen designs, uniform in the bounds (`None`: as many as the run has seen).
    pub unseen: Option<usize>,
    /// Seed of the states, the unseen designs and the actions.
    pub seed: u64,
}

impl Default for SsvParams {
    fn default() -> Self {
        Self { states: 500, actions: 50, unseen: None, seed: 0 }
    }
}

/// One design's row: ξ, then the mean and std of Q̄ over the start states.
#[derive(Clone, Debug, PartialEq)]
pub struct SsvRow {
    /// The design.
    pub xi: Vec<f32>,
    /// Mean of Q̄(s, ξ) over the states.
    pub mean: f32,
    /// Population standard deviation of Q̄(s, ξ) over the states.
    pub std: f32,
}

/// What the analysis found and wrote.
#[derive(Clone, Debug)]
pub struct SsvReport {
    /// The designs the run trained on.
    pub seen: Vec<SsvRow>,
    /// The random designs.
    pub unseen: Vec<SsvRow>,
    /// `ssv_seen.csv` and `ssv_unseen.csv`.
    pub files: [PathBuf; 2],
}

/// Runs the analysis on the newest usable checkpoint of the run in `run_dir` (its logs are not
/// touched) and writes the two CSV files there.
pub fn start_state_variance(run_dir: &Path, p: &SsvParams) -> Result<SsvReport, RunError> {
    for (field, value) in [("states", p.states), ("actions", p.actions), ("unseen", p.unseen.unwrap_or(1))] {
        at_least(field, value, 1)?;
    }
    let cfg = saved_config(run_dir)?.check()?;
    let state = checkpoint::read_latest(run_dir, &cfg)?
        .ok_or_else(|| RunError::corrupt(run_dir, "no checkpoint yet: nothing to analyse"))?;
    let pool = start_state_pool(&state.buffers);
    if pool.rows == 0 || state.history.is_empty() {
        return Err(RunError::corrupt(run_dir, "the checkpoint holds no start states or designs yet"));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
    let states = sample_rows(&pool, p.states, &mut rng);
    let seen: Vec<Vec<f32>> = state.history.iter().map(|r| r.xi.clone()).collect();
    let space = cfg.env.design_space();
    let unseen: Vec<Vec<f32>> = (0..p.unseen.unwrap_or(seen.len())).map(|_| space.sample(&mut rng)).collect();
    let mut source = StartStateVariance::new(&state.pop.policy, &state.pop.q1, p.actions)?;
    let mut rows = |designs: &[Vec<f32>]| -> Vec<SsvRow> {
        designs
            .iter()
            .map(|xi| {
                let values = source.state_values(&Matrix::from_vec(1, xi.len(), xi.clone()), &states, &mut rng);
                let (mean, std) = mean_and_std(values.iter().copied());
                SsvRow { xi: xi.clone(), mean, std }
            })
            .collect()
    };
    let (seen, unseen) = (rows(&seen), rows(&unseen));
    let files = [run_dir.join("ssv_seen.csv"), run_dir.join("ssv_unseen.csv")];
    for (file, rows) in files.iter().zip([&seen, &unseen]) {
        write_atomic(file, csv(rows, space.dim()).as_bytes()).map_err(|e| RunError::io(file, e))?;
    }
    Ok(SsvReport { seen, unseen, files })
}

/// `design,xi_0,…,mean,std`, one line per design, numbered from 1 (seen ones as in `designs.csv`).
fn csv(rows: &[SsvRow], dim: usize) -> String {
    let mut out = String::from("design");
    (0..dim).for_each(|i| write!(out, ",xi_{i}").expect("writing to a String"));
    out.push_str(",mean,std\n");
    for (i, r) in rows.iter().enumerate() {
        write!(out, "{}", i + 1).expect("writing to a String");
        r.xi.iter().for_each(|x| write!(out, ",{x}").expect("writing to a String"));
        writeln!(out, ",{},{}", r.mean, r.std).expect("writing to a String");
    }
    out
}

/// Every start state of the buffers, one per row.
pub(crate) fn start_state_pool(buffers: &coadapt_sac::ReplayBuffers) -> Matrix {
    let states = buffers.start_states();
    let mut pool = Matrix::zeros(states.len(), states.obs_dim());
    for i in 0..states.len() {
        let (obs, _) = states.get(i).expect("index below len");
        pool.row_mut(i).copy_from_slice(obs);
    }
    pool
}
