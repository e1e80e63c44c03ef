//! The run directory: everything a run writes, laid out for people and for `coadapt report`.
//!
//! ```text
//! DIR/config.toml          the resolved config (every field)
//! DIR/body/                the body trained: its spec, base merged (spec.toml), and its model
//!                          at the default design (model.xml); a resume checks them
//! DIR/designs.csv          one row per design: kind, ξ, μ/σ at selection, eval returns, best,
//!                          last and robust return
//! DIR/metrics.jsonl        one JSON object per episode (losses/*, charts/*, design/*)
//! DIR/tb/                  TensorBoard scalars
//! DIR/best/                the best design so far (design.json), its MJCF model (body.xml) and its policy (policy.safetensors)
//! DIR/checkpoints/         resumable state, see crate::checkpoint
//! DIR/DONE                 written last: the run finished
//! ```

use crate::fsio::write_atomic;
use crate::tensorboard::SummaryWriter;
use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// How a design was chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DesignKind {
    /// One of the body's preset designs (Alg. 2's initial designs).
    Preset,
    /// Chosen to learn: random (baseline) or optimistic.
    Explore,
    /// Chosen to perform: argmax of the predicted return (or pessimistic).
    Exploit,
}

impl DesignKind {
    /// The name written to `designs.csv`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Preset => "preset",
            Self::Explore => "explore",
            Self::Exploit => "exploit",
        }
    }
}

/// One design of the run and what it achieved.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DesignRecord {
    /// Position in the run, presets first (0-based).
    pub index: usize,
    /// How it was chosen.
    pub kind: DesignKind,
    /// The objective that chose it ("preset", "random", "mean", "ucb(1)", …).
    pub objective: String,
    /// The design vector ξ.
    pub xi: Vec<f32>,
    /// Predicted μ at selection (absent for presets and random draws).
    #[serde(with = "any_f32::option")]
    pub mu: Option<f32>,
    /// Predicted σ at selection.
    #[serde(with = "any_f32::option")]
    pub sigma: Option<f32>,
    /// μ of the same design on the same start states after it was trained on.
    #[serde(with = "any_f32::option")]
    pub mu_after: Option<f32>,
    /// σ after it was trained on (did training on it shrink its uncertainty?).
    #[serde(with = "any_f32::option")]
    pub sigma_after: Option<f32>,
    /// Deterministic evaluation return after each training episode.
    #[serde(with = "any_f32::vec")]
    pub returns: Vec<f32>,
    /// Mean return of the `designs.robust_evals` deterministic episodes after the last training
    /// episode, from the run's fixed reset seeds (absent before then, with `robust_evals = 0`,
    /// and in runs written before it existed).
    #[serde(default, with = "any_f32::option")]
    pub robust_return: Option<f32>,
}

impl DesignRecord {
    /// Design `index` as it starts: chosen as `kind` by `objective`, with no estimate and no
    /// episode yet.
    pub fn new(index: usize, kind: DesignKind, objective: impl Into<String>, xi: Vec<f32>) -> Self {
        let objective = objective.into();
        Self {
            index,
            kind,
            objective,
            xi,
            mu: None,
            sigma: None,
            mu_after: None,
            sigma_after: None,
            returns: Vec::new(),
            robust_return: None,
        }
    }

    /// Best evaluation return on this design (NaN before the first episode).
    pub fn best(&self) -> f32 {
        best_return(&self.returns)
    }
}

/// The best of `returns` (NaN when there are none).
pub(crate) fn best_return(returns: &[f32]) -> f32 {
    returns.iter().copied().fold(f32::NAN, f32::max)
}

/// The median of `returns`, the mean of the middle two for an even count (NaN when there are
/// none; a NaN return sorts above every number, as `f32::total_cmp` orders them).
pub fn median_return(returns: &[f32]) -> f32 {
    let mut sorted = returns.to_vec();
    sorted.sort_by(f32::total_cmp);
    let n = sorted.len();
    match n {
        0 => f32::NAN,
        _ if n % 2 == 1 => sorted[n / 2],
        // In f64: the mean of two f32s is exact there before the one rounding back.
        _ => ((f64::from(sorted[n / 2 - 1]) + f64::from(sorted[n / 2])) / 2.0) as f32,
    }
}

