//! The rules that read the designs evaluated so far: the trust region grows and shrinks as
//! specified and the swarm stays inside it; Bayesian optimisation's GP interpolates its data,
//! its expected improvement is 0 at an observed maximum (zero noise), and the hybrid follows a
//! surrogate that ranks designs right.

use coadapt_design::rules::bo::{Gp, Line, expected_improvement};
use coadapt_design::rules::trust_region::{Region, Sides};
use coadapt_design::{Objective, Observed, PsoParams, Schedule, SelectError, Selection, SelectionParams, Uncertainty};
use coadapt_nn::Matrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const SIDES: Sides = Sides { initial: 0.8, min: 0.5 * 0.5 * 0.5 * 0.5 * 0.5 * 0.5 * 0.5, max: 1.6 };

/// μ(ξ) = −Σ (ξ_d − 0.9)², σ = 0: its optimum sits in a corner region of the unit box.
struct Bowl;

impl Uncertainty for Bowl {
    fn name(&self) -> &'static str {
        "bowl"
    }

    fn estimate(&mut self, designs: &Matrix, _: &Matrix, _: &mut ChaCha8Rng, mu: &mut Vec<f32>, sigma: &mut Vec<f32>) {
        mu.clear();
        mu.extend(designs.data.chunks_exact(designs.cols).map(bowl));
        sigma.clear();
        sigma.resize(designs.rows, 0.0);
    }
}

fn bowl(xi: &[f32]) -> f32 {
    -xi.iter().map(|x| (x - 0.9).powi(2)).sum::<f32>()
}

fn observed(points: &[(&[f32], f32)]) -> Vec<Observed> {
    points.iter().map(|(xi, value)| Observed { xi: xi.to_vec(), value: *value }).collect()
}

fn exploit_only(objective: Objective) -> Selection {
    let pso = PsoParams { particles: 64, iterations: 40, ..PsoParams::default() };
    SelectionParams { exploit: objective, schedule: Schedule::ExploitOnly, pso, start_states: 2, ..SelectionParams::default() }
        .check()
        .unwrap()
}

fn states() -> Matrix {
    Matrix::from_vec(2, 3, vec![0.1, 0.5, 0.5, -0.2, 0.5, 0.5])
}

const UNIT: [(f32, f32); 2] = [(0.0, 1.0), (0.0, 1.0)];

fn trust_region() -> Objective {
    Objective::TrustRegion { lambda: 1.0, initial: SIDES.initial, min: SIDES.min, max: SIDES.max }
}

/// From the best preset at the initial side, a design that beats the best doubles the side
/// (up to the maximum) and moves the centre to it; two in a row that do not halve it; one
/// failure alone changes nothing; and below the minimum the box restarts at the initial side.
#[test]
fn the_trust_region_grows_and_shrinks_as_specified() {
    let presets = observed(&[(&[0.1, 0.1], 1.0), (&[0.3, 0.6], 3.0), (&[0.9, 0.2], 2.0)]);
    let region = |chosen: &[f32]| {
        let mut history = presets.clone();
        history.extend(chosen.iter().enumerate().map(|(i, &value)| Observed { xi: vec![0.05 * i as f32, 0.5], value }));
        Region::of(&history, presets.len(), SIDES).unwrap()
    };
    assert_eq!(region(&[]), Region { centre: vec![0.3, 0.6], side: 0.8 });
    assert_eq!(region(&[2.5]).side, 0.8, "one failure alone keeps the side");
    assert_eq!(region(&[2.5, 2.0]).side, 0.4, "two failures in a row halve it");
    assert_eq!(region(&[2.5, 4.0, 2.0]).side, 1.6, "a success resets the failure count and doubles");
    assert_eq!(region(&[4.0]), Region { centre: vec![0.0, 0.5], side: 1.6 }, "a new best moves the centre");
    assert_eq!(region(&[4.0, 5.0]).side, 1.6, "the side never doubles past its maximum");
    let halvings: Vec<f32> = (0..7).map(|k| region(&vec![0.0; 2 * k]).side).collect();
    assert_eq!(halvings, [0.8, 0.4, 0.2, 0.1, 0.05, 0.025, 0.0125]);
    let below_min = region(&[0.0; 14]).side;
    assert_eq!(below_min, 0.8, "0.8 / 2^7 < 2^-7 restarts the box at its initial side");
    assert!(Region::of(&presets, 0, SIDES).is_none(), "a trust region starts from the presets");
}

