//! The typed run configuration (TOML), its presets and its validation.
//!
//! linfa style: [`Config`] is what a file says; [`Config::check`] validates every field and is
//! the only way to get a [`ValidConfig`], which is what [`crate::run`] takes. Every error names
//! the field, its value and the allowed range.

pub use crate::error::ConfigError;
use crate::guard::GuardParams;
use coadapt_design::{Selection, SelectionParams, SourceKind};
use coadapt_env::EnvKind;
use coadapt_params::{Check, Invalid, Valid, at_least, at_most, require};
use coadapt_sac::{CriticDropout, EnsembleParams, QPrimeParams, ReplayParams, SacParams};
use serde::{Deserialize, Serialize};

mod inherit;

/// A whole co-adaptation run: one body, one method, one seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Name of the method in reports and sweeps (e.g. "baseline", "qprime-p0.2").
    pub name: String,
    /// Seed of every random stream of the run (env resets, exploration, batches, design search).
    /// At most 2^63 − 1 (TOML's integers).
    pub seed: u64,
    /// The body whose morphology is co-adapted.
    pub env: EnvKind,
    /// How many designs are tried and how long each is trained (Alg. 2's outer loop).
    pub designs: DesignBudget,
    /// Soft Actor-Critic settings shared by population and individual networks.
    pub sac: SacParams,
    /// Replay buffer sizes and batch composition.
    pub buffers: ReplayParams,
    /// How designs after the presets are chosen: uncertainty source, objectives, schedule,
    /// start states and the particle swarm.
    pub method: SelectionParams,
    /// When checkpoints are written and how many are kept.
    pub checkpoint: CheckpointParams,
    /// Divergence detection and rollback.
    pub guard: GuardParams,
    /// Q′ (Alg. 4): an extra population critic with MC dropout, trained on the population
    /// batches; `method.source = "q-prime"` reads it. Absent: no Q′ (the baseline). With
    /// `q_prime.concrete`, its per-layer dropout rates are learned (concrete dropout).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub q_prime: Option<QPrimeParams>,
    /// A population Q-ensemble, trained on shares of the population batches;
    /// `method.source = "ensemble"` reads it. Absent: no ensemble.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ensemble: Option<EnsembleParams>,
}

/// Design budget and the episode schedule within each design.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DesignBudget {
    /// Designs evaluated in the run, presets included. At least 1.
    pub total: usize,
    /// How many of the body's preset designs open the run (1 to the number of presets).
    pub presets: usize,
    /// Training episodes on each preset design (reference: 300). At least 1.
    pub episodes_init: usize,
    /// Training episodes on each chosen design (reference: 100). At least 1.
    pub episodes: usize,
    /// First episodes of every design that only collect data, with no updates (reference: 3).
    pub initial_episodes: usize,
    /// Environment steps each preset design trains for at least (0 = no minimum, the
    /// reference): its training goes on past `episodes_init` episodes until its episodes have
    /// taken this many steps. A budget in episodes alone gives a body whose episodes end early
    /// (a walker that falls) few steps to learn from. At most `episodes_init` ×
    /// `steps_per_episode` × 1000.
    pub min_steps_init: usize,
    /// Environment steps each chosen design trains for at least, as `min_steps_init` (0 = no
    /// minimum, the reference). At most `episodes` × `steps_per_episode` × 1000.
    pub min_steps: usize,
    /// Environment steps per episode (reference: 1000). At least 1, at most the body's episode
    /// length (1000 for every body), where it truncates.
    pub steps_per_episode: usize,
    /// Individual SAC updates after each training episode (reference: 1000); with `updates =
    /// "per-step"`, per `steps_per_episode` steps collected.
    pub ind_updates: usize,
    /// Population SAC updates after each training episode (reference: 250); with `updates =
    /// "per-step"`, per `steps_per_episode` steps collected.
    pub pop_updates: usize,
    /// What `ind_updates` and `pop_updates` count per: "per-episode" (the reference, Luck et
    /// al.'s: that many after every training episode, however short) or "per-step" (that many
    /// per `steps_per_episode` steps, so an episode that ends early is followed by its share,
    /// the remainders carried within the design: the update-to-data ratio stays fixed, as in
    /// Stable-Baselines3's `train_freq`/`gradient_steps`). An episode that runs its full length
    /// gets the same updates under both.
    pub updates: UpdateSchedule,
    /// Deterministic evaluation episodes after each design's last training episode (0 to 1000);
    /// their mean is the design's `robust_return` in `designs.csv`, a steadier measure than the
    /// best of its per-episode evaluations. Every design of a run starts them from the same K
    /// reset seeds (common random numbers), drawn from a stream of their own, so they change
    /// nothing else in the run. 0 = none.
    pub robust_evals: usize,
    /// The measure a design is ranked by, the protocol's score: what `coadapt fidelity` judges
    /// a protocol on, what the design rules that read the history observe, the report's
    /// headline and what `best/` holds. "best" (the reference): the best of its per-episode
    /// evaluation returns (the rules observe its `robust_return`, or the best without one;
    /// `best/` holds the policy of the run's best evaluation, saved as it is reached).
    /// "median": the median of them, for a body whose single evaluations are a lottery (a
    /// walker that falls scores ~1000 on the one episode it stands to the time limit); `best/`
    /// holds the trained design of the highest median, with its final policy.
    pub score: Score,
}

