//! Design selection: objectives, schedules, the random draw, the deterministic-Q source and its
//! batched evaluation, and the config.

use coadapt_design::{
    DesignChoice, DeterministicQ, Masks, Objective, Phase, PolicyQ, PolicyQError, PsoParams, Schedule, SelectError, Selection,
    SelectionParams, Uncertainty, substitute_designs,
};
use coadapt_nn::{Matrix, Mlp, MlpSpec, Tape};
use coadapt_params::Invalid;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A 1-D toy with two optima: a safe one (μ 1.0, σ 0.05 at ξ = 0.25) and a risky one (μ 0.9,
/// σ 0.5 at ξ = 0.75). States are ignored.
struct TwoBumps;

impl TwoBumps {
    fn bump(x: f32, at: f32) -> f32 {
        (-((x - at) / 0.05).powi(2)).exp()
    }
}

impl Uncertainty for TwoBumps {
    fn name(&self) -> &'static str {
        "two-bumps"
    }

    fn estimate(&mut self, designs: &Matrix, _: &Matrix, _: &mut ChaCha8Rng, mu: &mut Vec<f32>, sigma: &mut Vec<f32>) {
        let safe = |x: f32| Self::bump(x, 0.25);
        let risky = |x: f32| Self::bump(x, 0.75);
        mu.clear();
        mu.extend(designs.data.iter().map(|&x| 1.0 * safe(x) + 0.9 * risky(x)));
        sigma.clear();
        sigma.extend(designs.data.iter().map(|&x| 0.05 * safe(x) + 0.5 * risky(x)));
    }
}

fn pool(rows: usize, cols: usize, seed: u64) -> Matrix {
    use rand::Rng;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Matrix::from_vec(rows, cols, (0..rows * cols).map(|_| rng.random_range(-1.0..1.0)).collect())
}

fn selection(explore: Objective, exploit: Objective, schedule: Schedule) -> Selection {
    let pso = PsoParams { particles: 100, iterations: 60, ..PsoParams::default() };
    SelectionParams { explore, exploit, schedule, pso, ..SelectionParams::default() }.check().unwrap()
}

/// Chooses with `objective` in the exploitation phase (step 0 of `alternate`).
fn choose(objective: Objective, source: &mut dyn Uncertainty, seed: u64) -> DesignChoice {
    let s = selection(Objective::Random, objective, Schedule::Alternate);
    s.select_design(0, source, &[(0.0, 1.0)], &pool(10, 3, 0), &[], &mut ChaCha8Rng::seed_from_u64(seed)).unwrap()
}

#[test]
fn ucb_picks_the_uncertain_optimum_where_lcb_and_mean_pick_the_safe_one() {
    let ucb = choose(Objective::Ucb { lambda: 1.0 }, &mut TwoBumps, 1);
    let lcb = choose(Objective::Lcb { lambda: 1.0 }, &mut TwoBumps, 1);
    let mean = choose(Objective::Mean, &mut TwoBumps, 1);
    assert!((ucb.xi[0] - 0.75).abs() < 0.01, "ucb chose {:?}", ucb.xi);
    assert!((lcb.xi[0] - 0.25).abs() < 0.01, "lcb chose {:?}", lcb.xi);
    assert!((mean.xi[0] - 0.25).abs() < 0.01, "mean chose {:?}", mean.xi);
    assert!((ucb.mu - 0.9).abs() < 1e-3 && (ucb.sigma - 0.5).abs() < 1e-3);
    assert!((lcb.mu - 1.0).abs() < 1e-3 && (lcb.sigma - 0.05).abs() < 1e-3);
}

#[test]
fn the_choice_is_the_searchs_best_with_its_mu_and_sigma() {
    let objective = Objective::Ucb { lambda: 2.0 };
    let choice = choose(objective, &mut TwoBumps, 2);
    let search = choice.search.as_ref().expect("ucb searches");
    assert_eq!(choice.xi, search.best);
    assert_eq!(objective.score(choice.mu, choice.sigma), Some(search.best_score));
    assert_eq!((choice.phase, choice.objective), (Phase::Exploit, objective));
    assert_eq!(choice.start_states.rows, 32);
}

