//! Replay buffers: observation rebuild, memory per transition, sampling, serialisation.

use coadapt_params::Check;
use coadapt_sac::{Batch, Dims, IndividualBuffer, PopulationBuffer, ReplayBuffers, ReplayParams, SacError, StartStates, Transition};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The bodies of the project: 17 robot values, 6 design values, 6 actions.
const DIMS: Dims = Dims { robot_obs: 17, design: 6, action: 6 };

/// Owned transition whose values encode (design, step), so a sampled row can be traced back.
struct Step {
    obs: Vec<f32>,
    action: Vec<f32>,
    reward: f32,
    next_obs: Vec<f32>,
    terminal: bool,
}

impl Step {
    fn new(dims: &Dims, xi: &[f32], design: usize, k: usize) -> Self {
        let tag = (design * 100_000 + k) as f32;
        let robot = |off: f32| (0..dims.robot_obs).map(|j| tag + off + j as f32 * 0.25).collect::<Vec<_>>();
        let with_xi = |mut r: Vec<f32>| {
            r.extend_from_slice(xi);
            r
        };
        Self {
            obs: with_xi(robot(0.0)),
            action: (0..dims.action).map(|j| -tag - j as f32).collect(),
            reward: tag,
            next_obs: with_xi(robot(0.5)),
            terminal: k.is_multiple_of(7),
        }
    }

    fn as_transition(&self) -> Transition<'_> {
        Transition { obs: &self.obs, action: &self.action, reward: self.reward, next_obs: &self.next_obs, terminal: self.terminal }
    }
}

fn xi(design: usize) -> Vec<f32> {
    (0..DIMS.design).map(|j| 0.8 + 0.1 * design as f32 + 0.01 * j as f32).collect()
}

/// Row `row` of `batch` must be exactly the transition `Step::new(.., design, k)` that its reward tags.
fn assert_row_is_pushed_step(batch: &Batch, row: usize) -> usize {
    let tag = batch.rewards[row] as usize;
    let (design, k) = (tag / 100_000, tag % 100_000);
    let step = Step::new(&DIMS, &xi(design), design, k);
    assert_eq!(batch.obs.row(row), &step.obs[..], "obs of row {row}");
    assert_eq!(batch.next_obs.row(row), &step.next_obs[..], "next_obs of row {row}");
    assert_eq!(batch.actions.row(row), &step.action[..], "action of row {row}");
    assert_eq!(batch.terminals[row], f32::from(u8::from(step.terminal)));
    design
}

/// A population buffer with `per_design` transitions of each of `n_designs` designs.
fn population(n_designs: usize, per_design: usize) -> PopulationBuffer {
    let mut pop = PopulationBuffer::new(DIMS);
    for d in 0..n_designs {
        let id = pop.add_design(&xi(d)).unwrap();
        assert_eq!(id as usize, d);
        for k in 0..per_design {
            pop.push(id, &Step::new(&DIMS, &xi(d), d, k).as_transition()).unwrap();
        }
    }
    pop
}

fn sample_pop(pop: &PopulationBuffer, n: usize, seed: u64) -> Batch {
    let mut batch = Batch::default();
    batch.resize(n, &DIMS);
    pop.sample_into(&mut ChaCha8Rng::seed_from_u64(seed), &mut batch, 0..n).unwrap();
    batch
}

#[test]
fn population_rebuilds_each_observation_with_its_own_design() {
    let pop = population(3, 50);
    let batch = sample_pop(&pop, 2000, 1);
    let mut seen = [0usize; 3];
    for row in 0..batch.len() {
        seen[assert_row_is_pushed_step(&batch, row)] += 1;
    }
    assert!(seen.iter().all(|&n| n > 500), "every design is drawn: {seen:?}");
}

#[test]
fn population_memory_per_transition_is_robot_part_plus_id() {
    // 4 · (17 obs + 17 next obs + 6 action + 1 reward) + 1 terminal byte + 4 id bytes.
    assert_eq!(PopulationBuffer::bytes_per_transition(&DIMS), 169);
    let pop = population(2, 1000);
    let table = 2 * DIMS.design * size_of::<f32>();
    assert_eq!(pop.stored_bytes(), 2000 * 169 + table);
    // 14 M transitions fit in 2.4 GB (full observations would need 14e6 · 217 = 3.0 GB).
    assert!(14_000_000 * PopulationBuffer::bytes_per_transition(&DIMS) < 2_400_000_000);
}

