//! The surrogate analysis (issue 28) on a finished `smoke` run: the panel is fixed by the seed
//! and its corners are corners, the distances are to the nearest seen design, the batched
//! zero-shot rollouts and the μ are those of single episodes and of the loop's source, the
//! files hold the expected rows, `--train` trains, and bad settings name their field.

mod common;

use coadapt::analysis::surrogate::{self, Panel, SurrogateParams, nearest_seen, panel, surrogate};
use coadapt::checkpoint;
use coadapt::{Config, RunError, ValidConfig};
use coadapt_design::{DeterministicQ, PolicyQ, estimate_at};
use coadapt_env::DesignSpace;
use coadapt_nn::Matrix;
use coadapt_sac::PolicySample;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use std::sync::OnceLock;

fn smoke(seed: u64) -> ValidConfig {
    let mut cfg = Config::load("smoke").unwrap();
    cfg.seed = seed;
    cfg.check().unwrap()
}

/// One finished smoke run for the whole file (3 designs: a preset, then two chosen ones).
fn smoke_run() -> &'static Path {
    static RUN: OnceLock<std::path::PathBuf> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("surrogate-smoke");
        let _ = std::fs::remove_dir_all(&dir);
        common::run_to_end(Config::load("smoke").unwrap(), &dir);
        dir
    })
}

fn never() -> bool {
    false
}

#[test]
fn the_panel_is_fixed_by_the_seed_and_its_corners_are_corners() {
    let (a, b) = (panel(&smoke(0), 4), panel(&smoke(0), 4));
    assert_eq!(a, b, "same seed, same panel");
    let other = panel(&smoke(1), 4);
    assert_ne!(a.designs, other.designs, "another seed, another panel");
    assert_ne!(a.reset_seeds, other.reset_seeds);
    let more_rollouts = panel(&smoke(0), 6);
    assert_eq!(more_rollouts.designs, a.designs, "R changes the reset seeds only");
    assert_eq!(more_rollouts.reset_seeds[..4], a.reset_seeds[..]);

    let space = smoke(0).env().design_space();
    assert_eq!(a.designs.len(), surrogate::PANEL_UNIFORM + surrogate::PANEL_CORNERS);
    assert_eq!(a.corner.iter().filter(|&&c| c).count(), surrogate::PANEL_CORNERS);
    let (lo, hi) = (space.lower(), space.upper());
    for (xi, &corner) in a.designs.iter().zip(&a.corner) {
        let at_bound = xi.iter().zip(lo.iter().zip(hi)).all(|(x, (l, h))| x == l || x == h);
        let inside = xi.iter().zip(lo.iter().zip(hi)).all(|(x, (l, h))| l <= x && x <= h);
        assert!(inside && at_bound == corner, "{xi:?} corner = {corner}");
    }
    let mut corners: Vec<&Vec<f32>> = a.designs[surrogate::PANEL_UNIFORM..].iter().collect();
    corners.sort_by(|x, y| x.partial_cmp(y).unwrap());
    corners.dedup();
    assert_eq!(corners.len(), surrogate::PANEL_CORNERS, "8 different corners");
}

/// In the box [0, 2] × [0, 4] scaled to the unit square, (1, 1) lies √(0.5² + 0.25²) from
/// (0, 0) and √(0.5² + 0.75²) from (2, 4); the nearest is the first.
#[test]
fn the_distance_is_to_the_nearest_seen_design_in_the_unit_box() {
    let space = DesignSpace::new(&["a", "b"], &[0.0, 0.0], &[2.0, 4.0], &[1.0, 1.0]).unwrap();
    let seen = [vec![2.0, 4.0], vec![0.0, 0.0]];
    let d = nearest_seen(&space, &[1.0, 1.0], &seen);
    assert!((d - 0.3125f32.sqrt()).abs() < 1e-6, "{d}");
    assert_eq!(nearest_seen(&space, &[2.0, 4.0], &seen), 0.0);
    assert_eq!(nearest_seen(&space, &[1.0, 1.0], &[]), f32::INFINITY);
}

