//! Sweep files: validation, expansion order, task-index mapping, directory layout, run status,
//! the emitted Slurm script, and the runner's handling of runs that cannot run. The runs
//! themselves (child `coadapt run` processes, resume) are tested in crates/cli/tests/sweep.rs.

use coadapt::sweep::{Outcome, RunStatus, Runner, SlurmOptions, Sweep, SweepError, SweepFile, SweepObserver};
use coadapt::{Config, ConfigError};
use coadapt_env::EnvKind;
use coadapt_params::Invalid;
use std::path::{Path, PathBuf};

fn sweep(text: &str) -> Result<Sweep, SweepError> {
    SweepFile::from_toml(text, Path::new("test.toml"))?.check(Path::new("."))
}

const GRID: &str = r#"
seeds = [3, 7]
envs = ["half-cheetah", "walker2d"]

[[methods]]
name = "baseline"
config = "smoke"

[[methods]]
name = "ratio-2"
config = "smoke"
set.method.schedule = { ratio = { explore = 2 } }
set.designs.total = 4
"#;

#[test]
fn expansion_is_row_major_over_methods_envs_seeds() {
    let sweep = sweep(GRID).unwrap();
    let got: Vec<(usize, &str, EnvKind, u64)> = sweep.runs().iter().map(|r| (r.index, r.method.as_str(), r.env.clone(), r.seed)).collect();
    let mut want = Vec::new();
    for method in ["baseline", "ratio-2"] {
        for env in [EnvKind::HalfCheetah, EnvKind::Walker2d] {
            for seed in [3, 7] {
                want.push((want.len(), method, env.clone(), seed));
            }
        }
    }
    assert_eq!(got, want);
}

#[test]
fn task_index_maps_to_run_and_back() {
    let sweep = sweep(GRID).unwrap();
    for (k, run) in sweep.runs().iter().enumerate() {
        assert_eq!(sweep.task(k).unwrap(), run);
        assert_eq!(sweep.index_of(&run.method, &run.env, run.seed), Some(k));
    }
    assert_eq!(sweep.index_of("baseline", &EnvKind::Walker2d, 5), None);
    let err = sweep.task(8).unwrap_err();
    assert!(matches!(err, SweepError::TaskIndex { index: 8, count: 8 }), "{err}");
    assert!(err.to_string().contains("0..=7"), "{err}");
}

#[test]
fn appending_a_method_keeps_every_earlier_task_index() {
    let before = sweep(GRID).unwrap();
    let after = sweep(&format!("{GRID}\n[[methods]]\nname = \"third\"\nconfig = \"smoke\"\n")).unwrap();
    assert_eq!(&after.runs()[..before.runs().len()], before.runs());
}

#[test]
fn each_run_has_its_own_directory_in_the_documented_layout() {
    let sweep = sweep(GRID).unwrap();
    let run = sweep.task(5).unwrap();
    assert_eq!(run.rel_dir(), PathBuf::from("ratio-2/half-cheetah/seed-7"));
    assert_eq!(run.dir(Path::new("out")), PathBuf::from("out/ratio-2/half-cheetah/seed-7"));
    assert_eq!(run.log(Path::new("out")), PathBuf::from("out/ratio-2/half-cheetah/seed-7/run.log"));
    let dirs: std::collections::BTreeSet<PathBuf> = sweep.runs().iter().map(|r| r.rel_dir()).collect();
    assert_eq!(dirs.len(), sweep.runs().len());
}

#[test]
fn resolved_config_is_the_preset_with_overrides_name_env_and_seed() {
    let sweep = sweep(GRID).unwrap();
    let run = sweep.task(6).unwrap(); // ratio-2, walker2d, seed 3
    let mut want = Config::load("smoke").unwrap();
    want.name = "ratio-2".into();
    want.env = EnvKind::Walker2d;
    want.seed = 3;
    want.designs.total = 4;
    want.method.schedule = coadapt_design::Schedule::Ratio { explore: 2 };
    assert_eq!(run.config, want);
    let baseline = &sweep.task(0).unwrap().config;
    assert_eq!(baseline.designs, Config::load("smoke").unwrap().designs);
    assert_eq!(baseline.name, "baseline");
}

#[test]
fn seed_count_means_zero_to_n_and_env_defaults_to_the_config_s() {
    let sweep = sweep(
        r#"
        seeds = 3
        [[methods]]
        name = "walker"
        config = "smoke"
        set.env = "walker2d"
        "#,
    )
    .unwrap();
    let runs: Vec<(EnvKind, u64)> = sweep.runs().iter().map(|r| (r.env.clone(), r.seed)).collect();
    assert_eq!(runs, vec![(EnvKind::Walker2d, 0), (EnvKind::Walker2d, 1), (EnvKind::Walker2d, 2)]);
}