#[test]
fn sampling_is_deterministic_and_uniform() {
    let pop = population(1, 10);
    assert_eq!(sample_pop(&pop, 256, 7), sample_pop(&pop, 256, 7));
    assert_ne!(sample_pop(&pop, 256, 7), sample_pop(&pop, 256, 8));
    let batch = sample_pop(&pop, 100_000, 3);
    let mut counts = [0usize; 10];
    batch.rewards.iter().for_each(|&r| counts[r as usize] += 1);
    // Binomial(1e5, 0.1): sd ≈ 95, so ±500 is over 5 sd.
    assert!(counts.iter().all(|&c| c.abs_diff(10_000) < 500), "not uniform: {counts:?}");
}

#[test]
fn push_rejects_a_wrong_design_tail_and_wrong_lengths() {
    let mut pop = PopulationBuffer::new(DIMS);
    let a = pop.add_design(&xi(0)).unwrap();
    let step_of_b = Step::new(&DIMS, &xi(1), 1, 0);
    assert!(matches!(pop.push(a, &step_of_b.as_transition()), Err(SacError::DesignMismatch { what: "obs", .. })));
    let good = Step::new(&DIMS, &xi(0), 0, 0);
    let short = Transition { action: &good.action[..5], ..good.as_transition() };
    assert!(matches!(pop.push(a, &short), Err(SacError::Length { what: "action", expected: 6, found: 5 })));
    assert!(matches!(pop.push(9, &good.as_transition()), Err(SacError::UnknownDesign { id: 9, known: 1 })));
    assert!(matches!(pop.add_design(&[1.0; 5]), Err(SacError::Length { what: "xi", .. })));
    assert!(pop.is_empty());
}

#[test]
fn individual_buffer_is_a_ring_emptied_per_design() {
    let mut ind = IndividualBuffer::new(DIMS, 5).unwrap();
    assert!(matches!(ind.push(&Step::new(&DIMS, &xi(0), 0, 0).as_transition()), Err(SacError::NoDesign)));
    ind.start_design(&xi(0)).unwrap();
    for k in 0..8 {
        ind.push(&Step::new(&DIMS, &xi(0), 0, k).as_transition()).unwrap();
    }
    assert_eq!(ind.len(), 5);
    let mut batch = Batch::default();
    batch.resize(500, &DIMS);
    ind.sample_into(&mut ChaCha8Rng::seed_from_u64(0), &mut batch, 0..500).unwrap();
    let mut ks: Vec<usize> = batch.rewards.iter().map(|&r| r as usize).collect();
    ks.sort();
    ks.dedup();
    assert_eq!(ks, vec![3, 4, 5, 6, 7], "the 3 oldest were overwritten");
    (0..500).for_each(|row| assert_eq!(assert_row_is_pushed_step(&batch, row), 0));
    ind.start_design(&xi(1)).unwrap();
    assert!(ind.is_empty());
    assert!(matches!(ind.sample_into(&mut ChaCha8Rng::seed_from_u64(0), &mut batch, 0..1), Err(SacError::Empty { .. })));
}

fn filled_replay(params: &ReplayParams) -> ReplayBuffers {
    let mut buffers = ReplayBuffers::new(DIMS, &params.clone().check().unwrap());
    for d in 0..3 {
        let id = buffers.start_design(&xi(d)).unwrap();
        for episode in 0..2 {
            let first = Step::new(&DIMS, &xi(d), d, episode * 40);
            buffers.push_start_state(&first.obs).unwrap();
            for k in episode * 40..(episode + 1) * 40 {
                buffers.push(&Step::new(&DIMS, &xi(d), d, k).as_transition()).unwrap();
            }
        }
        assert_eq!(buffers.current_design(), Some(id));
    }
    buffers
}

#[test]
fn individual_batch_is_26_population_then_230_individual_rows() {
    let buffers = filled_replay(&ReplayParams::default());
    assert_eq!(buffers.population().len(), 240);
    assert_eq!(buffers.individual().len(), 80);
    let mut batch = Batch::default();
    buffers.individual_batch(&mut ChaCha8Rng::seed_from_u64(5), &mut batch).unwrap();
    assert_eq!(batch.len(), 256);
    let designs: Vec<usize> = (0..256).map(|row| assert_row_is_pushed_step(&batch, row)).collect();
    assert!(designs[26..].iter().all(|&d| d == 2), "individual rows are all of the current design");
    assert!(designs[..26].iter().any(|&d| d != 2), "population rows come from every design");
    buffers.population_batch(&mut ChaCha8Rng::seed_from_u64(5), &mut batch).unwrap();
    assert_eq!(batch.len(), 256);
}

