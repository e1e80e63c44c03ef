//! Analyses of finished (or running) runs, read from their run directories only.
//!
//! The start-state-variance analysis (the seed's §4.2, Fig. 4.3, 4.4 and 6.1): is the spread
//! of Q_pop over start states larger for designs the run never trained on? For every seen
//! design (the run's history) and as many random unseen ones, Q̄(s, ξ) (Q_pop1 averaged over A
//! policy actions) on the same N start states; their mean and standard deviation go to
//! `ssv_seen.csv` and `ssv_unseen.csv` in the run directory, each value to `ssv_states.csv`,
//! and `coadapt report` draws them. It reads the newest checkpoint, or with
//! [`SsvParams::at_design`] the networks as they were after that many designs (the seed trains
//! Q on 10 designs, then compares seen and unseen ones), whose files then carry the count in
//! their name (`ssv_seen-at-design-10.csv`).
//!
//! [`surrogate`]: how well the learned Q predicts a design's value (issue 28).

pub mod surrogate;

use crate::ConfigError;
use crate::RunError;
use crate::checkpoint::{self, Networks};
use crate::fsio::write_atomic;
use crate::session::saved_config;
use coadapt_design::sources::mean_and_std;
use coadapt_design::{StartStateVariance, sample_rows};
use coadapt_nn::Matrix;
use coadapt_params::{at_least, at_most};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Settings of the start-state-variance analysis.
#[derive(Clone, Debug, PartialEq)]
pub struct SsvParams {
    /// N: start states, drawn with replacement from the run's start-state buffer (seed: 500).
    /// N × A is at most 10^6.
    pub states: usize,
    /// A: policy actions per state (seed: 50).
    pub actions: usize,
    /// Unseen designs, uniform in the bounds (`None`: as many as the run has seen); at most
    /// 100,000.
    pub unseen: Option<usize>,
    /// Seed of the states, the unseen designs and the actions.
    pub seed: u64,
    /// Analyse the networks after this many designs (their design-boundary snapshot), the
    /// first this many designs being the seen ones; `None`: the newest checkpoint.
    pub at_design: Option<usize>,
}

/// Bounds of [`SsvParams`]: one design's N × A rows go through Q in one pass (10^6 rows of
/// 256-wide layers are ~1 GB a layer), and the unseen designs.
const MAX_STATE_ACTIONS: usize = 1_000_000;
const MAX_UNSEEN: usize = 100_000;

/// Every size at least 1 and within its bound.
fn check_sizes(p: &SsvParams) -> Result<(), coadapt_params::Invalid> {
    let unseen = p.unseen.unwrap_or(1);
    for (field, value) in [("states", p.states), ("actions", p.actions), ("unseen", unseen), ("at_design", p.at_design.unwrap_or(1))] {
        at_least(field, value, 1)?;
    }
    at_most("unseen", unseen, MAX_UNSEEN, "a sane analysis")?;
    at_most("states", p.states, MAX_STATE_ACTIONS, "a sane analysis")?;
    at_most("actions", p.actions, MAX_STATE_ACTIONS / p.states, "states × actions ≤ 10^6, one pass of Q per design")
}