#[test]
fn config_files_are_found_relative_to_the_sweep_file() {
    let tmp = tempfile::tempdir().unwrap();
    let sub = tmp.path().join("experiments");
    std::fs::create_dir_all(&sub).unwrap();
    let mut base = Config::load("smoke").unwrap();
    base.designs.total = 2;
    std::fs::write(sub.join("short.toml"), base.to_toml()).unwrap();
    std::fs::write(sub.join("sweep.toml"), "seeds = 1\n[[methods]]\nname = \"short\"\nconfig = \"short.toml\"\n").unwrap();
    let sweep = Sweep::load(&sub.join("sweep.toml")).unwrap();
    assert_eq!(sweep.task(0).unwrap().config.designs.total, 2);
}

/// Every invalid sweep is an error that names the field; none panics.
#[test]
fn invalid_sweeps_name_the_field() {
    let method = "[[methods]]\nname = \"m\"\nconfig = \"smoke\"\n";
    let cases: &[(&str, &str)] = &[
        ("seeds = 1\nmethods = []\n", "methods"),
        (&format!("seeds = 0\n{method}"), "seeds = 0"),
        (&format!("seeds = []\n{method}"), "seeds"),
        (&format!("seeds = -1\n{method}"), "a number of seeds"),
        // Bug: a count this large was expanded into a list of seeds and aborted the sweep.
        (&format!("seeds = 9223372036854775807\n{method}"), "seeds = 9223372036854775807"),
        (&format!("seeds = [1, 2, 1]\n{method}"), "seeds = 1: appears twice"),
        (&format!("seeds = 1\nenvs = []\n{method}"), "envs"),
        (&format!("seeds = 1\nenvs = [\"walker2d\", \"walker2d\"]\n{method}"), "envs = walker2d"),
        (&format!("seeds = 1\nenvs = [\"spider\"]\n{method}"), "spider"),
        (&format!("seeds = 1\n{method}{method}"), "methods.name = m: appears twice"),
        ("seeds = 1\n[[methods]]\nname = \"a/b\"\nconfig = \"smoke\"\n", "methods[0].name"),
        ("seeds = 1\n[[methods]]\nname = \"..\"\nconfig = \"smoke\"\n", "methods[0].name"),
        ("seeds = 1\n[[methods]]\nname = \"m\"\nconfig = \"nope\"\n", "config = 'nope'"),
        (&format!("seeds = 1\n{method}set.designs.totl = 3\n"), "totl"),
        (&format!("seeds = 1\n{method}set.designs.total = 0\n"), "designs.total = 0"),
        (&format!("seeds = 1\n{method}set.seed = 4\n"), "set.seed"),
        (&format!("seeds = 1\n{method}set.name = \"x\"\n"), "set.name"),
        (&format!("seeds = 1\nseed = 2\n{method}"), "seed"),
    ];
    for (text, needle) in cases {
        let err = sweep(text).expect_err(text);
        assert!(err.is_usage(), "{text}: {err}");
        assert!(err.to_string().contains(needle), "{text}\n-> {err}\n(expected to mention {needle:?})");
    }
}

#[test]
fn an_invalid_override_value_is_a_config_range_error() {
    let err = sweep("seeds = 1\n[[methods]]\nname = \"m\"\nconfig = \"smoke\"\nset.designs.presets = 9\n").unwrap_err();
    let SweepError::Method { method, source: ConfigError::Invalid(Invalid { field, .. }) } = &err else { panic!("{err:?}") };
    assert_eq!((method.as_str(), field.as_str()), ("m", "designs.presets"));
}

#[test]
fn status_follows_the_run_directory() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path();
    let sweep = sweep(GRID).unwrap();
    let run = sweep.task(1).unwrap();
    assert_eq!(run.status(out).unwrap(), RunStatus::Fresh);
    std::fs::create_dir_all(run.dir(out)).unwrap();
    std::fs::write(run.dir(out).join("config.toml"), run.config.to_toml()).unwrap();
    assert_eq!(run.status(out).unwrap(), RunStatus::Unfinished);
    std::fs::write(run.dir(out).join("DONE"), "").unwrap();
    assert_eq!(run.status(out).unwrap(), RunStatus::Done);
}