/// The measure a design is ranked by ([`DesignBudget::score`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Score {
    /// The best of the design's per-episode evaluation returns (Luck et al.'s measure).
    #[default]
    Best,
    /// The median of them: steady where one lucky episode is far above the rest.
    Median,
}

impl Score {
    /// What it ranks by, in words ("best evaluation return").
    pub fn describe(self) -> &'static str {
        match self {
            Self::Best => "best evaluation return",
            Self::Median => "median evaluation return",
        }
    }
}

/// What the per-episode update counts of [`DesignBudget`] count per.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum UpdateSchedule {
    /// `ind_updates` and `pop_updates` after every training episode.
    #[default]
    PerEpisode,
    /// `ind_updates` and `pop_updates` per `steps_per_episode` steps collected.
    PerStep,
}

/// How long one design trains: at least `episodes` episodes, and on until they took at least
/// `min_steps` environment steps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Budget {
    /// Training episodes at least.
    pub episodes: usize,
    /// Environment steps at least (0 = none).
    pub min_steps: usize,
}

impl std::fmt::Display for Budget {
    /// "32 episodes", or "32 episodes and 10000 steps" with a minimum of steps.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} episodes", self.episodes)?;
        if self.min_steps > 0 {
            write!(f, " and {} steps", self.min_steps)?;
        }
        Ok(())
    }
}

impl Budget {
    /// Whether a design that trained `episodes` episodes of `steps` steps in all is done.
    pub fn reached(&self, episodes: usize, steps: usize) -> bool {
        episodes >= self.episodes && steps >= self.min_steps
    }

    /// The budget `factor` times as long (the fidelity protocol's long training).
    pub fn times(&self, factor: usize) -> Self {
        Self { episodes: factor * self.episodes, min_steps: factor * self.min_steps }
    }

    /// The most episodes it can take (every episode at least one step).
    pub fn most_episodes(&self) -> usize {
        self.episodes.max(self.min_steps)
    }

    /// How many of the episodes that took `steps` steps each it trained for: the first count
    /// that reaches it (`None` when they all fall short).
    pub fn episodes_in(&self, steps: &[usize]) -> Option<usize> {
        let mut taken = 0;
        (1..=steps.len()).find(|&k| {
            taken += steps[k - 1];
            self.reached(k, taken)
        })
    }
}