/// The best design of the run so far, as written to `best/design.json`, where it is numbered
/// from 1 (`"design"`), as in `designs.csv` and the CLI.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "BestDesignJson", into = "BestDesignJson")]
pub struct BestDesign {
    /// Position of the design in the run, presets first (0-based, as [`DesignRecord::index`]).
    pub index: usize,
    /// Episode (within that design) whose policy is saved.
    pub episode: usize,
    /// Its evaluation return.
    #[serde(with = "any_f32")]
    pub eval_return: f32,
    /// The design vector ξ.
    pub xi: Vec<f32>,
    /// Under `designs.score = "median"`, the median of the design's evaluation returns, which
    /// made it the best (its policy is then its final one); absent under the reference score.
    pub median_return: Option<f32>,
}

impl BestDesign {
    /// The value it is the best by: its median return where it has one, else its evaluation
    /// return.
    pub fn score(&self) -> f32 {
        self.median_return.unwrap_or(self.eval_return)
    }
}

/// [`BestDesign`] as JSON: `design` numbers it from 1; files written before that numbered it
/// from 0, as `index`, and still read.
#[derive(Serialize, Deserialize)]
struct BestDesignJson {
    #[serde(default)]
    design: Option<usize>,
    #[serde(default, skip_serializing)]
    index: Option<usize>,
    episode: usize,
    #[serde(with = "any_f32")]
    eval_return: f32,
    xi: Vec<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none", with = "any_f32::option")]
    median_return: Option<f32>,
}

impl From<BestDesign> for BestDesignJson {
    fn from(b: BestDesign) -> Self {
        let BestDesign { index, episode, eval_return, xi, median_return } = b;
        Self { design: Some(index + 1), index: None, episode, eval_return, xi, median_return }
    }
}

impl TryFrom<BestDesignJson> for BestDesign {
    type Error = String;

    fn try_from(j: BestDesignJson) -> Result<Self, String> {
        let index = match (j.design, j.index) {
            (Some(0), _) => return Err("design = 0: designs are numbered from 1".into()),
            (Some(design), _) => design - 1,
            (None, Some(index)) => index,
            (None, None) => return Err("missing field `design`".into()),
        };
        Ok(Self { index, episode: j.episode, eval_return: j.eval_return, xi: j.xi, median_return: j.median_return })
    }
}

/// serde of f32 values that may be NaN or ±∞ (a diverging critic's estimate, a NaN return),
/// which JSON has no numbers for: serde_json would write `null` and then fail to read it
/// back. They are written as the strings `"NaN"`, `"inf"` and `"-inf"`; finite values stay
/// numbers, and a `null` in an older file reads as NaN.
mod any_f32 {
    use serde::{Deserialize, Deserializer, Serialize, Serializer, de::Error};

    #[derive(Serialize, Deserialize)]
    #[serde(untagged)]
    enum Repr {
        Number(f32),
        Text(String),
        Null(()),
    }

    fn to_repr(v: f32) -> Repr {
        match v {
            v if v.is_finite() => Repr::Number(v),
            v if v.is_nan() => Repr::Text("NaN".into()),
            v if v > 0.0 => Repr::Text("inf".into()),
            _ => Repr::Text("-inf".into()),
        }
    }

    fn from_repr<E: Error>(r: Repr) -> Result<f32, E> {
        match r {
            Repr::Number(v) => Ok(v),
            Repr::Text(t) if t == "NaN" => Ok(f32::NAN),
            Repr::Text(t) if t == "inf" => Ok(f32::INFINITY),
            Repr::Text(t) if t == "-inf" => Ok(f32::NEG_INFINITY),
            Repr::Text(t) => Err(E::custom(format!("`{t}` is not a number (nor NaN, inf, -inf)"))),
            Repr::Null(()) => Ok(f32::NAN),
        }
    }

    pub fn serialize<S: Serializer>(v: &f32, s: S) -> Result<S::Ok, S::Error> {
        to_repr(*v).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
        from_repr(Repr::deserialize(d)?)
    }

    /// For `Option<f32>`: `null` is `None`.
    pub mod option {
        use super::*;

        pub fn serialize<S: Serializer>(v: &Option<f32>, s: S) -> Result<S::Ok, S::Error> {
            v.map(to_repr).serialize(s)
        }

        pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f32>, D::Error> {
            Option::<Repr>::deserialize(d)?.map(from_repr).transpose()
        }
    }

