//! The sweep file: methods, bodies, seeds and overrides, checked and expanded into runs.

use super::{Run, Sweep, SweepError};
use crate::config::{Config, ConfigError};
use coadapt_env::EnvKind;
use coadapt_params::Invalid;
use serde::Deserialize;
use std::collections::BTreeSet;
use std::path::Path;

/// A sweep file, as written: what to compare. [`SweepFile::check`] expands it into a [`Sweep`].
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// The methods to compare, in report order. At least one; names unique.
    pub methods: Vec<MethodSpec>,
    /// The seeds every method runs with.
    pub seeds: Seeds,
    /// Bodies every method runs on (unique, at least one); absent = each method's config's env.
    #[serde(default)]
    pub envs: Option<Vec<EnvKind>>,
    /// Overrides applied to every method's config before its own `set` (a shared budget),
    /// nested as in a config file (`[set.designs]`).
    #[serde(default)]
    pub set: toml::Table,
}

/// One method of a sweep: a base config and the fields it changes.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MethodSpec {
    /// Label in reports and name of its directory: letters, digits, `.`, `_`, `-`.
    pub name: String,
    /// A config file, relative to the sweep file's folder, or a preset name (paper, cpu, smoke).
    pub config: String,
    /// Fields to override in that config, nested as in a config file (`set.designs.total = 10`).
    /// `name` and `seed` are set by the sweep and cannot be overridden.
    #[serde(default)]
    pub set: toml::Table,
}

/// The largest `seeds = n`: far above any sweep, low enough to expand.
const MAX_SEEDS: u64 = 100_000;

/// Which seeds every method runs with.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(untagged, expecting = "a number of seeds (`seeds = 5` for 0..5) or a list of seeds (`seeds = [0, 3]`)")]
pub enum Seeds {
    /// `seeds = n`: the seeds 0, 1, …, n−1. At least 1, at most 100,000.
    Count(u64),
    /// `seeds = [a, b, …]`: these seeds, in this order. Non-empty, unique.
    List(Vec<u64>),
}

impl Seeds {
    fn expand(&self) -> Vec<u64> {
        match self {
            Self::Count(n) => (0..*n).collect(),
            Self::List(seeds) => seeds.clone(),
        }
    }
}

impl SweepFile {
    /// Parses a sweep file's text; `path` only names it in errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, SweepError> {
        toml::from_str(text).map_err(|e| SweepError::Parse { path: path.to_path_buf(), message: e.to_string().trim_end().to_string() })
    }

    /// Validates every field and resolves every run's config; config files are looked up
    /// relative to `base` (the sweep file's folder) before preset names.
    pub fn check(self, base: &Path) -> Result<Sweep, SweepError> {
        if self.methods.is_empty() {
            return Err(range("methods", "[]", "must list at least one method"));
        }
        for (i, method) in self.methods.iter().enumerate() {
            check_name(&format!("methods[{i}].name"), &method.name)?;
        }
        unique("methods.name", self.methods.iter().map(|m| m.name.clone()))?;
        if let Seeds::Count(n) = self.seeds
            && n > MAX_SEEDS
        {
            return Err(range("seeds", n, &format!("at most {MAX_SEEDS} (a list of seeds is unbounded)")));
        }
        let seeds = self.seeds.expand();
        if seeds.is_empty() {
            return Err(range("seeds", "0", "must be at least 1 (or a non-empty list)"));
        }
        unique("seeds", seeds.iter().copied())?;
        if let Some(envs) = &self.envs {
            if envs.is_empty() {
                return Err(range("envs", "[]", "must list at least one env, or be left out"));
            }
            unique("envs", envs.iter().map(|e| e.name()))?;
        }
        let mut runs = Vec::new();
        for method in &self.methods {
            let base_cfg = method.resolve(base, &self.set)?;
            let envs = self.envs.clone().unwrap_or_else(|| vec![base_cfg.env.clone()]);
            for env in envs {
                for &seed in &seeds {
                    let config = Config { env: env.clone(), seed, ..base_cfg.clone() };
                    config.clone().check().map_err(|source| SweepError::Method { method: method.name.clone(), source })?;
                    runs.push(Run { index: runs.len(), method: method.name.clone(), env: env.clone(), seed, config });
                }
            }
        }
        Ok(Sweep { runs })
    }
}

impl MethodSpec {
    /// The base config with the sweep's `shared` overrides, then the method's, applied and the
    /// method's name set.
    fn resolve(&self, base: &Path, shared: &toml::Table) -> Result<Config, SweepError> {
        let err = |source| SweepError::Method { method: self.name.clone(), source };
        for field in ["name", "seed"] {
            if let Some(value) = self.set.get(field).or(shared.get(field)) {
                let reason = "set by the sweep (method name, seeds), not overridable";
                return Err(err(Invalid::because(format!("set.{field}"), value, reason).into()));
            }
        }
        let file = base.join(&self.config);
        let cfg = if file.is_file() { Config::load(&file.to_string_lossy()) } else { Config::load(&self.config) };
        let cfg = cfg.map_err(|e| match e {
            ConfigError::UnknownPreset { .. } => {
                err(ConfigError::Parse(format!("config = '{}': no file {} and no preset of that name", self.config, file.display())))
            }
            other => err(other),
        })?;
        let toml::Value::Table(mut table) = toml::Value::try_from(&cfg).expect("a Config always serializes") else {
            unreachable!("a Config serializes to a table")
        };
        coadapt_params::merge_tables(&mut table, shared);
        coadapt_params::merge_tables(&mut table, &self.set);
        let mut cfg: Config = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| err(ConfigError::Parse(format!("set: {}", e.to_string().trim_end()))))?;
        cfg.name = self.name.clone();
        Ok(cfg)
    }
}

fn range(field: &str, value: impl std::fmt::Display, allowed: &str) -> SweepError {
    Invalid::because(field, value, allowed).into()
}

/// A method name must be one path component that every file system and shell takes as is.
fn check_name(field: &str, name: &str) -> Result<(), SweepError> {
    let ok_char = |c: char| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-');
    if name.is_empty() || name.starts_with('.') || !name.chars().all(ok_char) {
        return Err(range(field, format!("{name:?}"), "letters, digits, '.', '_', '-', not starting with '.'"));
    }
    Ok(())
}

fn unique<T: Ord + std::fmt::Display>(field: &str, values: impl Iterator<Item = T>) -> Result<(), SweepError> {
    let mut seen = BTreeSet::new();
    for value in values {
        if seen.contains(&value) {
            return Err(range(field, &value, "appears twice; every entry must be unique"));
        }
        seen.insert(value);
    }
    Ok(())
}