/// μ at selection against the robust return: (1, 10), (2, 30), (2, 20), (3, 40) rank as
/// (1, 2.5, 2.5, 4) against (1, 3, 2, 4), ρ = 4.5 / √(4.5 · 5); presets and designs without a
/// robust return are left out, and explore / exploit split them.
#[test]
fn the_chosen_designs_rank_mu_against_the_robust_return() {
    let record = |index, kind, mu: Option<f32>, robust: Option<f32>| coadapt::DesignRecord {
        index,
        kind,
        objective: "mean".into(),
        xi: vec![1.0; 6],
        mu,
        sigma: Some(0.0),
        mu_after: None,
        sigma_after: None,
        returns: vec![1.0],
        robust_return: robust,
    };
    use coadapt::DesignKind::{Exploit, Explore, Preset};
    let history = [
        record(0, Preset, Some(9.0), Some(0.0)),
        record(1, Explore, Some(1.0), Some(10.0)),
        record(2, Exploit, Some(2.0), Some(30.0)),
        record(3, Exploit, Some(2.0), Some(20.0)),
        record(4, Explore, Some(3.0), Some(40.0)),
        record(5, Exploit, Some(5.0), None),
    ];
    let all = surrogate::chosen_pairs(&history, None);
    assert_eq!(all, [(1.0, 10.0), (2.0, 30.0), (2.0, 20.0), (3.0, 40.0)]);
    let rho = surrogate::chosen_rho(&all).unwrap();
    assert!((rho - 4.5 / (4.5f64 * 5.0).sqrt()).abs() < 1e-12, "{rho}");
    assert_eq!(surrogate::chosen_pairs(&history, Some(Exploit)), [(2.0, 30.0), (2.0, 20.0)]);
    assert_eq!(surrogate::chosen_rho(&surrogate::chosen_pairs(&history, Some(Exploit))), None, "2 pairs: no ρ");
}

/// π_pop's deterministic episode of `xi` from reset `seed`, one env and one observation at a
/// time: (discounted · reward_scale, undiscounted).
fn single_rollout(cfg: &ValidConfig, policy: &coadapt_sac::Policy, xi: &[f32], seed: u64) -> (Vec<f32>, f64, f64) {
    let mut env = cfg.env().build_with(xi).unwrap();
    let mut obs = env.reset(seed);
    let first = obs.clone();
    let (mut actions, mut scratch) = (Matrix::default(), PolicySample::default());
    let (mut discounted, mut total, mut weight) = (0.0, 0.0, f64::from(cfg.sac().reward_scale));
    for _ in 0..cfg.designs().steps_per_episode {
        policy.deterministic(&Matrix::from_vec(1, obs.len(), obs.clone()), &mut actions, &mut scratch);
        let t = env.step_into(&actions.data, &mut obs).unwrap();
        (discounted, total) = (discounted + weight * f64::from(t.reward), total + f64::from(t.reward));
        weight *= f64::from(cfg.sac().discount);
        if t.done() {
            break;
        }
    }
    (first, discounted, total)
}

/// Rows of a CSV file (without its header), split into fields.
fn rows(dir: &Path, name: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(dir.join(name)).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    (header, lines.map(|l| l.split(',').map(String::from).collect()).collect())
}