    /// For `Vec<f32>`.
    pub mod vec {
        use super::*;

        pub fn serialize<S: Serializer>(v: &[f32], s: S) -> Result<S::Ok, S::Error> {
            s.collect_seq(v.iter().map(|&x| to_repr(x)))
        }

        pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f32>, D::Error> {
            Vec::<Repr>::deserialize(d)?.into_iter().map(from_repr).collect()
        }
    }
}

/// An open run directory.
pub struct RunDir {
    root: PathBuf,
    metrics: File,
    tb: SummaryWriter,
}

/// Why a run directory cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    /// The directory holds a finished run; refusing to overwrite it.
    #[error("{0} holds a finished run (DONE exists); choose another --out or delete it")]
    Finished(PathBuf),
    /// The directory holds a run that has not finished; it should be resumed, not restarted.
    #[error("{0} holds an unfinished run; continue it with `coadapt run --resume {0}`")]
    Unfinished(PathBuf),
    /// A results file does not agree with the checkpoint a resume starts from.
    #[error("{path}: corrupt: {reason}; nothing was overwritten (restore the file, or start the run afresh)")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// An I/O error, with the path it concerns.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the OS said.
        source: io::Error,
    },
}

fn io_at(path: &Path) -> impl FnOnce(io::Error) -> RunDirError + '_ {
    move |source| RunDirError::Io { path: path.to_path_buf(), source }
}

impl RunDir {
    /// Creates a fresh run directory (it may exist, but must hold no run).
    pub fn create(root: &Path) -> Result<Self, RunDirError> {
        if root.join("DONE").exists() {
            return Err(RunDirError::Finished(root.to_path_buf()));
        }
        if root.join("config.toml").exists() {
            return Err(RunDirError::Unfinished(root.to_path_buf()));
        }
        std::fs::create_dir_all(root).map_err(io_at(root))?;
        Self::open(root)
    }

    /// Opens an existing run directory for resuming.
    pub fn open(root: &Path) -> Result<Self, RunDirError> {
        if root.join("DONE").exists() {
            return Err(RunDirError::Finished(root.to_path_buf()));
        }
        let metrics_path = root.join("metrics.jsonl");
        let metrics = OpenOptions::new().create(true).append(true).open(&metrics_path).map_err(io_at(&metrics_path))?;
        let best_dir = root.join("best");
        std::fs::create_dir_all(&best_dir).map_err(io_at(&best_dir))?;
        let tb_dir = root.join("tb");
        let tb = SummaryWriter::open(&tb_dir).map_err(io_at(&tb_dir))?;
        Ok(Self { root: root.to_path_buf(), metrics, tb })
    }

    /// The directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Path of a file inside the run directory.
    pub fn path(&self, name: &str) -> PathBuf {
        self.root.join(name)
    }

    /// Writes `name` atomically.
    pub fn write(&self, name: &str, bytes: &[u8]) -> Result<(), RunDirError> {
        let path = self.path(name);
        write_atomic(&path, bytes).map_err(io_at(&path))
    }

    /// Appends one episode's metrics to `metrics.jsonl` and TensorBoard.
    pub fn log_metrics(&mut self, step: u64, metrics: &[(&str, f32)]) -> Result<(), RunDirError> {
        let mut line = serde_json::Map::new();
        line.insert("step".into(), step.into());
        for &(key, value) in metrics {
            line.insert(key.into(), json_number(value));
            self.tb.add_scalar(key, value, step).map_err(io_at(self.tb.path()))?;
        }
        let mut text = serde_json::Value::Object(line).to_string();
        text.push('\n');
        let path = self.root.join("metrics.jsonl");
        self.metrics.write_all(text.as_bytes()).map_err(io_at(&path))
    }

    /// Flushes the append-only logs and returns their lengths, which a checkpoint records so
    /// that a resume can cut off what was logged after it.
    pub fn sync_logs(&mut self) -> Result<LogLengths, RunDirError> {
        let metrics_path = self.root.join("metrics.jsonl");
        self.metrics.sync_all().map_err(io_at(&metrics_path))?;
        self.tb.flush().map_err(io_at(self.tb.path()))?;
        Ok(LogLengths { metrics: file_len(&metrics_path)?, tensorboard: file_len(self.tb.path())? })
    }