/// A finished run of an edited sweep must not be taken for the new one's.
#[test]
fn a_run_directory_with_another_config_is_an_error_not_a_skip() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path();
    let sweep = sweep(GRID).unwrap();
    let run = sweep.task(0).unwrap();
    let mut other = run.config.clone();
    other.designs.steps_per_episode += 1;
    std::fs::create_dir_all(run.dir(out)).unwrap();
    std::fs::write(run.dir(out).join("config.toml"), other.to_toml()).unwrap();
    std::fs::write(run.dir(out).join("DONE"), "").unwrap();
    let err = run.status(out).unwrap_err();
    assert!(matches!(err, SweepError::ConfigChanged { .. }), "{err}");
    assert!(err.to_string().contains("designs.steps_per_episode: 51 -> 50"), "{err}");
}

#[test]
fn child_args_start_with_the_resolved_config_or_resume() {
    let sweep = sweep(GRID).unwrap();
    let run = sweep.task(3).unwrap();
    let out = Path::new("/o");
    let args = |resume| run.child_args(out, resume).iter().map(|a| a.to_string_lossy().into_owned()).collect::<Vec<_>>().join(" ");
    assert_eq!(
        args(false),
        "run --quiet --config /o/.sweep/configs/baseline/walker2d/seed-7.toml --seed 7 --out /o/baseline/walker2d/seed-7"
    );
    assert_eq!(args(true), "run --quiet --resume /o/baseline/walker2d/seed-7");
}

#[test]
fn slurm_script_is_a_valid_job_array_over_every_run() {
    let sweep = sweep(GRID).unwrap();
    let opts = SlurmOptions {
        job_name: "coadapt-grid".into(),
        partition: Some("gpu".into()),
        time: Some("01:00:00".into()),
        cpus_per_task: 2,
        array_limit: Some(3),
        extra: vec!["--mem=4G".into()],
    };
    let out = Path::new("/scratch/it's here");
    let script = sweep.slurm_script(&opts, Path::new("/opt/coadapt"), Path::new("/exp/grid.toml"), out);
    for line in [
        "#SBATCH --array=0-7%3",
        "#SBATCH --job-name=coadapt-grid",
        "#SBATCH --partition=gpu",
        "#SBATCH --time=01:00:00",
        "#SBATCH --cpus-per-task=2",
        "#SBATCH --mem=4G",
        "#SBATCH --output=/scratch/it's here/.sweep/slurm/%A_%a.out",
        r#"exec '/opt/coadapt' sweep --config '/exp/grid.toml' --out '/scratch/it'\''s here' --task-index "$SLURM_ARRAY_TASK_ID""#,
    ] {
        assert!(script.lines().any(|l| l == line), "missing {line:?} in\n{script}");
    }
    // sbatch stops reading options at the first command line.
    let first_command = script.lines().position(|l| !l.starts_with('#')).unwrap();
    assert!(script.lines().skip(first_command).all(|l| !l.starts_with("#SBATCH")), "{script}");
    let check = std::process::Command::new("bash").args(["-n", "-c", &script]).status().unwrap();
    assert!(check.success(), "bash -n rejects\n{script}");
}

#[derive(Default)]
struct Record {
    events: Vec<String>,
}

impl SweepObserver for Record {
    fn started(&mut self, run: &coadapt::sweep::Run, _resumed: bool) {
        self.events.push(format!("start {}", run.index));
    }
    fn finished(&mut self, run: &coadapt::sweep::Run, _outcome: &Outcome) {
        self.events.push(format!("end {}", run.index));
    }
}

/// A run that cannot start does not stop the others, and each failure keeps its reason and log.
#[test]
fn runner_reports_every_failure_and_goes_on() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path();
    let sweep = sweep(GRID).unwrap();
    let runner = Runner::new(out.join("no-such-coadapt"), 2);
    let mut record = Record::default();
    let summary = runner.run(&sweep, out, &[0, 2, 5], &mut record).unwrap();
    assert!(!summary.all_ok());
    let failed: Vec<usize> = summary.failures().map(|(i, _, _)| i).collect();
    assert_eq!(failed, vec![0, 2, 5]);
    for (i, reason, log) in summary.failures() {
        assert!(reason.contains("cannot start") && reason.contains("no-such-coadapt"), "{reason}");
        assert_eq!(log, sweep.task(i).unwrap().log(out));
        assert!(log.is_file(), "the log exists, with the command it tried");
    }
    let mut events = record.events.clone();
    events.sort();
    assert_eq!(events, ["end 0", "end 2", "end 5", "start 0", "start 2", "start 5"]);
    assert!(sweep.task(0).unwrap().config_path(out).is_file(), "the resolved config is written for the child");
}