#[test]
fn the_analysis_of_a_smoke_run_matches_single_rollouts_and_the_loops_source() {
    let dir = smoke_run();
    let cfg = coadapt::session::saved_config(dir).unwrap().check().unwrap();
    let params = SurrogateParams { rollouts: 2, ..SurrogateParams::default() };
    let report = surrogate(dir, &params, &never).unwrap();
    let Panel { designs, reset_seeds, .. } = &report.panel;
    assert_eq!(report.snapshots.iter().map(|s| s.designs_seen).collect::<Vec<_>>(), [1, 2, 3], "every snapshot");

    // The last snapshot, recomputed design by design without the vector env.
    let last = &report.snapshots[2];
    let networks = checkpoint::read_snapshot(dir, &cfg, 3).unwrap();
    let pop = &networks.pop;
    let mut q = DeterministicQ::new(PolicyQ::new(&pop.policy.net, &pop.q1.net, pop.act_dim()).unwrap());
    let space = cfg.env().design_space();
    for i in [0, 17, 35] {
        let episodes: Vec<_> = reset_seeds.iter().map(|&seed| single_rollout(&cfg, &pop.policy, &designs[i], seed)).collect();
        let mean = |f: fn(&(Vec<f32>, f64, f64)) -> f64| episodes.iter().map(f).sum::<f64>() / episodes.len() as f64;
        let z = last.zero_shot[i];
        assert!((f64::from(z.discounted) - mean(|e| e.1)).abs() < 1e-4 * (1.0 + mean(|e| e.1).abs()), "{i}: {z:?}");
        assert!((f64::from(z.undiscounted) - mean(|e| e.2)).abs() < 1e-4 * (1.0 + mean(|e| e.2).abs()), "{i}: {z:?}");
        assert!(z.discounted < z.undiscounted && z.undiscounted != 0.0, "γ < 1 and the cheetah moves: {z:?}");
        let starts: Vec<f32> = episodes.iter().flat_map(|e| e.0.clone()).collect();
        let states = Matrix::from_vec(reset_seeds.len(), starts.len() / reset_seeds.len(), starts);
        let (mu, _) = estimate_at(&mut q, &designs[i], &states, &mut ChaCha8Rng::seed_from_u64(0));
        let p = &last.predictions[0];
        assert_eq!(p.source, "deterministic-q");
        assert!((mu - p.mu[i]).abs() <= 1e-5 * (1.0 + mu.abs()) && p.sigma[i] == 0.0, "{i}: {mu} vs {}", p.mu[i]);
        assert_eq!(last.nearest_seen[i], nearest_seen(&space, &designs[i], &networks.designs));
    }
    assert_eq!(last.predictions.len(), 1, "the baseline has one surrogate");
    assert_ne!(report.snapshots[0].zero_shot, last.zero_shot, "π_pop after design 1 is not the last one");

    // The files: every snapshot × panel design × surrogate, 3 groups per snapshot, the 2 chosen designs.
    let (header, panel_rows) = rows(dir, surrogate::PANEL_FILE);
    assert_eq!(header[..3], ["snapshot", "panel", "corner"]);
    assert_eq!(panel_rows.len(), 3 * 40);
    let row = &panel_rows[2 * 40 + 17];
    assert_eq!((row[0].as_str(), row[1].as_str(), row[2].as_str()), ("3", "18", "false"));
    let at = |name: &str| header.iter().position(|c| c == name).unwrap();
    assert_eq!(row[at("zero_shot_discounted")].parse::<f32>().unwrap(), last.zero_shot[17].discounted);
    assert_eq!(row[at("mu")].parse::<f32>().unwrap(), last.predictions[0].mu[17]);
    assert_eq!(panel_rows[2 * 40 + 39][2], "true", "the corners come last");

    let (header, summary) = rows(dir, surrogate::SUMMARY_FILE);
    assert_eq!(summary.len(), 3 * 3);
    let all = &summary[6];
    assert_eq!((all[0].as_str(), all[2].as_str(), all[3].as_str(), all[4].as_str()), ("3", "deterministic-q", "all", "40"));
    let stats = &surrogate::group_stats(&report.panel, last, &last.predictions[0]);
    let rho: f64 = all[header.iter().position(|c| c == "rho_discounted").unwrap()].parse().unwrap();
    assert_eq!(Some(rho), stats[0].rho_discounted);
    assert_eq!((summary[7][3].as_str(), summary[7][4].as_str(), summary[8][3].as_str()), ("corner", "8", "interior"));
    let mae = |s: &surrogate::GroupStats| s.mean_abs_error;
    assert!((mae(&stats[0]) * 40.0 - mae(&stats[1]) * 8.0 - mae(&stats[2]) * 32.0).abs() < 1e-6, "all = corners + interior");

    let (_, chosen) = rows(dir, surrogate::CHOSEN_FILE);
    let kinds: Vec<&str> = chosen.iter().map(|r| r[1].as_str()).collect();
    assert_eq!(kinds, ["exploit", "explore"], "the presets are left out");
    assert!(chosen.iter().all(|r| !r[3].is_empty() && !r[5].is_empty()), "μ and robust return: {chosen:?}");
    assert!(!dir.join(surrogate::TRAINED_FILE).exists());

    let again = surrogate(dir, &params, &never).unwrap();
    assert_eq!(again.snapshots, report.snapshots, "a pure function of the run directory");
    let every_2 = surrogate(dir, &SurrogateParams { every: 2, ..params }, &never).unwrap();
    assert_eq!(every_2.snapshots.iter().map(|s| s.designs_seen).collect::<Vec<_>>(), [2, 3], "every 2nd and the last");
    assert_eq!(every_2.snapshots[1], report.snapshots[2]);
}