    /// Before a resume from a checkpoint with `history` and log `lengths`: checks that the
    /// results files hold what the checkpoint says was written, so that a damaged file stops
    /// the resume instead of being cut or rewritten. The logs must be at least as long as
    /// recorded, with whole JSON records up to there; `designs.csv` must hold every design of
    /// the checkpoint, the finished ones exactly as it would write them.
    pub fn verify_results(&self, history: &[DesignRecord], lengths: &LogLengths) -> Result<(), RunDirError> {
        verify_metrics(&self.root.join("metrics.jsonl"), lengths.metrics)?;
        verify_length(self.tb.path(), lengths.tensorboard)?;
        verify_designs(&self.root.join("designs.csv"), history)
    }

    /// Cuts the logs back to the lengths a checkpoint recorded (resume).
    pub fn truncate_logs(&mut self, lengths: &LogLengths) -> Result<(), RunDirError> {
        // Records still buffered would otherwise land after the cut when this writer drops.
        self.tb.flush().map_err(io_at(self.tb.path()))?;
        let metrics_path = self.root.join("metrics.jsonl");
        truncate(&metrics_path, lengths.metrics)?;
        truncate(self.tb.path(), lengths.tensorboard)?;
        *self = Self::open(&self.root.clone())?;
        Ok(())
    }

    /// Rewrites `designs.csv` from the run's history.
    pub fn write_designs(&self, history: &[DesignRecord]) -> Result<(), RunDirError> {
        self.write("designs.csv", designs_csv(history).as_bytes())
    }

    /// Marks the run finished.
    pub fn finish(&self) -> Result<(), RunDirError> {
        self.write("DONE", b"")
    }
}

/// Lengths of the append-only logs at a checkpoint.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LogLengths {
    /// Bytes of `metrics.jsonl`.
    pub metrics: u64,
    /// Bytes of the TensorBoard event file.
    pub tensorboard: u64,
}

fn file_len(path: &Path) -> Result<u64, RunDirError> {
    std::fs::metadata(path).map(|m| m.len()).map_err(io_at(path))
}

fn corrupt(path: &Path, reason: impl Into<String>) -> RunDirError {
    RunDirError::Corrupt { path: path.to_path_buf(), reason: reason.into() }
}

/// The file's bytes; a missing file reads as empty.
fn read_or_empty(path: &Path) -> Result<Vec<u8>, RunDirError> {
    match std::fs::read(path) {
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(Vec::new()),
        other => other.map_err(io_at(path)),
    }
}

fn verify_length(path: &Path, recorded: u64) -> Result<u64, RunDirError> {
    let len = std::fs::metadata(path).map_or(0, |m| m.len());
    if len < recorded {
        return Err(corrupt(path, format!("{len} bytes, fewer than the {recorded} the checkpoint recorded (truncated?)")));
    }
    Ok(len)
}

/// Every line up to `recorded` bytes is one JSON object with a `step`.
fn verify_metrics(path: &Path, recorded: u64) -> Result<(), RunDirError> {
    verify_length(path, recorded)?;
    let bytes = read_or_empty(path)?;
    let logged = &bytes[..recorded as usize];
    if !logged.is_empty() && !logged.ends_with(b"\n") {
        return Err(corrupt(path, format!("byte {recorded}, where the checkpoint ends, is inside a line")));
    }
    for (i, line) in logged.split(|&b| b == b'\n').filter(|l| !l.is_empty()).enumerate() {
        let record: Result<serde_json::Map<String, serde_json::Value>, _> = serde_json::from_slice(line);
        match record {
            Ok(map) if map.get("step").is_some_and(serde_json::Value::is_u64) => {}
            Ok(_) => return Err(corrupt(path, format!("line {}: no `step`", i + 1))),
            Err(e) => return Err(corrupt(path, format!("line {}: not a JSON object: {e}", i + 1))),
        }
    }
    Ok(())
}

/// Fields of a `designs.csv` row up to `sigma`: fixed once the design is chosen.
fn chosen_part(row: &str, dim: usize) -> Vec<&str> {
    row.split(',').take(3 + dim + 2).collect()
}