#[test]
fn replay_params_errors_name_the_field() {
    let bad = ReplayParams { pop_batch: 0, ..Default::default() };
    let err = bad.check().expect_err("pop_batch = 0");
    assert_eq!((err.field.as_str(), err.allowed.as_str()), ("pop_batch", "must be >= 1"));
    let parsed: ReplayParams = serde_json::from_str(r#"{"pop_batch": 128}"#).unwrap();
    assert_eq!(parsed, ReplayParams { pop_batch: 128, ..Default::default() });
    assert!(serde_json::from_str::<ReplayParams>(r#"{"pop_bach": 128}"#).is_err(), "unknown keys are rejected");
}

#[test]
fn start_states_keep_design_ids_and_sample_deterministically() {
    let buffers = filled_replay(&ReplayParams::default());
    let starts = buffers.start_states();
    assert_eq!(starts.len(), 6);
    let (obs, id) = starts.get(3).unwrap();
    assert_eq!(id, 1);
    assert_eq!(obs, &Step::new(&DIMS, &xi(1), 1, 40).obs[..]);
    let mut a = coadapt_nn::Matrix::default();
    let mut b = coadapt_nn::Matrix::default();
    starts.sample_into(32, &mut ChaCha8Rng::seed_from_u64(2), &mut a).unwrap();
    starts.sample_into(32, &mut ChaCha8Rng::seed_from_u64(2), &mut b).unwrap();
    assert_eq!((a.rows, a.cols), (32, 23));
    assert_eq!(a, b);
    assert!(matches!(StartStates::new(23).push(0, &[0.0; 22]), Err(SacError::Length { .. })));
}

fn bytes_of(buffers: &ReplayBuffers) -> Vec<u8> {
    let mut bytes = Vec::new();
    buffers.write_to(&mut bytes).unwrap();
    bytes
}

#[test]
fn serialisation_round_trips_exactly() {
    let params = ReplayParams { individual_capacity: 50, ..Default::default() };
    let buffers = filled_replay(&params);
    let bytes = bytes_of(&buffers);
    let valid = params.check().unwrap();
    let restored = ReplayBuffers::read_from(&mut bytes.as_slice(), &valid).unwrap();
    assert_eq!(restored, buffers);
    let (mut x, mut y) = (Batch::default(), Batch::default());
    buffers.individual_batch(&mut ChaCha8Rng::seed_from_u64(9), &mut x).unwrap();
    restored.individual_batch(&mut ChaCha8Rng::seed_from_u64(9), &mut y).unwrap();
    assert_eq!(x, y, "a restored ring samples the same transitions");
    // Each buffer alone, too.
    let mut pop_bytes = Vec::new();
    buffers.population().write_to(&mut pop_bytes).unwrap();
    assert_eq!(&PopulationBuffer::read_from(&mut pop_bytes.as_slice()).unwrap(), buffers.population());
}

#[test]
fn truncated_or_corrupt_input_is_an_error_not_a_panic() {
    let params = ReplayParams { individual_capacity: 50, ..Default::default() };
    let bytes = bytes_of(&filled_replay(&params));
    let valid = params.check().unwrap();
    for cut in (0..bytes.len()).step_by(97).chain([bytes.len() - 1]) {
        let err = ReplayBuffers::read_from(&mut &bytes[..cut], &valid).unwrap_err();
        assert!(matches!(err, SacError::Corrupt { .. }), "cut at {cut}: {err}");
    }
    for pos in (0..bytes.len()).step_by(31) {
        let mut flipped = bytes.clone();
        flipped[pos] ^= 0x10;
        assert!(ReplayBuffers::read_from(&mut flipped.as_slice(), &valid).is_err(), "flip at byte {pos} went unnoticed");
    }
    let other = ReplayParams { individual_capacity: 60, ..Default::default() }.check().unwrap();
    assert!(matches!(ReplayBuffers::read_from(&mut bytes.as_slice(), &other), Err(SacError::Corrupt { .. })));
}

/// A corrupt length field must not make the reader allocate what it claims before data arrives.
#[test]
fn huge_claimed_lengths_fail_without_allocating() {
    let mut pop_bytes = Vec::new();
    population(1, 3).write_to(&mut pop_bytes).unwrap();
    // Header: magic (8), version (4), dims (3 × 8), capacity (8), head (8), len (8): set len and
    // head to 2^40 (a ~180 TB claim).
    let mut forged = pop_bytes.clone();
    forged[44..52].copy_from_slice(&(1u64 << 40).to_le_bytes());
    forged[52..60].copy_from_slice(&(1u64 << 40).to_le_bytes());
    assert!(matches!(PopulationBuffer::read_from(&mut forged.as_slice()), Err(SacError::Corrupt { .. })));
}