/// A sampling source as Q′ is one: each `estimate` draws one random "posterior sample" (a phase
/// φ, as Q′ draws one mask per pass) shared by every candidate, and μ(ξ) = sin(8ξ + φ): a
/// different function of ξ for every draw, 0 on average. It records every φ it drew.
#[derive(Default)]
struct OnePhasePerDraw {
    phases: Vec<f32>,
}

impl Uncertainty for OnePhasePerDraw {
    fn name(&self) -> &'static str {
        "one-phase-per-draw"
    }

    fn estimate(&mut self, designs: &Matrix, _: &Matrix, rng: &mut ChaCha8Rng, mu: &mut Vec<f32>, sigma: &mut Vec<f32>) {
        use rand::Rng;
        let phase = rng.random_range(0.0..std::f32::consts::TAU);
        self.phases.push(phase);
        mu.clear();
        mu.extend(designs.data.iter().map(|&x| (8.0 * x + phase).sin()));
        sigma.clear();
        sigma.resize(designs.rows, 0.0);
    }
}

/// Chooses by μ with the given mask policy; returns the choice and the phases the source drew.
fn choose_with_masks(masks: Masks, seed: u64) -> (DesignChoice, Vec<f32>) {
    let pso = PsoParams { particles: 20, iterations: 15, ..PsoParams::default() };
    let s = SelectionParams { exploit: Objective::Mean, masks, pso, ..SelectionParams::default() }.check().unwrap();
    let mut source = OnePhasePerDraw::default();
    let choice = s.select_design(0, &mut source, &[(0.0, 1.0)], &pool(10, 3, 0), &[], &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
    (choice, source.phases)
}

/// Regression (issue 10 §2): every swarm evaluation drew fresh dropout masks, so each PSO
/// iteration maximised another function. With `masks = "per-search"` (the default) one draw
/// serves every candidate and iteration of a search; `"per-evaluation"` keeps the old
/// behaviour. Either way μ and σ of the choice come from one more, fresh draw.
#[test]
fn a_search_replays_one_draw_per_search_or_draws_anew_per_evaluation() {
    let (choice, phases) = choose_with_masks(Masks::PerSearch, 3);
    let (search, last) = phases.split_at(phases.len() - 1);
    assert_eq!(search.len(), choice.search.as_ref().unwrap().iterations);
    assert!(search.iter().all(|&p| p == search[0]), "one draw for the whole search: {search:?}");
    assert_ne!(last[0], search[0], "the choice's μ is estimated on a fresh draw");
    assert_eq!(choice.mu, (8.0 * choice.xi[0] + last[0]).sin());

    let (_, phases) = choose_with_masks(Masks::PerEvaluation, 3);
    let mut distinct = phases.clone();
    distinct.sort_by(f32::total_cmp);
    distinct.dedup();
    assert_eq!(distinct.len(), phases.len(), "a fresh draw per evaluation");
}

/// Regression (issue 10 §2, the winner's curse): the μ logged for a chosen design was the
/// search's own best score, the luckiest of its draws, so it overstated μ (here every draw's μ
/// peaks at 1 while the true mean is 0 everywhere). The logged μ is now a fresh, unbiased
/// estimate: over many searches it averages to the true 0, while the searches' best scores sit
/// near the peak.
#[test]
fn the_logged_mu_is_unbiased_where_the_searchs_best_score_is_not() {
    for masks in [Masks::PerSearch, Masks::PerEvaluation] {
        let choices: Vec<DesignChoice> = (0..200).map(|seed| choose_with_masks(masks, seed).0).collect();
        let best = choices.iter().map(|c| c.search.as_ref().unwrap().best_score).sum::<f32>() / 200.0;
        let logged = choices.iter().map(|c| c.mu).sum::<f32>() / 200.0;
        assert!(best > 0.95, "{masks:?}: the searches' best scores average {best}");
        // μ of a fresh draw at any ξ is sin(u), u uniform: mean 0, sd 0.71, so the mean of 200
        // is within ±0.2 with probability > 0.99995.
        assert!(logged.abs() < 0.2, "{masks:?}: the logged μ averages {logged}");
    }
}

#[test]
fn objectives_score_mu_plus_minus_lambda_sigma() {
    assert_eq!(Objective::Mean.score(2.0, 0.5), Some(2.0));
    assert_eq!(Objective::Ucb { lambda: 3.0 }.score(2.0, 0.5), Some(3.5));
    assert_eq!(Objective::Lcb { lambda: 3.0 }.score(2.0, 0.5), Some(0.5));
    assert_eq!(Objective::Random.score(2.0, 0.5), None);
}

#[test]
fn schedules_yield_the_specified_phases() {
    use Phase::{Exploit as X, Explore as R};
    let phases = |s: Schedule| (0..7).map(|i| s.phase(i)).collect::<Vec<_>>();
    assert_eq!(phases(Schedule::Alternate), [X, R, X, R, X, R, X]);
    assert_eq!(phases(Schedule::Ratio { explore: 1 }), phases(Schedule::Alternate));
    assert_eq!(phases(Schedule::Ratio { explore: 2 }), [X, R, R, X, R, R, X]);
    assert_eq!(phases(Schedule::Ratio { explore: 3 }), [X, R, R, R, X, R, R]);
    assert_eq!(phases(Schedule::ExploreOnly), [R; 7]);
}

#[test]
fn baseline_alternates_searching_mu_and_drawing_at_random() {
    let s = SelectionParams::default().check().unwrap();
    assert_eq!(s.objective(s.phase(0)), Objective::Mean);
    assert_eq!(s.objective(s.phase(1)), Objective::Random);
    assert_eq!(s.params().start_states, 32);
}

#[test]
fn random_designs_are_uniform_within_bounds_and_deterministic() {
    let bounds = [(0.5, 2.0), (-1.0, 3.0)];
    let s = selection(Objective::Random, Objective::Mean, Schedule::ExploreOnly);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let states = pool(5, 4, 1);
    let draws: Vec<DesignChoice> = (0..4000).map(|i| s.select_design(i, &mut TwoBumps, &bounds, &states, &[], &mut rng).unwrap()).collect();
    for (j, &(lo, hi)) in bounds.iter().enumerate() {
        let mut bins = [0usize; 10];
        for d in &draws {
            assert!((lo..=hi).contains(&d.xi[j]), "{} outside [{lo}, {hi}]", d.xi[j]);
            bins[(((d.xi[j] - lo) / (hi - lo) * 10.0) as usize).min(9)] += 1;
        }
        // 400 expected per bin, binomial sd ≈ 19: five sd either side.
        assert!(bins.iter().all(|&n| (305..=495).contains(&n)), "dimension {j} bins {bins:?}");
    }
    let again = s.select_design(0, &mut TwoBumps, &bounds, &states, &[], &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    assert_eq!(again, draws[0]);
    let first = &draws[0];
    assert!(first.search.is_none() && first.phase == Phase::Explore && first.objective == Objective::Random);
    let (mut mu, mut sigma) = (Vec::new(), Vec::new());
    let xi = Matrix::from_vec(1, 2, first.xi.clone());
    TwoBumps.estimate(&xi, &states, &mut rng, &mut mu, &mut sigma);
    assert_eq!((first.mu, first.sigma), (mu[0], sigma[0]), "a random design still logs its mu and sigma");
}

#[test]
fn same_seed_same_choice() {
    let choose_with = |seed| choose(Objective::Ucb { lambda: 1.0 }, &mut TwoBumps, seed);
    assert_eq!(choose_with(4), choose_with(4));
}

#[test]
fn substituted_rows_are_candidate_major_and_keep_the_state_part() {
    let designs = Matrix::from_vec(2, 2, vec![10.0, 11.0, 20.0, 21.0]);
    let states = Matrix::from_vec(3, 4, (0..12).map(|v| v as f32).collect());
    let mut rows = Matrix::default();
    substitute_designs(&designs, &states, &mut rows);
    assert_eq!((rows.rows, rows.cols), (6, 4));
    assert_eq!(rows.row(0), [0.0, 1.0, 10.0, 11.0]);
    assert_eq!(rows.row(2), [8.0, 9.0, 10.0, 11.0]);
    assert_eq!(rows.row(4), [4.0, 5.0, 20.0, 21.0]);
}

const OBS: usize = 11;
const ACTION: usize = 3;
const DESIGN: usize = 4;

/// Small policy and Q with the real layout (3 hidden ReLU layers, mean ++ log-std), final layers
/// large enough that Q differs between designs.
fn nets() -> (Mlp, Mlp) {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let spec = |input, output| MlpSpec { last_init: 0.3, ..MlpSpec::rlkit(input, vec![32; 3], output) };
    (Mlp::new(&spec(OBS, 2 * ACTION), &mut rng), Mlp::new(&spec(OBS + ACTION, 1), &mut rng))
}

/// Q1(s, tanh(mean π(s))) for one observation, through 1-row forwards.
fn q_one(policy: &Mlp, q: &Mlp, obs: &[f32]) -> f32 {
    let (mut out, mut tape) = (Matrix::default(), Tape::new());
    policy.predict(&Matrix::from_vec(1, OBS, obs.to_vec()), None, &mut out, &mut tape);
    let mut q_in = obs.to_vec();
    q_in.extend(out.data[..ACTION].iter().map(|m| m.tanh()));
    q.predict(&Matrix::from_vec(1, OBS + ACTION, q_in), None, &mut out, &mut tape);
    out.data[0]
}

/// 60 candidates × 32 states = 1920 rows: several 512-row blocks on each thread.
#[test]
fn batched_deterministic_q_equals_per_sample_evaluation() {
    let (policy, q) = nets();
    let states = pool(32, OBS, 5);
    let designs = pool(60, DESIGN, 6);
    let mut source = DeterministicQ::new(PolicyQ::new(&policy, &q, ACTION).unwrap());
    let (mut mu, mut sigma) = (Vec::new(), Vec::new());
    source.estimate(&designs, &states, &mut ChaCha8Rng::seed_from_u64(0), &mut mu, &mut sigma);
    assert_eq!(sigma, vec![0.0; 60], "the deterministic source has no spread");
    for (c, xi) in designs.data.chunks_exact(DESIGN).enumerate() {
        let per_state: Vec<f32> = states.data.chunks_exact(OBS).map(|s| q_one(&policy, &q, &[&s[..OBS - DESIGN], xi].concat())).collect();
        let expected = per_state.iter().sum::<f32>() / 32.0;
        assert!((mu[c] - expected).abs() <= 1e-5 * (1.0 + expected.abs()), "candidate {c}: {} vs {expected}", mu[c]);
    }
    let spread = mu.iter().copied().fold(f32::NEG_INFINITY, f32::max) - mu.iter().copied().fold(f32::INFINITY, f32::min);
    assert!(spread > 1e-3, "Q must depend on the design for this test to test anything");
}

#[test]
fn a_closure_is_a_q_function() {
    let mut row_sums = |obs: &Matrix, q: &mut Vec<f32>| q.extend(obs.data.chunks_exact(obs.cols).map(|r| r.iter().sum::<f32>()));
    let mut source = DeterministicQ::new(&mut row_sums);
    let states = Matrix::from_vec(2, 3, vec![1.0, 0.0, 0.0, 3.0, 0.0, 0.0]);
    let designs = Matrix::from_vec(2, 1, vec![10.0, 20.0]);
    let (mut mu, mut sigma) = (Vec::new(), Vec::new());
    source.estimate(&designs, &states, &mut ChaCha8Rng::seed_from_u64(0), &mut mu, &mut sigma);
    assert_eq!(mu, [12.0, 22.0]);
    assert_eq!(source.name(), "deterministic-q");
}

#[test]
fn exploitation_with_real_nets_finds_a_design_no_worse_than_random_ones() {
    let (policy, q) = nets();
    let states = pool(50, OBS, 7);
    let bounds = [(0.5, 2.0); DESIGN];
    let s = selection(Objective::Random, Objective::Mean, Schedule::Alternate);
    let mut source = DeterministicQ::new(PolicyQ::new(&policy, &q, ACTION).unwrap());
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let exploit = s.select_design(0, &mut source, &bounds, &states, &[], &mut rng).unwrap();
    let random = s.select_design(1, &mut source, &bounds, &states, &[], &mut rng).unwrap();
    let mu_on_exploit_states = coadapt_design::estimate_at(&mut source, &random.xi, &exploit.start_states, &mut rng).0;
    assert!(exploit.mu >= mu_on_exploit_states, "{} < {}", exploit.mu, mu_on_exploit_states);
    assert!(exploit.xi.iter().all(|x| (0.5..=2.0).contains(x)));
}

#[test]
fn mismatched_nets_are_errors() {
    let (policy, q) = nets();
    assert_eq!(
        PolicyQ::new(&policy, &q, ACTION + 1).err(),
        Some(PolicyQError::QInput { q_input: OBS + ACTION, observation: OBS, action_dim: ACTION + 1 })
    );
    assert_eq!(PolicyQ::new(&policy, &q, 7).err(), Some(PolicyQError::PolicyOutput { outputs: 6, action_dim: 7 }));
    let two_outputs = Mlp::new(&MlpSpec::rlkit(OBS + ACTION, vec![8], 2), &mut ChaCha8Rng::seed_from_u64(0));
    assert_eq!(PolicyQ::new(&policy, &two_outputs, ACTION).err(), Some(PolicyQError::QOutput(2)));
}

#[test]
fn unusable_inputs_are_errors_not_panics() {
    let s = SelectionParams::default().check().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let bounds = [(0.5, 2.0); 3];
    let empty = Matrix::zeros(0, 5);
    assert_eq!(s.select_design(0, &mut TwoBumps, &bounds, &empty, &[], &mut rng), Err(SelectError::NoStartStates));
    let narrow = pool(4, 2, 0);
    assert_eq!(
        s.select_design(0, &mut TwoBumps, &bounds, &narrow, &[], &mut rng),
        Err(SelectError::StateWidth { state_cols: 2, design_dim: 3 })
    );
    let mut diverged = DeterministicQ::new(|obs: &Matrix, q: &mut Vec<f32>| q.resize(obs.rows, f32::NAN));
    assert_eq!(s.select_design(0, &mut diverged, &bounds, &pool(4, 5, 0), &[], &mut rng), Err(SelectError::NoScore));
}

#[test]
fn config_reads_from_toml_and_rejects_bad_fields() {
    let baseline: SelectionParams = toml::from_str("").unwrap();
    assert_eq!(baseline, SelectionParams::default());
    let qprime_2to1: SelectionParams = toml::from_str(
        r#"
        explore = { ucb = { lambda = 1.5 } }
        exploit = { lcb = {} }
        schedule = { ratio = { explore = 2 } }
        start_states = 16
        pso = { particles = 100, iterations = 50, c1 = 0.5, c2 = 0.3, w = 0.9 }
        "#,
    )
    .unwrap();
    assert_eq!(qprime_2to1.explore, Objective::Ucb { lambda: 1.5 });
    assert_eq!(qprime_2to1.exploit, Objective::Lcb { lambda: 1.0 }, "lambda defaults to 1");
    assert_eq!(qprime_2to1.schedule, Schedule::Ratio { explore: 2 });
    let explore_only: SelectionParams = toml::from_str("schedule = \"explore-only\"\nexplore = \"random\"").unwrap();
    assert_eq!(explore_only.schedule, Schedule::ExploreOnly);
    assert!(toml::from_str::<SelectionParams>("explore = \"ucbb\"").is_err());

    let bad = |p: SelectionParams| p.check().unwrap_err();
    let d = SelectionParams::default;
    let err = bad(SelectionParams { explore: Objective::Ucb { lambda: -1.0 }, ..d() });
    assert_eq!(err.to_string(), "explore.lambda = -1: must be finite and >= 0");
    assert_eq!(
        bad(SelectionParams { schedule: Schedule::Ratio { explore: 0 }, ..d() }),
        Invalid::new("schedule.ratio.explore", 0, "at least 1")
    );
    assert_eq!(bad(SelectionParams { start_states: 0, ..d() }), Invalid::new("start_states", 0, "at least 1"));
    let err = bad(SelectionParams { pso: PsoParams { particles: 0, ..PsoParams::default() }, ..d() });
    assert_eq!(err.to_string(), "pso.particles = 0: must be at least 1");
}