/// `designs.csv` is rewritten after every episode, so it holds at least the checkpoint's
/// designs; a finished design's row never changes again, and at most one design can have
/// started after the checkpoint.
fn verify_designs(path: &Path, history: &[DesignRecord]) -> Result<(), RunDirError> {
    // A missing file is written anew from the checkpoint's history after the next episode.
    let bytes = match std::fs::read(path) {
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
        other => other.map_err(io_at(path))?,
    };
    let text = std::str::from_utf8(&bytes).map_err(|e| corrupt(path, format!("not UTF-8: {e}")))?;
    let numbered = numbered_from_one(text);
    let text = with_robust_column(&numbered);
    let expected = designs_csv(history);
    let (mut want, mut have) = (expected.lines(), text.lines());
    let header = want.next().expect("designs_csv writes a header");
    if have.next() != Some(header) {
        return Err(corrupt(path, "the header is not the run's"));
    }
    if !text.ends_with('\n') {
        return Err(corrupt(path, "the last line is cut off (truncated?)"));
    }
    let fields = header.split(',').count();
    let rows: Vec<&str> = have.collect();
    if let Some(i) = rows.iter().position(|r| r.split(',').count() != fields) {
        return Err(corrupt(path, format!("line {} does not have the {fields} fields of the header", i + 2)));
    }
    if rows.len() < history.len() || rows.len() > history.len() + 1 {
        return Err(corrupt(path, format!("{} designs, the checkpoint has {}", rows.len(), history.len())));
    }
    let dim = history.first().map_or(0, |r| r.xi.len());
    for (i, (want, have)) in want.zip(&rows).enumerate() {
        let finished = i + 1 < history.len();
        if (finished && want != *have) || chosen_part(want, dim) != chosen_part(have, dim) {
            return Err(corrupt(path, format!("line {} (design {}) differs from the checkpoint", i + 2, i + 1)));
        }
    }
    Ok(())
}

/// A `designs.csv` as this version writes it: one written before designs were numbered from 1
/// (first column `index`, from 0) is renumbered, so that a run started then still resumes (and
/// its next rewrite of the file numbers it from 1). Rows whose first field is not a number are
/// left as they are, for the comparison to reject.
fn numbered_from_one(text: &str) -> std::borrow::Cow<'_, str> {
    let Some(rest) = text.strip_prefix("index,") else {
        return text.into();
    };
    let mut lines = rest.split_inclusive('\n');
    let mut out = format!("design,{}", lines.next().unwrap_or_default());
    for line in lines {
        match line.split_once(',').and_then(|(index, tail)| Some((index.parse::<usize>().ok()?, tail))) {
            Some((index, tail)) => out.push_str(&format!("{},{tail}", index + 1)),
            None => out.push_str(line),
        }
    }
    out.into()
}

/// A `designs.csv` written before `robust_return` existed gets the column, empty, after
/// `final_return`, so that a run started then still resumes; its designs have no robust return.
fn with_robust_column(text: &str) -> std::borrow::Cow<'_, str> {
    let header = text.lines().next().unwrap_or_default().split(',').collect::<Vec<_>>();
    let Some(at) = header.iter().position(|&c| c == "final_return").filter(|_| !header.contains(&"robust_return")) else {
        return text.into();
    };
    let insert = |line: &str, field: &str| {
        let mut fields: Vec<&str> = line.split(',').collect();
        fields.insert((at + 1).min(fields.len()), field);
        fields.join(",")
    };
    let mut lines = text.split_inclusive('\n');
    let mut out = insert(lines.next().unwrap_or_default(), "robust_return");
    for line in lines {
        out.push_str(&insert(line, ""));
    }
    out.into()
}

fn truncate(path: &Path, len: u64) -> Result<(), RunDirError> {
    let file = OpenOptions::new().write(true).open(path).map_err(io_at(path))?;
    file.set_len(len).map_err(io_at(path))?;
    file.sync_all().map_err(io_at(path))
}

/// JSON has no NaN: a non-finite metric is written as null (and stays visible as a gap).
fn json_number(value: f32) -> serde_json::Value {
    serde_json::Number::from_f64(f64::from(value)).map_or(serde_json::Value::Null, serde_json::Value::Number)
}