#[test]
fn runner_skips_finished_runs_and_refuses_a_run_held_by_another_process() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path();
    let sweep = sweep(GRID).unwrap();
    let done = sweep.task(0).unwrap();
    std::fs::create_dir_all(done.dir(out)).unwrap();
    std::fs::write(done.dir(out).join("config.toml"), done.config.to_toml()).unwrap();
    std::fs::write(done.dir(out).join("DONE"), "").unwrap();
    let busy = sweep.task(1).unwrap();
    std::fs::create_dir_all(busy.dir(out)).unwrap();
    let held = std::fs::File::create(busy.log(out)).unwrap();
    held.lock().unwrap();
    let summary = Runner::new("/bin/false", 1).run(&sweep, out, &[0, 1], &mut Record::default()).unwrap();
    assert_eq!(summary.outcomes[0], (0, Outcome::AlreadyDone));
    assert_eq!(summary.already_done(), 1);
    let (i, reason, _) = summary.failures().next().unwrap();
    assert_eq!(i, 1);
    assert!(reason.contains("another process"), "{reason}");
}

/// A local sweep runs seed by seed, every method of a seed before the next seed, so that one
/// cut short leaves complete seeds for the paired statistics (it ran method by method, and a
/// sweep stopped half-way had every baseline seed and no other method's).
#[test]
fn runner_goes_seed_by_seed_over_every_method() {
    let tmp = tempfile::tempdir().unwrap();
    let sweep = sweep(GRID).unwrap();
    let mut record = Record::default();
    let all: Vec<usize> = (0..sweep.runs().len()).collect();
    Runner::new("/bin/false", 1).share_presets(false).run(&sweep, tmp.path(), &all, &mut record).unwrap();
    let started: Vec<(u64, usize)> = record
        .events
        .iter()
        .filter_map(|e| e.strip_prefix("start "))
        .map(|i| i.parse::<usize>().unwrap())
        .map(|i| (sweep.task(i).unwrap().seed, i))
        .collect();
    assert_eq!(started, [(3, 0), (3, 2), (3, 4), (3, 6), (7, 1), (7, 3), (7, 5), (7, 7)]);
}

#[test]
fn runner_rejects_an_index_past_the_last_run() {
    let sweep = sweep(GRID).unwrap();
    let err = Runner::new("/bin/false", 1).run(&sweep, Path::new("/nonexistent"), &[8], &mut Record::default()).unwrap_err();
    assert!(matches!(err, SweepError::TaskIndex { index: 8, .. }));
}

#[test]
fn shipped_example_sweeps_are_valid() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sweeps");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let sweep = Sweep::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert!(!sweep.runs().is_empty());
            n += 1;
        }
    }
    assert!(n >= 1, "no sweep files in {}", dir.display());
}

/// The top-level `[set]` (a shared budget) applies to every method, and a method's own `set`
/// wins over it; `name` and `seed` stay the sweep's in both.
#[test]
fn a_shared_set_applies_to_every_method_before_its_own() {
    let text = r#"
seeds = 1

[set.designs]
total = 4
episodes = 5

[[methods]]
name = "shared"
config = "smoke"

[[methods]]
name = "own"
config = "smoke"
set.designs.total = 6
"#;
    let expanded = sweep(text).unwrap();
    let designs: Vec<(usize, usize)> = expanded.runs().iter().map(|r| (r.config.designs.total, r.config.designs.episodes)).collect();
    assert_eq!(designs, [(4, 5), (6, 5)]);
    let bad = sweep("seeds = 1\nset.seed = 3\n[[methods]]\nname = \"a\"\nconfig = \"smoke\"\n").unwrap_err();
    assert!(bad.to_string().contains("set.seed"), "{bad}");
}

/// Bug: configs/sweeps/schedules.toml, labelled the seed's Fig. 6.11, ran the baseline at 2:1
/// against the baseline at 1:1. Fig. 6.11 is Q′ 2:1 against Q′ 1:1: both methods read Q′, and
/// they differ in the schedule only.
#[test]
fn the_schedules_sweep_is_q_prime_two_to_one_against_one_to_one() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sweeps/schedules.toml");
    let sweep = Sweep::load(&path).unwrap();
    let (one, two) = (&sweep.runs()[0].config, &sweep.runs()[sweep.runs().len() - 1].config);
    assert_eq!((one.method.source, two.method.source), (coadapt_design::SourceKind::QPrime, coadapt_design::SourceKind::QPrime));
    assert_eq!(one.method.schedule, coadapt_design::Schedule::Alternate);
    assert_eq!(two.method.schedule, coadapt_design::Schedule::Ratio { explore: 2 });
    let mut two_at_one_to_one = two.clone();
    (two_at_one_to_one.method.schedule, two_at_one_to_one.name, two_at_one_to_one.seed) = (one.method.schedule, one.name.clone(), one.seed);
    assert_eq!(&two_at_one_to_one, one);
}

