//! Design-search benchmarks (issue 3 reference: 44 s per full search; goal ≤ 12 s; floor ~6 s).
//!
//! - `pso/overhead`: the swarm bookkeeping alone, 700 particles × 250 iterations, trivial objective.
//! - `deterministic_q/estimate`: one swarm evaluation, 700 candidates × 32 states = 22 400 rows
//!   through the 3×200 policy and Q1 MLPs (obs 23 incl. 6-D ξ, action 6).
//! - `search/full`, `search/early_stop`: the whole baseline exploitation, full budget and with
//!   the early stop. Before timing, the score the early stop loses is printed over a few seeds.
//! - `q_prime/estimate/700x32xT10`: one swarm evaluation of the Q′ source (issue 4): the policy
//!   once per row, then T = 10 dropout passes of Q′ (p = 0.2), 224 000 Q rows. Before timing,
//!   one whole Q′ search (700 × 250, exploit μ − σ; issue 4 goal ≤ 60 s, floor ~32 s) is timed
//!   once, with what a smaller swarm or the early stop finds instead (μ ± σ). A full search is
//!   too long for criterion's 10 samples.

use coadapt_design::{DeterministicQ, EarlyStop, Objective, PolicyQ, PsoParams, QPrime, Schedule, Selection, SelectionParams, Uncertainty};
use coadapt_nn::{Adam, DropoutMasks, DropoutSpec, Grads, Matrix, Mlp, MlpSpec, Precision, Tape};
use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::sync::Once;
use std::time::{Duration, Instant};

const OBS: usize = 23;
const ACTION: usize = 6;
const DESIGN: usize = 6;
const BOUNDS: [(f32, f32); DESIGN] = [(0.5, 2.0); DESIGN];

/// The early stop measured here: 20 iterations without a relative gain of 1e-4.
const EARLY_STOP: EarlyStop = EarlyStop { patience: 20, rel_tol: 1e-4 };

/// Policy (obs → mean ++ log-std) and Q1 (obs ++ action → 1), 3 × 200 ReLU, rlkit init.
fn nets(rng: &mut ChaCha8Rng) -> (Mlp, Mlp) {
    let policy = Mlp::new(&MlpSpec::rlkit(OBS, vec![200; 3], 2 * ACTION), rng);
    (policy, Mlp::new(&MlpSpec::rlkit(OBS + ACTION, vec![200; 3], 1), rng))
}

/// [`nets`] with Q1 fitted to [`landscape`], so that the search has something to find, as with a
/// trained critic (the timing does not depend on the values).
fn fitted_nets(rng: &mut ChaCha8Rng) -> (Mlp, Mlp) {
    let (policy, mut q) = nets(rng);
    fit(&mut q, None, rng);
    (policy, q)
}

/// Q′'s dropout in the Q′ benches: the seed's p = 0.2 on every hidden layer.
const Q_PRIME_DROPOUT: DropoutSpec = DropoutSpec { p: 0.2, last_hidden: true };

/// The design optimum of [`landscape`]: some coordinates near a bound, some inside.
const OPTIMUM: [f32; DESIGN] = [1.3, 0.7, 1.9, 0.6, 1.1, 1.5];

/// A bowl around [`OPTIMUM`] with ripples (local maxima) and a small state and action part.
fn landscape(input: &[f32]) -> f32 {
    let xi = &input[OBS - DESIGN..OBS];
    let design: f32 = xi.iter().zip(&OPTIMUM).map(|(x, c)| -(x - c).powi(2) + 0.05 * (12.0 * (x - c)).cos()).sum();
    design + 0.1 * input[0] + 0.05 * input[OBS]
}

/// 1500 Adam steps of mean squared error on fresh random inputs, batch 256, with per-sample
/// dropout masks when `dropout` is given (as Q′ is trained).
fn fit(q: &mut Mlp, dropout: Option<&DropoutSpec>, rng: &mut ChaCha8Rng) {
    let (mut tape, mut grads, mut adam) = (Tape::new(), Grads::zeros_like(q), Adam::new(q, 1e-3));
    let mut masks = dropout.map(|d| DropoutMasks::sample(d, q, 256, rng));
    let mut grad_out = Matrix::zeros(256, 1);
    for _ in 0..1500 {
        let mut x = Matrix::zeros(256, OBS + ACTION);
        for row in x.data.chunks_exact_mut(OBS + ACTION) {
            row.iter_mut().for_each(|v| *v = rng.random_range(-1.0..1.0));
            row[OBS - DESIGN..OBS].iter_mut().for_each(|v| *v = rng.random_range(0.5..2.0));
        }
        if let (Some(m), Some(d)) = (masks.as_mut(), dropout) {
            m.resample(d, q, 256, rng);
        }
        let out = q.forward(&x, masks.as_ref(), &mut tape);
        for ((g, y), row) in grad_out.data.iter_mut().zip(&out.data).zip(x.data.chunks_exact(OBS + ACTION)) {
            *g = 2.0 * (y - landscape(row)) / 256.0;
        }
        grads.zero();
        q.backward(&tape, &grad_out, &mut grads, None);
        adam.step(q, &grads);
    }
}

