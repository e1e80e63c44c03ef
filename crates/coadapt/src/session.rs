//! Starting a run in a fresh directory, or picking one up from its newest checkpoint.

use crate::RunError;
use crate::checkpoint;
use crate::config::{Config, ValidConfig};
use crate::fsio::write_atomic;
use crate::rundir::{LogLengths, RunDir};
use crate::state::RunState;
use coadapt_env::BodySpec;
use std::path::Path;

/// A run ready to go: its checked config, its directory and the state to continue from.
pub struct Session {
    /// The run's config.
    pub cfg: ValidConfig,
    /// Its directory.
    pub dir: RunDir,
    /// Where it stands.
    pub state: RunState,
}

/// Starts a new run of `cfg` in `out`, writing the resolved config and the body first.
pub fn start(cfg: Config, out: &Path) -> Result<Session, RunError> {
    let cfg = cfg.check()?;
    let dir = RunDir::create(out)?;
    dir.write("config.toml", cfg.get().to_toml().as_bytes())?;
    write_body(&dir, &body_texts(&cfg)?)?;
    let state = RunState::new(&cfg);
    Ok(Session { cfg, dir, state })
}

/// The body a run trains, as its directory records it: the spec with its `base` merged
/// (`body/spec.toml`) and the model at the default design (`body/model.xml`). The config names
/// a spec by path (or a shipped body by name), so a spec edited after the start would make a
/// resumed run another run; these copies let a resume tell.
const BODY_FILES: [&str; 2] = ["body/spec.toml", "body/model.xml"];

/// The texts of [`BODY_FILES`] for `cfg`'s body.
fn body_texts(cfg: &ValidConfig) -> Result<[String; 2], RunError> {
    let env = cfg.env();
    let spec = toml::to_string_pretty(&env.body().spec).expect("a body spec always serializes");
    Ok([spec, env.mjcf(env.design_space().default_design())?])
}

/// Writes [`BODY_FILES`] with their `texts`.
fn write_body(dir: &RunDir, texts: &[String; 2]) -> Result<(), RunError> {
    for (name, text) in BODY_FILES.iter().zip(texts) {
        dir.write(name, text.as_bytes())?;
    }
    Ok(())
}

/// The body of `cfg` must be the one the run in `run_dir` started with: the same spec (read
/// back and compared as data, so that a change of TOML formatting does not count) and the
/// same model text. Passes for a run directory written before the body was recorded.
pub fn verify_body(run_dir: &Path, cfg: &ValidConfig) -> Result<(), RunError> {
    check_body(run_dir, cfg, &body_texts(cfg)?)
}

/// [`verify_body`] against `cfg`'s body rendered as `texts` ([`body_texts`]).
fn check_body(run_dir: &Path, cfg: &ValidConfig, [spec, model]: &[String; 2]) -> Result<(), RunError> {
    let current = &cfg.env().body().spec;
    check_record(run_dir, cfg, BODY_FILES[0], |saved| {
        saved == spec.as_str() || toml::from_str::<BodySpec>(saved).is_ok_and(|s| &s == current)
    })?;
    check_record(run_dir, cfg, BODY_FILES[1], |saved| saved == model.as_str())
}

/// The body record `name` of `run_dir` must pass `same`; a missing one passes.
fn check_record(run_dir: &Path, cfg: &ValidConfig, name: &str, same: impl Fn(&str) -> bool) -> Result<(), RunError> {
    let path = run_dir.join(name);
    match std::fs::read_to_string(&path) {
        Ok(saved) if same(&saved) => Ok(()),
        Ok(_) => Err(RunError::BodyChanged { dir: run_dir.to_path_buf(), file: name.to_string(), body: cfg.env().source() }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(RunError::io(&path, e)),
    }
}

/// Resumes the run in `run_dir` from its newest usable checkpoint (or from the start, when it
/// stopped before the first one). `requested` is the config the user passed, if any: it must
/// equal the run's own, and the body the one it started with ([`verify_body`]), unless `force`.
pub fn resume(run_dir: &Path, requested: Option<Config>, force: bool) -> Result<Session, RunError> {
    let saved = saved_config(run_dir)?;
    let cfg = match requested {
        // Checked first: an invalid request is a usage error, whether or not it differs.
        Some(req) => match req.clone().check()? {
            cfg if cfg.get() == &saved => cfg,
            _ if !force => return Err(RunError::ConfigChanged { dir: run_dir.to_path_buf(), diff: config_diff(&saved, &req) }),
            cfg => {
                let path = run_dir.join("config.toml");
                write_atomic(&path, cfg.get().to_toml().as_bytes()).map_err(|e| RunError::io(&path, e))?;
                cfg
            }
        },
        None => saved.check()?,
    };
    let mut dir = RunDir::open(run_dir)?;
    // Rendered once, for the check and the record alike.
    let body = body_texts(&cfg)?;
    if !force {
        check_body(run_dir, &cfg, &body)?;
    }
    // A directory written before the body was recorded gets its record now; with `force` a
    // changed body is recorded anew.
    write_body(&dir, &body)?;
    let state = match checkpoint::load_latest(&mut dir, &cfg)? {
        Some(state) => state,
        None => {
            dir.truncate_logs(&LogLengths::default())?;
            RunState::new(&cfg)
        }
    };
    Ok(Session { cfg, dir, state })
}

/// Every field that differs between the two configs, as `field: old -> new` lines.
pub fn config_diff(old: &Config, new: &Config) -> String {
    let (a, b) = (flatten(old), flatten(new));
    let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    let missing = || "(absent)".to_string();
    keys.into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| format!("  {k}: {} -> {}", a.get(k).cloned().unwrap_or_else(missing), b.get(k).cloned().unwrap_or_else(missing)))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The config as `dotted.field -> value` pairs.
fn flatten(cfg: &Config) -> std::collections::BTreeMap<String, String> {
    fn walk(prefix: &str, value: &toml::Value, out: &mut std::collections::BTreeMap<String, String>) {
        match value {
            toml::Value::Table(table) => {
                for (key, v) in table {
                    let path = if prefix.is_empty() { key.clone() } else { format!("{prefix}.{key}") };
                    walk(&path, v, out);
                }
            }
            other => {
                out.insert(prefix.to_string(), other.to_string());
            }
        }
    }
    let mut out = std::collections::BTreeMap::new();
    walk("", &toml::Value::try_from(cfg).expect("a Config always serializes"), &mut out);
    out
}

/// The config the run in `run_dir` was started with (its `config.toml`), unchecked.
pub fn saved_config(run_dir: &Path) -> Result<Config, RunError> {
    let path = run_dir.join("config.toml");
    let text = std::fs::read_to_string(&path).map_err(|e| RunError::io(&path, e))?;
    Ok(Config::from_toml(&text)?)
}