/// `designs.csv`: one row per design, numbered from 1 (`design`, as the CLI and the report
/// number them); `returns` holds every evaluation, `;`-separated.
pub fn designs_csv(history: &[DesignRecord]) -> String {
    let dim = history.first().map_or(0, |r| r.xi.len());
    let mut out = String::from("design,kind,objective");
    for i in 0..dim {
        out.push_str(&format!(",xi_{i}"));
    }
    out.push_str(",mu,sigma,mu_after,sigma_after,episodes,best_return,final_return,robust_return,returns\n");
    for r in history {
        let xi: String = r.xi.iter().map(|x| format!(",{x}")).collect();
        let opt = |v: Option<f32>| v.map_or(String::new(), |v| v.to_string());
        let last = r.returns.last().map_or(String::new(), |v| v.to_string());
        let returns: Vec<String> = r.returns.iter().map(|v| v.to_string()).collect();
        out.push_str(&format!(
            "{},{},{}{xi},{},{},{},{},{},{},{last},{},{}\n",
            r.index + 1,
            r.kind.as_str(),
            r.objective,
            opt(r.mu),
            opt(r.sigma),
            opt(r.mu_after),
            opt(r.sigma_after),
            r.returns.len(),
            if r.returns.is_empty() { String::new() } else { r.best().to_string() },
            opt(r.robust_return),
            returns.join(";"),
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The median of an odd count is its middle value, of an even count the mean of the middle
    /// two, whatever the order; none gives NaN. A walker's one lucky stand does not move it.
    #[test]
    fn the_median_return_is_the_middle_of_the_sorted_returns() {
        assert_eq!(median_return(&[150.0, 1000.0, 140.0]), 150.0);
        assert_eq!(median_return(&[20.0, 10.0, 1000.0, 30.0]), 25.0);
        assert_eq!(median_return(&[7.5]), 7.5);
        assert!(median_return(&[]).is_nan());
    }

    #[test]
    fn a_finished_run_is_never_reopened() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunDir::create(dir.path()).unwrap();
        run.finish().unwrap();
        assert!(matches!(RunDir::create(dir.path()), Err(RunDirError::Finished(_))));
        assert!(matches!(RunDir::open(dir.path()), Err(RunDirError::Finished(_))));
    }

    #[test]
    fn truncating_logs_drops_what_came_after_a_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        let mut run = RunDir::create(dir.path()).unwrap();
        run.log_metrics(0, &[("charts/eval_return", 1.0)]).unwrap();
        let mark = run.sync_logs().unwrap();
        run.log_metrics(1, &[("charts/eval_return", f32::NAN)]).unwrap();
        run.truncate_logs(&mark).unwrap();
        let text = std::fs::read_to_string(run.path("metrics.jsonl")).unwrap();
        assert_eq!(text, "{\"charts/eval_return\":1.0,\"step\":0}\n");
    }

    /// Bug: TensorBoard records still buffered when the logs were cut back were flushed by the
    /// old writer as it dropped, after the cut, so they survived the truncation.
    #[test]
    fn truncating_logs_drops_buffered_tensorboard_records() {
        let dir = tempfile::tempdir().unwrap();
        let mut run = RunDir::create(dir.path()).unwrap();
        run.log_metrics(0, &[("charts/eval_return", 1.0)]).unwrap();
        let mark = run.sync_logs().unwrap();
        run.log_metrics(1, &[("charts/eval_return", 2.0)]).unwrap();
        run.truncate_logs(&mark).unwrap();
        drop(run);
        assert_eq!(std::fs::metadata(dir.path().join("tb/events.out.tfevents.coadapt")).unwrap().len(), mark.tensorboard);
    }

    /// Bug: a resume before the first checkpoint truncated the TensorBoard file to 0 bytes and
    /// reopened it as an existing file, so it lost its leading `file_version` record for good.
    #[test]
    fn a_log_truncated_to_nothing_gets_its_tensorboard_header_back() {
        let dir = tempfile::tempdir().unwrap();
        let mut run = RunDir::create(dir.path()).unwrap();
        let has_header = |bytes: &[u8]| bytes.windows(13).any(|w| w == b"brain.Event:2");
        let header = std::fs::read(run.tb.path()).unwrap();
        assert!(has_header(&header));
        run.log_metrics(0, &[("charts/eval_return", 1.0)]).unwrap();
        run.truncate_logs(&LogLengths::default()).unwrap();
        let reopened = std::fs::read(run.tb.path()).unwrap();
        assert!(has_header(&reopened) && reopened.len() == header.len(), "only the header again");
    }

    #[test]
    fn designs_csv_has_one_row_per_design() {
        let rec = DesignRecord {
            index: 0,
            kind: DesignKind::Preset,
            objective: "preset".into(),
            xi: vec![1.0, 1.5],
            mu: None,
            sigma: None,
            mu_after: Some(0.5),
            sigma_after: None,
            returns: vec![1.0, 3.0, 2.0],
            robust_return: Some(2.5),
        };
        let csv = designs_csv(&[rec]);
        assert_eq!(
            csv,
            "design,kind,objective,xi_0,xi_1,mu,sigma,mu_after,sigma_after,episodes,best_return,final_return,robust_return,returns\n\
             1,preset,preset,1,1.5,,,0.5,,3,3,2,2.5,1;3;2\n"
        );
    }

    fn two_designs() -> Vec<DesignRecord> {
        (0..2)
            .map(|index| DesignRecord {
                index,
                kind: if index == 0 { DesignKind::Preset } else { DesignKind::Exploit },
                objective: if index == 0 { "preset".into() } else { "mean".into() },
                xi: vec![1.0 + index as f32, 1.5],
                mu: None,
                sigma: None,
                mu_after: None,
                sigma_after: None,
                returns: vec![1.0, 2.0],
                robust_return: None,
            })
            .collect()
    }

    /// Bug: `designs.csv` numbered designs from 0 while `coadapt run` printed "design 7/10"
    /// for the 7th (and "best design #6" for it at the end). Designs are now numbered from 1
    /// everywhere; a run directory written before still resumes (as one written before
    /// `robust_return` existed does).
    #[test]
    fn a_designs_csv_numbered_from_0_still_resumes() {
        let history = two_designs();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("designs.csv");
        let csv = designs_csv(&history);
        assert!(csv.lines().nth(1).unwrap().starts_with("1,preset,") && csv.lines().nth(2).unwrap().starts_with("2,exploit,"));
        let legacy = "index,kind,objective,xi_0,xi_1,mu,sigma,mu_after,sigma_after,episodes,best_return,final_return,returns\n\
                      0,preset,preset,1,1.5,,,,,2,2,2,1;2\n\
                      1,exploit,mean,2,1.5,,,,,2,2,2,1;2\n";
        assert_eq!(with_robust_column(&numbered_from_one(legacy)), csv);
        std::fs::write(&path, legacy).unwrap();
        verify_designs(&path, &history).unwrap();
        let shifted = legacy.replace("\n1,exploit", "\n2,exploit");
        std::fs::write(&path, shifted).unwrap();
        assert!(verify_designs(&path, &history).unwrap_err().to_string().contains("(design 2) differs"));
    }

    /// `best/design.json` names the design as `designs.csv` does, from 1; one written before,
    /// with `index` from 0, reads as the same design.
    #[test]
    fn best_design_json_numbers_from_1_and_reads_the_old_index() {
        let best = BestDesign { index: 6, episode: 2, eval_return: 1.5, xi: vec![1.0, 2.0], median_return: None };
        let json = serde_json::to_value(&best).unwrap();
        assert_eq!(json["design"], 7);
        assert!(json.get("index").is_none());
        assert_eq!(serde_json::from_value::<BestDesign>(json).unwrap(), best);
        let old = r#"{"index": 6, "episode": 2, "eval_return": 1.5, "xi": [1.0, 2.0]}"#;
        assert_eq!(serde_json::from_str::<BestDesign>(old).unwrap(), best);
        let zero = r#"{"design": 0, "episode": 2, "eval_return": 1.5, "xi": [1.0, 2.0]}"#;
        assert!(serde_json::from_str::<BestDesign>(zero).unwrap_err().to_string().contains("numbered from 1"));
    }

    /// A best design kept by its median names that median (the value it is the best by); one
    /// kept by its evaluation writes no such field.
    #[test]
    fn a_best_design_by_its_median_writes_and_reads_it() {
        let by_median = BestDesign { index: 2, episode: 4, eval_return: 90.0, xi: vec![1.0], median_return: Some(150.0) };
        let json = serde_json::to_value(&by_median).unwrap();
        assert_eq!(json["median_return"], 150.0);
        assert_eq!(serde_json::from_value::<BestDesign>(json).unwrap(), by_median);
        assert_eq!(by_median.score(), 150.0);
        let by_eval = BestDesign { median_return: None, ..by_median };
        assert!(serde_json::to_value(&by_eval).unwrap().get("median_return").is_none());
        assert_eq!(by_eval.score(), 90.0);
    }
}