/// Checkpointing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CheckpointParams {
    /// Also checkpoint every this many episodes inside a design; 0 = only at design boundaries.
    pub every_episodes: usize,
    /// Checkpoints kept on disk, the newest ones (at least 1; 2 survives a torn newest one).
    pub keep: usize,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            name: "baseline".into(),
            seed: 0,
            env: EnvKind::HalfCheetah,
            designs: DesignBudget::default(),
            sac: SacParams::default(),
            buffers: ReplayParams::default(),
            method: SelectionParams::default(),
            checkpoint: CheckpointParams::default(),
            guard: GuardParams::default(),
            q_prime: None,
            ensemble: None,
        }
    }
}

impl Default for DesignBudget {
    /// The reference budget (Luck et al. 2019).
    fn default() -> Self {
        Self {
            total: 50,
            presets: 5,
            episodes_init: 300,
            episodes: 100,
            initial_episodes: 3,
            min_steps_init: 0,
            min_steps: 0,
            steps_per_episode: 1000,
            ind_updates: 1000,
            pop_updates: 250,
            updates: UpdateSchedule::PerEpisode,
            robust_evals: 5,
            score: Score::Best,
        }
    }
}

impl Default for CheckpointParams {
    fn default() -> Self {
        Self { every_episodes: 0, keep: 2 }
    }
}

/// A config whose every field was checked: the only input [`crate::run`] accepts. It carries
/// the validated parts that the lower crates take.
#[derive(Clone, Debug)]
pub struct ValidConfig {
    config: Config,
    sac: Valid<SacParams>,
    replay: Valid<ReplayParams>,
    selection: Selection,
    source: Source,
    q_prime: Option<Valid<QPrimeParams>>,
    ensemble: Option<Valid<EnsembleParams>>,
}

/// `method.source`, checked together with the section of the critic it reads: a source that
/// needs a critic exists only where the config trains it.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    /// Q_pop1 on π_pop's mean action: σ ≡ 0 (the baseline).
    DeterministicQ,
    /// The spread of Q_pop1 over start states (the thesis's heuristic).
    StartStateVariance,
    /// MC dropout inside SAC's own critic, with these settings (`[sac.dropout]`).
    ProbCritic(CriticDropout),
    /// The source an extra critic offers (Q′ from `[q_prime]`, the ensemble from `[ensemble]`).
    ExtraCritic(SourceKind),
}

impl ValidConfig {
    /// The checked config.
    pub fn get(&self) -> &Config {
        &self.config
    }

    /// The seed of every random stream.
    pub fn seed(&self) -> u64 {
        self.config.seed
    }

    /// The method's name.
    pub fn name(&self) -> &str {
        &self.config.name
    }

    /// The body.
    pub fn env(&self) -> &EnvKind {
        &self.config.env
    }

    /// The checked design budget.
    pub fn designs(&self) -> &DesignBudget {
        &self.config.designs
    }

    /// The checked checkpoint settings.
    pub fn checkpoint(&self) -> &CheckpointParams {
        &self.config.checkpoint
    }

    /// The checked divergence guard.
    pub fn guard(&self) -> &GuardParams {
        &self.config.guard
    }

    /// The checked method settings, as written (the checked selection is [`ValidConfig::selection`]).
    pub fn method(&self) -> &SelectionParams {
        &self.config.method
    }

    /// The checked SAC settings.
    pub fn sac(&self) -> &Valid<SacParams> {
        &self.sac
    }

    /// The checked buffer settings.
    pub fn replay(&self) -> &Valid<ReplayParams> {
        &self.replay
    }

    /// The checked design selection.
    pub fn selection(&self) -> &Selection {
        &self.selection
    }

    /// The checked uncertainty source, with the settings of the critic it reads.
    pub fn source(&self) -> &Source {
        &self.source
    }

    /// The checked Q′ settings, when the run trains a Q′.
    pub fn q_prime(&self) -> Option<&Valid<QPrimeParams>> {
        self.q_prime.as_ref()
    }