impl Default for SsvParams {
    fn default() -> Self {
        Self { states: 500, actions: 50, unseen: None, seed: 0, at_design: None }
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
    /// Q̄(s, ξ) on each start state, in the order of the draw (the same states for every
    /// design).
    pub values: Vec<f32>,
}

/// What the analysis found and wrote.
#[derive(Clone, Debug)]
pub struct SsvReport {
    /// The designs the run trained on.
    pub seen: Vec<SsvRow>,
    /// The random designs.
    pub unseen: Vec<SsvRow>,
    /// Training episodes the analysed networks had had.
    pub global_episode: u64,
    /// `ssv_seen.csv`, `ssv_unseen.csv` and `ssv_states.csv` (with the design count in their
    /// names for [`SsvParams::at_design`]).
    pub files: [PathBuf; 3],
}

/// The analysis's file `stem` (`ssv_seen`, …) for the networks after `at_design` designs.
pub fn ssv_file_name(stem: &str, at_design: Option<usize>) -> String {
    match at_design {
        None => format!("{stem}.csv"),
        Some(k) => format!("{stem}-at-design-{k}.csv"),
    }
}

/// Runs the analysis on the newest usable checkpoint of the run in `run_dir`, or on its
/// snapshot after `p.at_design` designs (its logs are not touched), and writes the three CSV
/// files there.
pub fn start_state_variance(run_dir: &Path, p: &SsvParams) -> Result<SsvReport, RunError> {
    check_sizes(p).map_err(ConfigError::from)?;
    let cfg = saved_config(run_dir)?.check()?;
    let networks = match p.at_design {
        Some(k) => checkpoint::read_snapshot(run_dir, &cfg, k)?,
        None => {
            checkpoint::read_latest(run_dir, &cfg)?.ok_or_else(|| RunError::corrupt(run_dir, "no checkpoint yet: nothing to analyse"))?
        }
    };
    let Networks { pop, start_states, designs: seen, global_episode, .. } = networks;
    let pool = start_states.to_matrix();
    if pool.rows == 0 || seen.is_empty() {
        return Err(RunError::corrupt(run_dir, "the checkpoint holds no start states or designs yet"));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
    let states = sample_rows(&pool, p.states, &mut rng);
    let space = cfg.env().design_space();
    let unseen: Vec<Vec<f32>> = (0..p.unseen.unwrap_or(seen.len())).map(|_| space.sample(&mut rng)).collect();
    let mut source = StartStateVariance::new(&pop.policy, &pop.q1.net, p.actions)?;
    let (seen, unseen) = (design_rows(&mut source, &seen, &states, &rng), design_rows(&mut source, &unseen, &states, &rng));
    let files = ["ssv_seen", "ssv_unseen", "ssv_states"].map(|stem| run_dir.join(ssv_file_name(stem, p.at_design)));
    let texts = [csv(&seen, space.dim()), csv(&unseen, space.dim()), states_csv(&seen, &unseen)];
    for (file, text) in files.iter().zip(texts) {
        write_atomic(file, text.as_bytes()).map_err(|e| RunError::io(file, e))?;
    }
    Ok(SsvReport { seen, unseen, global_episode, files })
}

/// Each design's row on `states`. Every design reads the same action noise, from a copy of
/// `noise`: designs, the seen against the unseen above all, are compared on common random
/// numbers, one design at a time (its N × A rows are one pass of Q).
fn design_rows(source: &mut StartStateVariance<'_>, designs: &[Vec<f32>], states: &Matrix, noise: &ChaCha8Rng) -> Vec<SsvRow> {
    designs
        .iter()
        .map(|xi| {
            let values = source.state_values(&Matrix::from_vec(1, xi.len(), xi.clone()), states, &mut noise.clone()).to_vec();
            let (mean, std) = mean_and_std(values.iter().copied());
            SsvRow { xi: xi.clone(), mean, std, values }
        })
        .collect()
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

/// `set,design,state,q`: Q̄(s, ξ) of every design (numbered as in its set's CSV) on every
/// start state, for the distribution over start states (the seed's Fig. 4.3).
fn states_csv(seen: &[SsvRow], unseen: &[SsvRow]) -> String {
    let mut out = String::from("set,design,state,q\n");
    for (set, rows) in [("seen", seen), ("unseen", unseen)] {
        for (i, r) in rows.iter().enumerate() {
            for (s, q) in r.values.iter().enumerate() {
                writeln!(out, "{set},{i},{s},{q}").expect("writing to a String");
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Config, RunState};

    /// Bug: each design drew its own action noise from the advancing stream, so designs (seen
    /// and unseen) were compared on different random numbers, against the promise of
    /// `StartStateVariance`. Now a design's row does not depend on the designs before it.
    #[test]
    fn every_design_is_scored_on_the_same_action_noise() {
        let cfg = Config::load("smoke").unwrap().check().unwrap();
        let s = RunState::new(&cfg);
        let mut source = StartStateVariance::new(&s.pop.policy, &s.pop.q1.net, 4).unwrap();
        let dim = s.pop.policy.obs_dim();
        let states = Matrix::from_vec(3, dim, (0..3 * dim).map(|i| (i as f32 * 0.7).sin()).collect());
        let (a, b) = (vec![1.0; 6], vec![1.5; 6]);
        let rows = design_rows(&mut source, &[a.clone(), b, a], &states, &ChaCha8Rng::seed_from_u64(0));
        assert_eq!(rows[0], rows[2]);
        assert_ne!(rows[0].values, rows[1].values);
    }
}