/// A pool of start states: random observations ending with a random design.
fn start_states(rng: &mut ChaCha8Rng) -> Matrix {
    let data = (0..300 * OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
    Matrix::from_vec(300, OBS, data)
}

fn selection(early_stop: Option<EarlyStop>) -> Selection {
    swarm_selection(Objective::Mean, PsoParams { early_stop, ..PsoParams::default() })
}

fn swarm_selection(exploit: Objective, pso: PsoParams) -> Selection {
    let params = SelectionParams { schedule: Schedule::Alternate, exploit, pso, ..SelectionParams::default() };
    params.check().expect("valid bench settings")
}

fn pso_overhead(c: &mut Criterion) {
    let pso = PsoParams::default().check().expect("reference settings are valid");
    let target = [1.3f32, 0.7, 1.9, 0.6, 1.1, 1.5];
    c.bench_function("pso/overhead/700x250", |b| {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        b.iter(|| {
            let mut sphere = |x: &Matrix, scores: &mut Vec<f32>| {
                let rows = x.data.chunks_exact(DESIGN);
                scores.extend(rows.map(|r| -r.iter().zip(&target).map(|(a, t)| (a - t) * (a - t)).sum::<f32>()));
            };
            black_box(pso.maximize(&BOUNDS, &mut sphere, &mut rng).expect("valid bounds"))
        })
    });
}

fn estimate(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (policy, q) = nets(&mut rng);
    let states = coadapt_design::sample_rows(&start_states(&mut rng), 32, &mut rng);
    let designs = random_designs(&mut rng);
    let mut source = DeterministicQ::new(PolicyQ::new(&policy, &q, ACTION).expect("matching nets"));
    let (mut mu, mut sigma) = (Vec::new(), Vec::new());
    c.bench_function("deterministic_q/estimate/700x32", |b| b.iter(|| source.estimate(&designs, &states, &mut rng, &mut mu, &mut sigma)));
}

/// One exploitation search; returns (best μ, iterations, seconds).
fn search_once(selection: &Selection, policy: &Mlp, q: &Mlp, pool: &Matrix, seed: u64) -> (f32, usize, f64) {
    let mut source = DeterministicQ::new(PolicyQ::new(policy, q, ACTION).expect("matching nets"));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let start = Instant::now();
    let choice = selection.select_design(0, &mut source, &BOUNDS, pool, &[], &mut rng).expect("valid search");
    let search = choice.search.expect("exploitation searches");
    (choice.mu, search.iterations, start.elapsed().as_secs_f64())
}

/// Prints what the early stop saves and loses against the full budget, over a few seeds. The
/// loss is also given as a share of the gain of a full search over the average random design.
fn report_early_stop(policy: &Mlp, q: &Mlp, pool: &Matrix) {
    let (full, early) = (selection(None), selection(Some(EARLY_STOP)));
    let mut source = DeterministicQ::new(PolicyQ::new(policy, q, ACTION).expect("matching nets"));
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let states = coadapt_design::sample_rows(pool, 32, &mut rng);
    let (mut mu, mut sigma) = (Vec::new(), Vec::new());
    source.estimate(&random_designs(&mut rng), &states, &mut rng, &mut mu, &mut sigma);
    let mu_random = mu.iter().sum::<f32>() / mu.len() as f32;
    eprintln!("mean mu of 700 random designs: {mu_random:.5}");
    for seed in 0..3 {
        let (mu_full, _, t_full) = search_once(&full, policy, q, pool, seed);
        let (mu_early, iterations, t_early) = search_once(&early, policy, q, pool, seed);
        eprintln!(
            "seed {seed}: full mu {mu_full:.5} in {t_full:.2} s; early stop mu {mu_early:.5} after {iterations} \
             iterations in {t_early:.2} s (lost {:.5} = {:.2}% of the full search's gain over random)",
            mu_full - mu_early,
            100.0 * (mu_full - mu_early) / (mu_full - mu_random)
        );
    }
}

/// 700 designs uniform in [`BOUNDS`].
fn random_designs(rng: &mut ChaCha8Rng) -> Matrix {
    Matrix::from_vec(700, DESIGN, (0..700 * DESIGN).map(|_| rng.random_range(0.5..2.0)).collect())
}

fn search(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (policy, q) = fitted_nets(&mut rng);
    let pool = start_states(&mut rng);
    let mut group = c.benchmark_group("search");
    group.sample_size(10).warm_up_time(Duration::from_millis(1)).measurement_time(Duration::from_secs(1));
    let full = selection(None);
    group.bench_function("full", |b| b.iter(|| search_once(&full, &policy, &q, &pool, 7)));
    let early = selection(Some(EARLY_STOP));
    let report = Once::new();
    group.bench_function("early_stop", |b| {
        report.call_once(|| report_early_stop(&policy, &q, &pool));
        b.iter(|| search_once(&early, &policy, &q, &pool, 7))
    });
    group.finish();
}

/// One Q′ exploitation (μ − σ) search; returns (μ, σ, iterations, seconds).
fn q_prime_search_once(selection: &Selection, policy: &Mlp, q: &Mlp, pool: &Matrix, seed: u64) -> (f32, f32, usize, f64) {
    let mut source = QPrime::new(policy, q, ACTION, Q_PRIME_DROPOUT, 10).expect("matching nets");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let start = Instant::now();
    let choice = selection.select_design(0, &mut source, &BOUNDS, pool, &[], &mut rng).expect("valid search");
    let iterations = choice.search.expect("exploitation searches").iterations;
    (choice.mu, choice.sigma, iterations, start.elapsed().as_secs_f64())
}

/// Times one full Q′ search and prints what smaller budgets find instead.
fn report_q_prime_search(policy: &Mlp, q: &Mlp, pool: &Matrix) {
    let lcb = Objective::Lcb { lambda: 1.0 };
    let budgets = [
        ("700x250 (full)", PsoParams::default()),
        ("700x250 + early stop", PsoParams { early_stop: Some(EARLY_STOP), ..PsoParams::default() }),
        ("350x125", PsoParams { particles: 350, iterations: 125, ..PsoParams::default() }),
        ("200x60 (cpu preset)", PsoParams { particles: 200, iterations: 60, ..PsoParams::default() }),
    ];
    for (label, pso) in budgets {
        let (mu, sigma, iterations, seconds) = q_prime_search_once(&swarm_selection(lcb, pso), policy, q, pool, 7);
        eprintln!(
            "q_prime search {label}: mu {mu:.5} +- sigma {sigma:.5} (mu - sigma {:.5}), {iterations} iterations, {seconds:.1} s",
            mu - sigma
        );
    }
    let [policy, q] = [policy, q].map(|net| net.clone().with_precision(Precision::Bf16));
    let (mu, sigma, iterations, seconds) = q_prime_search_once(&swarm_selection(lcb, PsoParams::default()), &policy, &q, pool, 7);
    eprintln!("q_prime search 700x250 (full) at bf16: mu {mu:.5} +- sigma {sigma:.5}, {iterations} iterations, {seconds:.1} s");
}

fn q_prime(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (policy, mut q) = nets(&mut rng);
    fit(&mut q, Some(&Q_PRIME_DROPOUT), &mut rng);
    let pool = start_states(&mut rng);
    let states = coadapt_design::sample_rows(&pool, 32, &mut rng);
    let designs = random_designs(&mut rng);
    let mut source = QPrime::new(&policy, &q, ACTION, Q_PRIME_DROPOUT, 10).expect("matching nets");
    let (mut mu, mut sigma) = (Vec::new(), Vec::new());
    let report = Once::new();
    let mut group = c.benchmark_group("q_prime");
    group.sample_size(10);
    group.bench_function("estimate/700x32xT10", |b| {
        report.call_once(|| report_q_prime_search(&policy, &q, &pool));
        b.iter(|| source.estimate(&designs, &states, &mut rng, &mut mu, &mut sigma))
    });
    let [policy, q] = [&policy, &q].map(|net| net.clone().with_precision(Precision::Bf16));
    let mut source = QPrime::new(&policy, &q, ACTION, Q_PRIME_DROPOUT, 10).expect("matching nets");
    group.bench_function("estimate/700x32xT10/bf16", |b| b.iter(|| source.estimate(&designs, &states, &mut rng, &mut mu, &mut sigma)));
    group.finish();
}

criterion_group!(benches, pso_overhead, estimate, search, q_prime);
criterion_main!(benches);