    /// The checked ensemble settings, when the run trains a Q-ensemble.
    pub fn ensemble(&self) -> Option<&Valid<EnsembleParams>> {
        self.ensemble.as_ref()
    }
}

/// The configs shipped in `configs/`, loadable by name: the file's path under `configs/`
/// without `.toml` (`paper/qprime-p0.2` is `configs/paper/qprime-p0.2.toml`).
pub const PRESETS: &[(&str, &str)] = &[
    ("paper", include_str!("../../../configs/paper.toml")),
    ("cpu", include_str!("../../../configs/cpu.toml")),
    ("smoke", include_str!("../../../configs/smoke.toml")),
    ("baseline", include_str!("../../../configs/baseline.toml")),
    ("qprime-p0.2", include_str!("../../../configs/qprime-p0.2.toml")),
    ("qprime-p0", include_str!("../../../configs/qprime-p0.toml")),
    ("qprime-2to1", include_str!("../../../configs/qprime-2to1.toml")),
    ("ensemble-3", include_str!("../../../configs/ensemble-3.toml")),
    ("explore-only", include_str!("../../../configs/explore-only.toml")),
    ("probcritic", include_str!("../../../configs/probcritic.toml")),
    ("start-state-variance", include_str!("../../../configs/start-state-variance.toml")),
    ("concrete", include_str!("../../../configs/concrete.toml")),
    ("ensemble-prior", include_str!("../../../configs/ensemble-prior.toml")),
    ("trust-region", include_str!("../../../configs/trust-region.toml")),
    ("trust-region-alternate", include_str!("../../../configs/trust-region-alternate.toml")),
    ("bo", include_str!("../../../configs/bo.toml")),
    ("bo-hybrid", include_str!("../../../configs/bo-hybrid.toml")),
    ("walker-sac", include_str!("../../../configs/walker-sac.toml")),
    ("walker-sac-steps", include_str!("../../../configs/walker-sac-steps.toml")),
    ("paper/baseline", include_str!("../../../configs/paper/baseline.toml")),
    ("paper/qprime-p0.2", include_str!("../../../configs/paper/qprime-p0.2.toml")),
    ("paper/qprime-p0", include_str!("../../../configs/paper/qprime-p0.toml")),
    ("paper/qprime-2to1", include_str!("../../../configs/paper/qprime-2to1.toml")),
    ("paper/ensemble-3", include_str!("../../../configs/paper/ensemble-3.toml")),
    ("paper/probcritic-first", include_str!("../../../configs/paper/probcritic-first.toml")),
    ("paper/probcritic", include_str!("../../../configs/paper/probcritic.toml")),
];