/// The box is centre ± side/2 of each range, clipped to the bounds.
#[test]
fn the_trust_region_box_is_clipped_to_the_bounds() {
    let region = Region { centre: vec![0.9, 1.5], side: 0.5 };
    let b = region.bounds(&[(0.0, 1.0), (1.0, 3.0)]);
    assert_eq!(b, vec![(0.65, 1.0), (1.0, 2.0)]);
}

/// The swarm searches only the box: with the bowl's optimum (0.9, 0.9) outside a box of side
/// 0.2 around (0.3, 0.3), the choice is the box's corner nearest to it, and the μ there is the
/// bowl's.
#[test]
fn the_trust_region_search_stays_inside_its_box() {
    let sides = Sides { initial: 0.2, ..SIDES };
    let objective = Objective::TrustRegion { lambda: 1.0, initial: sides.initial, min: sides.min, max: sides.max };
    let history = observed(&[(&[0.3, 0.3], 1.0), (&[0.8, 0.1], 0.5)]);
    let choice =
        exploit_only(objective).select_design(0, &mut Bowl, &UNIT, &states(), &history, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
    for &x in &choice.xi {
        assert!((0.2..=0.4).contains(&x), "{:?} outside the box [0.2, 0.4]²", choice.xi);
        assert!(x > 0.39, "{:?}: the box's best corner is (0.4, 0.4)", choice.xi);
    }
    assert_eq!(choice.mu, bowl(&choice.xi));
    let none: Vec<Observed> = Vec::new();
    let err = exploit_only(trust_region()).select_design(0, &mut Bowl, &UNIT, &states(), &none, &mut ChaCha8Rng::seed_from_u64(1));
    assert_eq!(err.unwrap_err(), SelectError::NoPresets { history: 0 });
}

/// Invalid trust-region settings name their field and range.
#[test]
fn invalid_trust_region_settings_name_the_field() {
    let field = |initial, min, max| {
        let exploit = Objective::TrustRegion { lambda: 1.0, initial, min, max };
        SelectionParams { exploit, ..SelectionParams::default() }.check().unwrap_err().field
    };
    assert_eq!(field(0.8, 0.0, 1.6), "exploit.trust-region.min");
    assert_eq!(field(0.8, 0.9, 1.6), "exploit.trust-region.min");
    assert_eq!(field(2.0, 0.1, 1.6), "exploit.trust-region.initial");
    assert_eq!(field(0.8, 0.1, 1000.0), "exploit.trust-region.max");
    let lambda = Objective::TrustRegion { lambda: -1.0, initial: 0.8, min: 0.1, max: 1.6 };
    let err = SelectionParams { explore: lambda, ..SelectionParams::default() }.check().unwrap_err();
    assert_eq!(err.field, "explore.trust-region.lambda");
}

/// A smooth function of two variables at 9 scattered points.
fn gp_data() -> (Matrix, Vec<f64>) {
    let points = [[0.1, 0.2], [0.4, 0.9], [0.8, 0.3], [0.5, 0.5], [0.2, 0.7], [0.9, 0.9], [0.3, 0.1], [0.7, 0.6], [0.6, 0.05]];
    let f = |x: &[f32; 2]| f64::from((3.0 * x[0]).sin() + (x[1] - 0.4).powi(2));
    (Matrix::from_vec(points.len(), 2, points.iter().flatten().copied().collect()), points.iter().map(f).collect())
}

/// With egobox's nugget (100 machine epsilons: zero noise for these returns) the GP passes
/// through its data with no posterior spread there, and has spread between the points.
#[test]
fn the_gp_interpolates_its_data() {
    let (x, y) = gp_data();
    let gp = Gp::fit(&x, &y, &UNIT).unwrap();
    let (mean, sd) = gp.predict(&x);
    for ((m, s), y) in mean.iter().zip(&sd).zip(&y) {
        assert!((m - y).abs() < 1e-4, "mean {m} at a data point of value {y}");
        assert!(*s < 1e-3, "sd {s} at a data point");
    }
    let (_, between) = gp.predict(&Matrix::from_vec(1, 2, vec![0.95, 0.05]));
    assert!(between[0] > 1e-2, "sd {between:?} away from the data");
    assert_eq!(gp.theta().len(), 2, "one length-scale per dimension (ARD)");
}

/// EI is 0 at the observed maximum (no improvement is possible where the GP is certain), and
/// positive elsewhere; the closed form at known points: s·φ(0) at m = best, m − best at s = 0.
#[test]
fn expected_improvement_is_zero_at_an_observed_maximum() {
    let (x, y) = gp_data();
    let gp = Gp::fit(&x, &y, &UNIT).unwrap();
    let best = y.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let argmax = y.iter().position(|&v| v == best).unwrap();
    let (mean, sd) = gp.predict(&Matrix::from_vec(1, 2, x.row(argmax).to_vec()));
    assert!(expected_improvement(mean[0], sd[0], best) < 1e-6, "EI {} at the maximum", expected_improvement(mean[0], sd[0], best));
    let (mean, sd) = gp.predict(&Matrix::from_vec(1, 2, vec![0.95, 0.05]));
    assert!(expected_improvement(mean[0], sd[0], best) > 0.0);
    assert!((expected_improvement(2.0, 1.0, 2.0) - 0.398_942_280_4).abs() < 1e-9);
    assert_eq!(expected_improvement(3.5, 0.0, 2.0), 1.5);
    assert_eq!(expected_improvement(1.0, 0.0, 2.0), 0.0);
    // Mill's ratio check at z = 1: (m − best)Φ(1) + sφ(1) = 0.8413447 + 0.2419707.
    assert!((expected_improvement(3.0, 1.0, 2.0) - 1.083_315_4).abs() < 1e-6);
}

/// The hybrid's line is least squares on μ, and the constant mean where μ does not vary or
/// there are too few points.
#[test]
fn the_hybrids_line_is_least_squares_on_mu() {
    let line = Line::fit(&[1.0, 2.0, 3.0, 4.0], &[12.0, 22.0, 32.0, 42.0]);
    assert!((line.slope - 10.0).abs() < 1e-9 && (line.intercept - 2.0).abs() < 1e-9, "{line:?}");
    assert_eq!(Line::fit(&[5.0, 5.0, 5.0], &[1.0, 2.0, 3.0]), Line { intercept: 2.0, slope: 0.0 });
    assert_eq!(Line::fit(&[1.0, 2.0], &[1.0, 3.0]), Line { intercept: 2.0, slope: 0.0 });
}

/// BO with fewer than 2 evaluated designs draws uniformly; with more, it searches and is
/// deterministic for a seed.
#[test]
fn bo_searches_once_a_gp_can_be_fitted_and_repeats_for_a_seed() {
    let one = observed(&[(&[0.3, 0.3], 1.0)]);
    let first = exploit_only(Objective::Bo).select_design(0, &mut Bowl, &UNIT, &states(), &one, &mut ChaCha8Rng::seed_from_u64(2)).unwrap();
    assert!(first.search.is_none(), "one design: a uniform draw");
    let history = observed(&[(&[0.3, 0.3], 1.0), (&[0.8, 0.1], 0.5), (&[0.1, 0.9], 0.7)]);
    let choose =
        |seed| exploit_only(Objective::Bo).select_design(1, &mut Bowl, &UNIT, &states(), &history, &mut ChaCha8Rng::seed_from_u64(seed));
    let (a, b) = (choose(3).unwrap(), choose(3).unwrap());
    assert!(a.search.as_ref().is_some_and(|s| s.best_score > 0.0), "a search of positive EI");
    assert_eq!(a, b);
}

/// Where the surrogate's μ ranks designs exactly as the returns do (returns = 100 + 50·μ), the
/// hybrid's line carries it to μ's optimum (0.9, 0.9), which none of the evaluated designs is
/// near; plain BO, which reads no μ, has no reason to go there.
#[test]
fn the_hybrid_follows_a_surrogate_that_ranks_designs_right() {
    let designs: [&[f32]; 4] = [&[0.1, 0.2], &[0.5, 0.1], &[0.2, 0.6], &[0.45, 0.45]];
    let history: Vec<Observed> = designs.iter().map(|xi| Observed { xi: xi.to_vec(), value: 100.0 + 50.0 * bowl(xi) }).collect();
    let hybrid = exploit_only(Objective::BoHybrid)
        .select_design(1, &mut Bowl, &UNIT, &states(), &history, &mut ChaCha8Rng::seed_from_u64(4))
        .unwrap();
    let distance = hybrid.xi.iter().map(|x| (x - 0.9).powi(2)).sum::<f32>().sqrt();
    assert!(distance < 0.1, "the hybrid chose {:?}, {distance} from μ's optimum", hybrid.xi);
}