/// The thesis's probabilistic-critic figure sweeps log divergences instead of rolling them
/// back, and paper-compare runs the three methods at the paper's budget.
#[test]
fn figure_sweeps_log_divergences_and_paper_compare_is_at_the_paper_budget() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sweeps");
    let mut figures = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.file_name().unwrap().to_str().unwrap().starts_with("fig") {
            let sweep = Sweep::load(&path).unwrap();
            assert!(sweep.runs().iter().all(|r| r.config.guard.action == coadapt::guard::GuardAction::Log), "{}", path.display());
            figures += 1;
        }
    }
    assert_eq!(figures, 6);
    let compare = Sweep::load(&dir.join("paper-compare.toml")).unwrap();
    let paper = coadapt::Config::load("paper").unwrap();
    let methods: std::collections::BTreeSet<&str> = compare.runs().iter().map(|r| r.method.as_str()).collect();
    assert_eq!(methods, std::collections::BTreeSet::from(["baseline", "qprime-p0.2", "qprime-p0"]));
    assert_eq!(compare.runs().len(), 15);
    assert!(compare.runs().iter().all(|r| r.config.designs == paper.designs && r.config.method.pso == paper.method.pso));
}

/// The extrapolation of `--estimate`, on a made-up calibration: a budget of 3 designs (1 preset
/// of 4 episodes, then 2 of 3; 1 collect-only episode each), a checkpoint every 2 episodes, 5
/// swarm iterations. Alternate 1:1 with a random exploration searches only the first chosen
/// design; ucb/lcb search both. A minimum of steps counts episodes as long as the
/// calibration's (25 steps).
#[test]
fn the_estimate_extrapolates_a_calibration_to_the_budget() {
    use coadapt::sweep::Calibration;
    let cal =
        Calibration { collect_episode_s: 1.0, train_episode_s: 10.0, checkpoint_s: 100.0, episode_steps: 25.0, search_iteration_s: 1000.0 };
    let mut cfg = Config::load("smoke").unwrap();
    (cfg.designs.total, cfg.designs.presets, cfg.designs.episodes_init, cfg.designs.episodes, cfg.designs.initial_episodes) =
        (3, 1, 4, 3, 1);
    cfg.checkpoint.every_episodes = 2;
    cfg.method.pso.iterations = 5;
    // Episodes: preset 1 + 3·10, chosen 2 × (1 + 2·10) = 31 + 42. Checkpoints: the preset's
    // after episode 2 and its boundary, each chosen design's after episode 2 and its boundary:
    // 6 × 100. One search (exploit; the exploration is random): 5 × 1000.
    let hours = |cfg: &Config| (cal.hours(cfg) * 3600.0 * 1e6).round() / 1e6;
    assert_eq!(hours(&cfg), 73.0 + 600.0 + 5000.0);
    cfg.method.explore = coadapt_design::Objective::Ucb { lambda: 1.0 };
    assert_eq!(hours(&cfg), 73.0 + 600.0 + 10000.0);
    cfg.checkpoint.every_episodes = 0;
    assert_eq!(hours(&cfg), 73.0 + 300.0 + 10000.0);
    // The preset phase: the preset's 31 s of episodes and its boundary's checkpoint.
    assert_eq!((cal.preset_hours(&cfg) * 3600.0 * 1e6).round() / 1e6, 31.0 + 100.0);
    // 240 steps of 25-step episodes: 10 episodes (1 + 9·10) for each chosen design.
    cfg.designs.min_steps = 240;
    assert_eq!(hours(&cfg), 31.0 + 2.0 * 91.0 + 300.0 + 10000.0);
}

/// Runs share their presets when body, seed and preset phase are equal: another selection
/// method or Q′ does not matter, another preset budget or seed does (tasks: baseline 0, 1;
/// qprime 2, 3; longer-presets 4, 5).
#[test]
fn preset_groups_are_the_runs_of_one_seed_with_equal_preset_phases() {
    let longer = "[[methods]]\nname = \"longer-presets\"\nconfig = \"smoke\"\nset.designs.episodes_init = 5\n";
    let sweep = sweep(&format!("{}{longer}", include_str!("fixtures/shared-presets.toml"))).unwrap();
    assert_eq!(sweep.preset_groups(&[0, 1, 2, 3, 4, 5]), [vec![0, 2], vec![1, 3]]);
    assert_eq!(sweep.preset_groups(&[0, 3, 4]), Vec::<Vec<usize>>::new(), "a group needs two selected runs");
}