impl Config {
    /// Parses a TOML config; absent fields take their defaults (the reference values). The
    /// error is one line naming the field (dotted path), with a "did you mean" for a misspelt key.
    /// A top-level `base = "NAME"` inherits a shipped preset (see [`inherit`]); a `base` path
    /// is relative to the current directory here.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        inherit::resolve(text, inherit::Origin::Text)
    }

    /// Loads `name_or_path`: a file if one exists there, else a shipped preset of that name.
    /// A file's `base` path is relative to the file's folder.
    pub fn load(name_or_path: &str) -> Result<Self, ConfigError> {
        let path = std::path::Path::new(name_or_path);
        if path.is_file() {
            let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Parse(format!("{}: {e}", path.display())))?;
            return inherit::resolve(&text, inherit::Origin::File(path.to_path_buf()));
        }
        PRESETS
            .iter()
            .find(|(name, _)| *name == name_or_path)
            .map(|(name, text)| inherit::resolve(text, inherit::Origin::Preset(name)))
            .unwrap_or_else(|| {
                Err(ConfigError::UnknownPreset {
                    name: name_or_path.to_string(),
                    known: PRESETS.iter().map(|p| p.0).collect::<Vec<_>>().join(", "),
                })
            })
    }

    /// The config as TOML, every field written out (the run directory's `config.toml`).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a Config always serializes")
    }

    /// Validates every field; each section's errors carry the section in the field's path.
    pub fn check(self) -> Result<ValidConfig, ConfigError> {
        // TOML integers are 64-bit signed: a larger seed could not be written to config.toml.
        require(self.seed <= i64::MAX as u64, "seed", self.seed, format!("at most {} (TOML's largest integer)", i64::MAX))?;
        self.designs.validate(self.env.presets().len(), self.env.episode_steps())?;
        at_least("checkpoint.keep", self.checkpoint.keep, 1)?;
        self.guard.validate().map_err(|e| e.within("guard"))?;
        let replay = self.buffers.clone().check().map_err(|e| e.within("buffers"))?;
        let sac = self.sac.clone().check().map_err(|e| e.within("sac"))?;
        let selection = self.method.clone().check().map_err(|e| e.within("method"))?;
        let q_prime = self.q_prime.clone().map(QPrimeParams::check).transpose().map_err(|e| e.within("q_prime"))?;
        let ensemble = self.ensemble.clone().map(EnsembleParams::check).transpose().map_err(|e| e.within("ensemble"))?;
        if let Some(e) = &ensemble {
            at_most("ensemble.members", e.members, self.buffers.pop_batch, "buffers.pop_batch: each member trains on its share")?;
        }
        let source = self.source()?;
        Ok(ValidConfig { config: self, sac, replay, selection, source, q_prime, ensemble })
    }

    /// `method.source` with the section of the critic it reads, which it needs.
    fn source(&self) -> Result<Source, Invalid> {
        let kind = self.method.source;
        let needs = |value: &str, section: &str| {
            Invalid::because("method.source", value, format!("needs a {section} section, the critic it reads"))
        };
        match kind {
            SourceKind::DeterministicQ => Ok(Source::DeterministicQ),
            SourceKind::StartStateVariance => Ok(Source::StartStateVariance),
            SourceKind::ProbCritic => self.sac.dropout.clone().map(Source::ProbCritic).ok_or_else(|| needs("prob-critic", "[sac.dropout]")),
            SourceKind::QPrime if self.q_prime.is_none() => Err(needs("q-prime", "[q_prime]")),
            SourceKind::Ensemble if self.ensemble.is_none() => Err(needs("ensemble", "[ensemble]")),
            SourceKind::QPrime | SourceKind::Ensemble => Ok(Source::ExtraCritic(kind)),
        }
    }
}

/// A TOML syntax error on one line: `line N: message`.
fn one_line(e: &toml::de::Error, text: &str) -> String {
    match line_of(e, text) {
        Some(line) => format!("line {line}: {}", e.message()),
        None => e.message().to_string(),
    }
}

/// The 1-based line the error points at.
fn line_of(e: &toml::de::Error, text: &str) -> Option<usize> {
    e.span().map(|span| text[..span.start.min(text.len())].matches('\n').count() + 1)
}

/// For serde's "unknown field `x`, expected one of `a`, `b`": the closest expected name.
fn did_you_mean(message: &str) -> String {
    let Some(rest) = message.strip_prefix("unknown field `") else { return String::new() };
    let Some((unknown, expected)) = rest.split_once('`') else { return String::new() };
    expected
        .split('`')
        .skip(1)
        .step_by(2)
        .map(|name| (edit_distance(unknown, name), name))
        .filter(|&(d, name)| d <= name.len().max(unknown.len()) / 2)
        .min()
        .map_or(String::new(), |(_, name)| format!(" (did you mean `{name}`?)"))
}

/// Levenshtein distance between two short keys.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let substitution = diagonal + usize::from(ca != cb);
            diagonal = row[j + 1];
            row[j + 1] = substitution.min(row[j] + 1).min(diagonal + 1);
        }
    }
    row[b.len()]
}