/// `train = 3` trains the panel's lowest, middle and highest zero-shot designs from the newest
/// checkpoint, keeps each in the store, and a second call reads them back.
#[test]
fn train_trains_panel_designs_and_keeps_them() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("surrogate-train");
    let _ = std::fs::remove_dir_all(&dir);
    common::run_to_end(Config::load("smoke").unwrap(), &dir);
    let params = SurrogateParams { rollouts: 1, every: 3, train: 3 };
    let report = surrogate(&dir, &params, &never).unwrap();
    let trained = report.trained.as_ref().unwrap();
    let last = report.snapshots.last().unwrap();
    assert_eq!(trained.snapshot, 3);
    let zero_shot: Vec<f32> = trained.designs.iter().map(|d| last.zero_shot[d.panel].discounted).collect();
    let (min, max) = last.zero_shot.iter().map(|z| z.discounted).fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), z| (a.min(z), b.max(z)));
    assert_eq!((zero_shot[0], zero_shot[2]), (min, max), "{zero_shot:?}");
    assert!(zero_shot[0] <= zero_shot[1] && zero_shot[1] <= zero_shot[2]);
    for d in &trained.designs {
        assert!(d.best.is_finite() && d.robust.is_some_and(f32::is_finite), "{d:?}");
    }
    let (_, rows) = rows(&dir, surrogate::TRAINED_FILE);
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[0][1], (trained.designs[0].panel + 1).to_string());
    let store = dir.join("surrogate_trained/after-design-3/designs");
    let budget = std::fs::read_dir(&store).unwrap().next().unwrap().unwrap().path();
    assert_eq!(std::fs::read_dir(budget).unwrap().count(), 3, "one file per trained design");
    // A second call finds every design in the store (a stop signal would end any training).
    let again = surrogate(&dir, &params, &|| true).unwrap();
    assert_eq!(again.trained, report.trained);
    assert!(trained.rho(last).discounted_robust.is_some_and(|r| (-1.0..=1.0).contains(&r)));
}

/// A run with Q′ and an ensemble has three surrogates, each with its own μ, the two
/// stochastic ones with σ > 0, on the same zero-shot values.
#[test]
fn every_surrogate_of_the_run_is_measured() {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("surrogate-critics");
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let config = root.join("critics.toml");
    let toml = "base = \"smoke\"\nname = \"critics\"\n[method]\nsource = \"q-prime\"\n[q_prime]\np = 0.2\n[ensemble]\nmembers = 3\n";
    std::fs::write(&config, toml).unwrap();
    let dir = root.join("run");
    common::run_to_end(Config::load(config.to_str().unwrap()).unwrap(), &dir);
    let report = surrogate(&dir, &SurrogateParams { rollouts: 1, every: 3, train: 0 }, &never).unwrap();
    let last = report.snapshots.last().unwrap();
    let names: Vec<&str> = last.predictions.iter().map(|p| p.source).collect();
    assert_eq!(names, ["deterministic-q", "q-prime", "ensemble"]);
    for p in &last.predictions[1..] {
        assert!(p.sigma.iter().all(|&s| s > 0.0), "{}: σ {:?}", p.source, p.sigma);
        assert_ne!(p.mu, last.predictions[0].mu, "{}", p.source);
    }
    let (_, summary) = rows(&dir, surrogate::SUMMARY_FILE);
    assert_eq!(summary.len(), 3 * 3, "one snapshot × 3 surrogates × 3 groups");
}

#[test]
fn bad_settings_are_usage_errors_naming_the_field() {
    let dir = smoke_run();
    let ok = SurrogateParams::default();
    for (field, bad) in [
        ("rollouts = 0", SurrogateParams { rollouts: 0, ..ok.clone() }),
        ("rollouts = 65", SurrogateParams { rollouts: 65, ..ok.clone() }),
        ("every = 0", SurrogateParams { every: 0, ..ok.clone() }),
        ("train = 2", SurrogateParams { train: 2, ..ok.clone() }),
        ("train = 41", SurrogateParams { train: 41, ..ok.clone() }),
    ] {
        let err = surrogate(dir, &bad, &never).unwrap_err();
        assert!(matches!(err, RunError::Config(_)) && err.to_string().contains(field), "{field}: {err}");
    }
}