/// Upper bounds of the budget's counts: far beyond any real run (the paper's is 50 designs of
/// 100–300 episodes), low enough that episode totals cannot overflow. Steps per episode are
/// bounded by the body's episode length.
const MAX_DESIGNS: usize = 100_000;
const MAX_EPISODES: usize = 1_000_000;
const MAX_ROBUST_EVALS: usize = 1000;
/// A design's minimum steps are at most this many times its episodes' full length: a walker
/// that falls at once takes a few steps an episode, and a design must still end.
const MAX_STEPS_FACTOR: usize = 1000;

impl DesignBudget {
    /// `n_presets`: the body's preset designs; `episode_steps`: the steps after which it ends
    /// an episode.
    fn validate(&self, n_presets: usize, episode_steps: usize) -> Result<(), Invalid> {
        at_least("designs.total", self.total, 1)?;
        at_most("designs.total", self.total, MAX_DESIGNS, "a sane budget")?;
        if self.presets == 0 {
            // The first design search scores candidates on start states, and only a trained
            // design gives those (and a Q worth searching).
            return Err(Invalid::new(
                "designs.presets",
                0,
                "at least 1: the first design search needs the start states and critic of a trained preset",
            ));
        }
        at_most("designs.presets", self.presets, n_presets, "the body's preset designs")?;
        at_most("designs.presets", self.presets, self.total, "designs.total")?;
        at_least("designs.episodes_init", self.episodes_init, 1)?;
        at_most("designs.episodes_init", self.episodes_init, MAX_EPISODES, "a sane budget")?;
        at_least("designs.episodes", self.episodes, 1)?;
        at_most("designs.episodes", self.episodes, MAX_EPISODES, "a sane budget")?;
        at_least("designs.steps_per_episode", self.steps_per_episode, 1)?;
        at_most("designs.steps_per_episode", self.steps_per_episode, episode_steps, "the body's episode length")?;
        at_most("designs.initial_episodes", self.initial_episodes, self.episodes.min(self.episodes_init), "episodes per design")?;
        let most_steps = |episodes: usize| episodes.saturating_mul(self.steps_per_episode).saturating_mul(MAX_STEPS_FACTOR);
        at_most("designs.min_steps_init", self.min_steps_init, most_steps(self.episodes_init), "episodes_init × steps_per_episode × 1000")?;
        at_most("designs.min_steps", self.min_steps, most_steps(self.episodes), "episodes × steps_per_episode × 1000")?;
        at_most("designs.robust_evals", self.robust_evals, MAX_ROBUST_EVALS, "a sane budget")
    }

    /// The budget of the preset phase alone: the presets, each as long as the run trains
    /// them. Never read before the first chosen design: budgets that differ only in the chosen
    /// designs' share one preset phase. The score too, which changes no training: it ranks and
    /// observes trained designs for the choices after the presets, and each run keeps its own
    /// `best/` by its own config's score (see `presets::run_shared`).
    pub fn preset_phase(&self) -> Self {
        let (total, episodes, min_steps, score) = (self.presets, self.episodes_init, self.min_steps_init, Score::default());
        Self { total, episodes, min_steps, score, ..self.clone() }
    }

    /// Whether the run reads the steps its designs took: a minimum of steps or updates per
    /// step. A run that reads none may resume from a checkpoint written before the steps were
    /// kept (which reads 0 of them).
    pub fn counts_steps(&self) -> bool {
        self.min_steps > 0 || self.min_steps_init > 0 || self.updates == UpdateSchedule::PerStep
    }

    /// How long the design at `index` trains (presets first).
    pub fn for_design(&self, index: usize) -> Budget {
        match index < self.presets {
            true => Budget { episodes: self.episodes_init, min_steps: self.min_steps_init },
            false => Budget { episodes: self.episodes, min_steps: self.min_steps },
        }
    }

    /// Counts an episode of `taken` steps into its design's `steps`, and returns the updates
    /// that follow it ([`Self::updates_after`]): the one count of the loop, the shared presets
    /// and the fidelity check's trainings.
    pub fn count_episode(&self, steps: &mut usize, taken: usize) -> (usize, usize) {
        let before = *steps;
        *steps += taken;
        self.updates_after(before, *steps)
    }

    /// The individual and population updates after a training episode that took its design
    /// from `before` to `after` environment steps (`updates`): per episode, the fixed counts;
    /// per step, the counts' share of the steps, ⌊n·after/L⌋ − ⌊n·before/L⌋ for L =
    /// `steps_per_episode`, so that the shares add up to ⌊n·steps/L⌋ with nothing stored (the
    /// loop runs none after the collect-only episodes: their whole shares are dropped, and the
    /// fraction they leave goes to the first trained episode).
    pub fn updates_after(&self, before: usize, after: usize) -> (usize, usize) {
        let length = self.steps_per_episode as u128;
        let share = |n: usize| match self.updates {
            UpdateSchedule::PerEpisode => n,
            UpdateSchedule::PerStep => ((n as u128 * after as u128) / length - (n as u128 * before as u128) / length) as usize,
        };
        (share(self.ind_updates), share(self.pop_updates))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bug: a sweep that said `designs.score = "median"` had a preset phase of its own, so
    /// `coadapt fidelity` refused the preset phase it had trained for the same protocol before
    /// the score existed ("holds the preset phase of another config"). The presets are trained
    /// before anything reads the score: every score shares one preset phase.
    #[test]
    fn the_score_does_not_split_the_preset_phase() {
        let median = DesignBudget { score: Score::Median, ..DesignBudget::default() };
        assert_eq!(median.preset_phase(), DesignBudget::default().preset_phase());
        assert_ne!(
            DesignBudget { min_steps_init: 10, ..median.clone() }.preset_phase(),
            median.preset_phase(),
            "what the presets read still counts"
        );
    }

    /// Per step, an episode's updates are its share of the counts per `steps_per_episode`
    /// steps, the remainders carried: over a design the total is ⌊n·steps/L⌋ whatever the
    /// episodes' lengths, and a full-length episode gets the per-episode count exactly.
    #[test]
    fn updates_per_step_add_up_over_a_design() {
        let budget = DesignBudget {
            steps_per_episode: 50,
            ind_updates: 10,
            pop_updates: 3,
            updates: UpdateSchedule::PerStep,
            ..DesignBudget::default()
        };
        let lengths = [7, 13, 50, 1, 29, 50, 3];
        let (mut steps, mut total) = (0, (0, 0));
        for n in lengths {
            let (ind, pop) = budget.updates_after(steps, steps + n);
            if n == 50 {
                assert_eq!((ind, pop), (10, 3), "a full-length episode after {steps} steps");
            }
            (steps, total) = (steps + n, (total.0 + ind, total.1 + pop));
        }
        assert_eq!(total, (10 * steps / 50, 3 * steps / 50));
        assert_eq!(budget.updates_after(0, 4), (0, 0), "4 steps earn no update of 10 per 50 yet");
        let per_episode = DesignBudget { updates: UpdateSchedule::PerEpisode, ..budget };
        assert_eq!(per_episode.updates_after(0, 4), (10, 3));
    }

    /// A budget with a minimum of steps: done at the first point where both counts are met,
    /// after at most one episode per step.
    #[test]
    fn a_budget_needs_its_episodes_and_its_steps() {
        let b = Budget { episodes: 3, min_steps: 120 };
        assert!(!b.reached(2, 500) && !b.reached(5, 119) && b.reached(3, 120));
        assert_eq!(b.most_episodes(), 120);
        assert_eq!(b.times(4), Budget { episodes: 12, min_steps: 480 });
        assert_eq!(b.to_string(), "3 episodes and 120 steps");
        assert_eq!(Budget { episodes: 3, min_steps: 0 }.to_string(), "3 episodes");
    }
}
