//! Reading run directories into typed data, tolerantly: whatever is missing or damaged is
//! recorded in [`RunData::problems`] (and shown in the report), never a panic, never dropped.

use coadapt::analysis::ssv_file_name;
use coadapt::analysis::surrogate::{PANEL_FILE, SUMMARY_FILE, TRAINED_FILE};
use coadapt::rundir::BestDesign;
use coadapt::{Config, DesignKind, DesignRecord};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Names that make a folder without `config.toml` look like a run that lost its config.
const RUN_TRACES: [&str; 6] = ["designs.csv", "metrics.jsonl", "checkpoints", "best", "DONE", "tb"];

/// One training episode's line of `metrics.jsonl`.
#[derive(Clone, Debug, PartialEq)]
pub struct MetricRow {
    /// Global training episode (`step`).
    pub step: u64,
    /// Every other key; `None` where the run wrote null (a non-finite value: a divergence).
    pub values: BTreeMap<String, Option<f64>>,
}

/// One row of a start-state-variance analysis (`ssv_seen.csv` / `ssv_unseen.csv`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SsvRow {
    /// Mean of Q over the start states.
    pub mu: Option<f64>,
    /// Standard deviation of Q over the start states.
    pub std: f64,
}

/// Q̄(s, ξ) of one design on each start state of an analysis (a block of `ssv_states.csv`).
#[derive(Clone, Debug, PartialEq)]
pub struct StateValues {
    /// A seen design (else an unseen one).
    pub seen: bool,
    /// Its row in `ssv_seen.csv` / `ssv_unseen.csv` (from 0).
    pub design: usize,
    /// Q̄ on each start state, in the order of the draw.
    pub q: Vec<f64>,
}

/// One start-state-variance analysis of a run: `ssv_seen.csv`, `ssv_unseen.csv`,
/// `ssv_states.csv`, or the same with `-at-design-K` in their names.
#[derive(Clone, Debug, PartialEq)]
pub struct SsvAnalysis {
    /// The design count whose snapshot it analysed (`--at-design K`); `None`: the run's newest
    /// checkpoint.
    pub at_design: Option<usize>,
    /// `ssv_seen*.csv`, empty when absent.
    pub seen: Vec<SsvRow>,
    /// `ssv_unseen*.csv`, empty when absent.
    pub unseen: Vec<SsvRow>,
    /// `ssv_states*.csv`, empty when absent (written since the seed's Fig. 4.3 is drawn).
    pub states: Vec<StateValues>,
}

/// One row of `surrogate_summary.csv`: how one surrogate predicted one group of the panel at
/// one snapshot.
#[derive(Clone, Debug, PartialEq)]
pub struct SurrogateSummaryRow {
    /// The snapshot's design count.
    pub snapshot: usize,
    /// The training episodes behind the snapshot (every design before it, presets included).
    pub global_episode: u64,
    /// The surrogate (`deterministic-q`, `q-prime`, …).
    pub source: String,
    /// `all`, `corner` or `interior`.
    pub group: String,
    /// Designs in the group.
    pub n: usize,
    /// Spearman ρ of μ against the zero-shot discounted value.
    pub rho_discounted: Option<f64>,
    /// Spearman ρ of μ against the zero-shot undiscounted return.
    pub rho_return: Option<f64>,
    /// Mean of μ − the zero-shot discounted value.
    pub mean_error: f64,
    /// Mean of |μ − the zero-shot discounted value|.
    pub mean_abs_error: f64,
}

/// One row of `surrogate_panel.csv`: one surrogate on one panel design at one snapshot.
#[derive(Clone, Debug, PartialEq)]
pub struct SurrogatePanelRow {
    /// The snapshot's design count.
    pub snapshot: usize,
    /// A corner of the design box.
    pub corner: bool,
    /// Distance to the nearest design the snapshot had seen (unit box).
    pub nearest_seen: f64,
    /// π_pop's zero-shot discounted value.
    pub zero_shot: f64,
    /// The surrogate.
    pub source: String,
    /// Its μ.
    pub mu: f64,
}

/// One row of `surrogate_trained.csv`: a panel design trained for the protocol's budget.
#[derive(Clone, Debug, PartialEq)]
pub struct SurrogateTrainedRow {
    /// The snapshot it was trained from.
    pub snapshot: usize,
    /// π_pop's zero-shot discounted value there.
    pub zero_shot: f64,
    /// π_pop's zero-shot undiscounted return there.
    pub zero_shot_return: f64,
    /// The best evaluation return of its training.
    pub best: f64,
    /// Its robust return (NaN without one).
    pub robust: f64,
}

/// The surrogate analysis of a run (`coadapt analyze surrogate`): what its files hold.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SurrogateAnalysis {
    /// `surrogate_summary.csv`.
    pub summary: Vec<SurrogateSummaryRow>,
    /// `surrogate_panel.csv`.
    pub panel: Vec<SurrogatePanelRow>,
    /// `surrogate_trained.csv`, empty when the analysis trained none.
    pub trained: Vec<SurrogateTrainedRow>,
}

/// A run directory as far as it could be read.
#[derive(Clone, Debug)]
pub struct RunData {
    /// The directory.
    pub dir: PathBuf,
    /// Short name in the report: the path below the folder given on the command line.
    pub label: String,
    /// `config.toml`, when it parses.
    pub config: Option<Config>,
    /// `designs.csv`, the rows that are whole.
    pub designs: Vec<DesignRecord>,
    /// `metrics.jsonl`, the lines that parse.
    pub metrics: Vec<MetricRow>,
    /// `best/design.json`.
    pub best: Option<BestDesign>,
    /// `DONE` exists: the run finished.
    pub done: bool,
    /// Everything missing or damaged, in words (empty for a complete run).
    pub problems: Vec<String>,
    /// The start-state-variance analyses found, by design count, the newest checkpoint's last.
    pub ssv: Vec<SsvAnalysis>,
    /// The surrogate analysis, when the run has its `surrogate_summary.csv`.
    pub surrogate: Option<SurrogateAnalysis>,
    /// What its products ran on, one record per start and resume (none for a run from before
    /// `arithmetic.jsonl` existed).
    pub arithmetic: Vec<coadapt::arithmetic::Arithmetic>,
}

impl RunData {
    /// Finished with every file whole.
    pub fn is_complete(&self) -> bool {
        self.done && self.problems.is_empty()
    }

    /// The arithmetic of every start and resume, each kind once in order of first use:
    /// `fp32 (avx512f)`, `bf16 (AVX512-BF16) + fp32 (fma)`; `None` where the run recorded none.
    pub fn arithmetic_kinds(&self) -> Option<Vec<String>> {
        let mut kinds: Vec<String> = Vec::new();
        for a in &self.arithmetic {
            let kind = match a.products.as_str() {
                "fp32" => format!("fp32 ({})", a.fp32_kernel),
                bf16 => format!("{bf16} + fp32 ({})", a.fp32_kernel),
            };
            if !kinds.contains(&kind) {
                kinds.push(kind);
            }
        }
        (!kinds.is_empty()).then_some(kinds)
    }

    /// Method name (`config.name`), "?" without a config.
    pub fn method(&self) -> &str {
        self.config.as_ref().map_or("?", |c| c.name.as_str())
    }

    /// The reward of each design: its best, final, robust or median evaluation return (NaN
    /// when it has none).
    pub fn rewards(&self, pick: RewardPick) -> Vec<f64> {
        self.designs.iter().map(|d| pick.of(d)).collect()
    }

    /// Path of a file in the run.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }
}

/// Which evaluation return stands for a design (the report's default follows the runs'
/// `designs.score`: see [`crate::ReportOptions::reward`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RewardPick {
    /// The best evaluation return over the design's training episodes (the seed's figures).
    Best,
    /// The return after its last training episode.
    Final,
    /// The mean of the deterministic episodes after its training, from the run's fixed reset
    /// seeds (`designs.robust_evals`; NaN in runs without them).
    Robust,
    /// The median of its evaluation returns over its training episodes (`designs.score =
    /// "median"`: steady where one lucky episode is far above the rest).
    Median,
}

impl RewardPick {
    /// The design's reward (NaN when it has none).
    pub fn of(self, design: &DesignRecord) -> f64 {
        let returns = &design.returns;
        match self {
            Self::Best => returns.iter().copied().filter(|r| r.is_finite()).map(f64::from).fold(f64::NAN, f64::max),
            Self::Final => returns.last().map_or(f64::NAN, |&r| f64::from(r)),
            Self::Robust => design.robust_return.map_or(f64::NAN, f64::from),
            Self::Median => f64::from(coadapt::rundir::median_return(returns)),
        }
    }

    /// The word used in captions.
    pub fn word(self) -> &'static str {
        match self {
            Self::Best => "best",
            Self::Final => "final",
            Self::Robust => "robust",
            Self::Median => "median",
        }
    }
}

/// A folder given on the command line that holds no readable run.
#[derive(Clone, Debug, PartialEq)]
pub struct Missing {
    /// The folder.
    pub dir: PathBuf,
    /// Why it is listed.
    pub reason: String,
}

/// Every run found below the given folders, and the folders that hold none.
#[derive(Clone, Debug, Default)]
pub struct Loaded {
    /// The runs, in the order found (inputs in order, sorted below each).
    pub runs: Vec<RunData>,
    /// Inputs and run-like folders without a run.
    pub missing: Vec<Missing>,
}

/// Reads every run below `inputs`: an input is a run directory (it holds `config.toml`) or a
/// folder with run directories up to three levels down (a sweep: `SWEEP/method/env/seed-N`).
pub fn load(inputs: &[PathBuf]) -> Loaded {
    let mut loaded = Loaded::default();
    for input in inputs {
        if !input.is_dir() {
            loaded.missing.push(Missing { dir: input.clone(), reason: "no such directory".into() });
            continue;
        }
        let before = loaded.runs.len();
        discover(input, input, 0, &mut loaded);
        if loaded.runs.len() == before && !loaded.missing.iter().any(|m| m.dir.starts_with(input)) {
            loaded
                .missing
                .push(Missing { dir: input.clone(), reason: format!("no run directory (config.toml) up to {MAX_DEPTH} levels down") });
        }
    }
    make_labels_unique(&mut loaded.runs);
    loaded
}

/// Labels name the runs' figures and files. Runs given one by one are labelled by their folder's
/// name, so `SWEEP/baseline/half-cheetah/seed-0` and `SWEEP/qprime/half-cheetah/seed-0` would
/// both be `seed-0` and overwrite each other's figures: a label that several runs share takes
/// as many of the folder's parents as make it unique (here the sweep's `method/env/seed-N`).
fn make_labels_unique(runs: &mut [RunData]) {
    for parents in 1..=MAX_DEPTH {
        let mut count = std::collections::BTreeMap::<String, usize>::new();
        runs.iter().for_each(|r| *count.entry(r.label.clone()).or_default() += 1);
        let clashing: Vec<usize> = (0..runs.len()).filter(|&i| count[&runs[i].label] > 1).collect();
        if clashing.is_empty() {
            return;
        }
        for i in clashing {
            runs[i].label = last_components(&runs[i].dir, parents + 1);
        }
    }
}

/// The last `n` components of `dir`, joined by `/`.
fn last_components(dir: &Path, n: usize) -> String {
    let parts: Vec<String> = dir.components().map(|c| c.as_os_str().to_string_lossy().into_owned()).collect();
    parts[parts.len().saturating_sub(n)..].join("/")
}

/// How deep below an input runs are looked for: `coadapt sweep` writes `method/env/seed-N`.
const MAX_DEPTH: usize = 3;

fn discover(root: &Path, dir: &Path, depth: usize, loaded: &mut Loaded) {
    if dir.join("config.toml").exists() {
        loaded.runs.push(read_run(dir, &label(root, dir)));
        return;
    }
    if depth > 0 && looks_like_lost_run(dir) {
        loaded.missing.push(Missing { dir: dir.to_path_buf(), reason: "run directory without config.toml".into() });
        return;
    }
    if depth == MAX_DEPTH {
        return;
    }
    let mut children: Vec<PathBuf> = match std::fs::read_dir(dir) {
        Ok(entries) => entries.filter_map(|e| e.ok()).map(|e| e.path()).filter(|p| p.is_dir()).collect(),
        Err(e) => {
            loaded.missing.push(Missing { dir: dir.to_path_buf(), reason: format!("cannot list: {e}") });
            return;
        }
    };
    children.sort();
    for child in children {
        discover(root, &child, depth + 1, loaded);
    }
}

/// An empty folder or one with a run's files but no config: a run that never started or lost
/// its config (a sweep's `seed-N` folder, say).
fn looks_like_lost_run(dir: &Path) -> bool {
    let empty = std::fs::read_dir(dir).map(|mut e| e.next().is_none()).unwrap_or(false);
    empty || RUN_TRACES.iter().any(|name| dir.join(name).exists())
}

/// The run's path below the input folder, or the folder's own name for an input run.
fn label(root: &Path, dir: &Path) -> String {
    let rel = dir.strip_prefix(root).unwrap_or(dir);
    let text = rel.to_string_lossy().to_string();
    if text.is_empty() { dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().to_string()) } else { text }
}

/// Reads one run directory.
pub fn read_run(dir: &Path, label: &str) -> RunData {
    let mut problems = Vec::new();
    let config = read_config(dir, &mut problems);
    let designs = read_text(dir, "designs.csv", &mut problems).map_or_else(Vec::new, |t| parse_designs(&t, &mut problems));
    let metrics = read_text(dir, "metrics.jsonl", &mut problems).map_or_else(Vec::new, |t| parse_metrics(&t, &mut problems));
    let best = read_text(dir, "best/design.json", &mut problems).and_then(|t| match serde_json::from_str(&t) {
        Ok(b) => Some(b),
        Err(e) => {
            problems.push(format!("best/design.json: {e}"));
            None
        }
    });
    if !dir.join("best/policy.safetensors").is_file() {
        problems.push("best/policy.safetensors missing".into());
    }
    let done = dir.join("DONE").exists();
    if !done {
        problems.push("no DONE: the run did not finish".into());
    }
    if let Some(cfg) = &config {
        check_budget(cfg, &designs, done, &mut problems);
    }
    let ssv = read_ssv_analyses(dir, &mut problems);
    let surrogate = read_surrogate(dir, &mut problems);
    let arithmetic = coadapt::arithmetic::read(dir).unwrap_or_else(|e| {
        problems.push(e.to_string());
        Vec::new()
    });
    RunData { dir: dir.to_path_buf(), label: label.to_string(), config, designs, metrics, best, done, problems, ssv, surrogate, arithmetic }
}

fn read_config(dir: &Path, problems: &mut Vec<String>) -> Option<Config> {
    let text = read_text(dir, "config.toml", problems)?;
    match Config::from_toml(&text) {
        Ok(cfg) => Some(cfg),
        Err(e) => {
            problems.push(format!("config.toml: {e}"));
            None
        }
    }
}

/// The file's text; a missing or unreadable file is a problem.
fn read_text(dir: &Path, name: &str, problems: &mut Vec<String>) -> Option<String> {
    match std::fs::read(dir.join(name)) {
        Ok(bytes) => Some(String::from_utf8_lossy(&bytes).into_owned()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            problems.push(format!("{name} missing"));
            None
        }
        Err(e) => {
            problems.push(format!("{name}: {e}"));
            None
        }
    }
}

/// Fewer designs than the budget, or a design with fewer episodes than its budget.
fn check_budget(cfg: &Config, designs: &[DesignRecord], done: bool, problems: &mut Vec<String>) {
    let total = cfg.designs.total;
    if designs.len() < total {
        let how = if done { "though DONE exists" } else { "so far" };
        problems.push(format!("{} of {total} designs in designs.csv {how}", designs.len()));
    }
    for d in designs {
        let want = cfg.designs.for_design(d.index).episodes;
        if d.returns.len() < want {
            problems.push(format!("design {}: {} of {want} episodes", d.index + 1, d.returns.len()));
        }
    }
}

/// Rows of `designs.csv` that are whole; every damaged line is a problem.
pub fn parse_designs(text: &str, problems: &mut Vec<String>) -> Vec<DesignRecord> {
    let mut lines = text.split_inclusive('\n').enumerate();
    let Some((_, header)) = lines.next() else {
        problems.push("designs.csv is empty".into());
        return Vec::new();
    };
    let columns: Vec<&str> = header.trim_end().split(',').collect();
    let Some(layout) = CsvLayout::new(&columns) else {
        problems.push(format!("designs.csv: unexpected header `{}`", header.trim_end()));
        return Vec::new();
    };
    let mut rows = Vec::new();
    for (n, line) in lines {
        let line_no = n + 1;
        if !line.ends_with('\n') {
            problems.push(format!("designs.csv line {line_no}: truncated (no line end)"));
            continue;
        }
        match layout.parse(line.trim_end()) {
            Ok(row) => rows.push(row),
            Err(why) => problems.push(format!("designs.csv line {line_no}: {why}")),
        }
    }
    rows
}

/// Column positions of `designs.csv`.
struct CsvLayout {
    width: usize,
    xi: Vec<usize>,
    at: BTreeMap<&'static str, usize>,
    /// The column that numbers the designs, and the number of the first: `design` from 1, or
    /// `index` from 0 in files written before designs were numbered from 1.
    number: (usize, usize),
    /// `robust_return`, absent in files written before it existed.
    robust: Option<usize>,
}

const DESIGN_COLUMNS: [&str; 10] =
    ["kind", "objective", "mu", "sigma", "mu_after", "sigma_after", "episodes", "best_return", "final_return", "returns"];

impl CsvLayout {
    fn new(columns: &[&str]) -> Option<Self> {
        let at: Option<BTreeMap<&'static str, usize>> =
            DESIGN_COLUMNS.iter().map(|&name| Some((name, columns.iter().position(|c| *c == name)?))).collect();
        let xi = (0..).map_while(|i| columns.iter().position(|c| *c == format!("xi_{i}"))).collect();
        let column = |name: &str| columns.iter().position(|c| *c == name);
        let number = column("design").map(|c| (c, 1)).or_else(|| column("index").map(|c| (c, 0)))?;
        Some(Self { width: columns.len(), xi, at: at?, number, robust: column("robust_return") })
    }

    fn parse(&self, line: &str) -> Result<DesignRecord, String> {
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != self.width {
            return Err(format!("truncated or malformed ({} of {} fields)", fields.len(), self.width));
        }
        let get = |name: &str| fields[self.at[name]];
        let kind = match get("kind") {
            "preset" => DesignKind::Preset,
            "explore" => DesignKind::Explore,
            "exploit" => DesignKind::Exploit,
            other => return Err(format!("unknown kind `{other}`")),
        };
        let (column, first) = self.number;
        let index = fields[column]
            .parse::<usize>()
            .ok()
            .and_then(|n| n.checked_sub(first))
            .ok_or_else(|| format!("design `{}` is not a number from {first}", fields[column]))?;
        let xi = self.xi.iter().map(|&i| number(fields[i], "xi")).collect::<Result<Vec<f32>, String>>()?;
        let returns: Vec<f32> = match get("returns") {
            "" => Vec::new(),
            list => list.split(';').map(|v| number(v, "returns")).collect::<Result<_, _>>()?,
        };
        let episodes: usize = get("episodes").parse().map_err(|_| "episodes is not a number".to_string())?;
        if episodes != returns.len() {
            return Err(format!("truncated: {} returns but episodes = {episodes}", returns.len()));
        }
        let final_return = optional(get("final_return"), "final_return")?;
        if final_return.is_some_and(|f| returns.last().is_none_or(|&r| !same(r, f))) {
            return Err("truncated: the last return differs from final_return".into());
        }
        Ok(DesignRecord {
            index,
            kind,
            objective: get("objective").to_string(),
            xi,
            mu: optional(get("mu"), "mu")?,
            sigma: optional(get("sigma"), "sigma")?,
            mu_after: optional(get("mu_after"), "mu_after")?,
            sigma_after: optional(get("sigma_after"), "sigma_after")?,
            returns,
            robust_return: self.robust.map(|at| optional(fields[at], "robust_return")).transpose()?.flatten(),
        })
    }
}

/// Equal as written by the run (both come from the same f32's `to_string`; NaN equals NaN).
fn same(a: f32, b: f32) -> bool {
    a == b || (a.is_nan() && b.is_nan())
}

fn number(text: &str, what: &str) -> Result<f32, String> {
    text.parse().map_err(|_| format!("{what} value `{text}` is not a number"))
}

fn optional(text: &str, what: &str) -> Result<Option<f32>, String> {
    if text.is_empty() { Ok(None) } else { number(text, what).map(Some) }
}

/// Lines of `metrics.jsonl` that parse; the others are counted as a problem.
pub fn parse_metrics(text: &str, problems: &mut Vec<String>) -> Vec<MetricRow> {
    let mut rows = Vec::new();
    let mut bad = Vec::new();
    for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        match parse_metric_line(line) {
            Some(row) => rows.push(row),
            None => bad.push(n + 1),
        }
    }
    if let Some(first) = bad.first() {
        problems.push(format!("metrics.jsonl: {} unreadable line(s), first at line {first}", bad.len()));
    }
    rows
}

fn parse_metric_line(line: &str) -> Option<MetricRow> {
    let serde_json::Value::Object(map) = serde_json::from_str(line).ok()? else {
        return None;
    };
    let step = map.get("step")?.as_u64()?;
    let values = map
        .into_iter()
        .filter(|(k, _)| k != "step")
        .map(|(k, v)| match v {
            serde_json::Value::Null => Some((k, None)),
            v => Some((k, Some(v.as_f64()?))),
        })
        .collect::<Option<_>>()?;
    Some(MetricRow { step, values })
}

/// Every start-state-variance analysis in the run directory: one per `ssv_seen*.csv` or
/// `ssv_unseen*.csv` name, in order of design count, the newest checkpoint's (no count) last.
fn read_ssv_analyses(dir: &Path, problems: &mut Vec<String>) -> Vec<SsvAnalysis> {
    let names: Vec<String> =
        std::fs::read_dir(dir).map(|d| d.filter_map(|e| e.ok()?.file_name().into_string().ok()).collect()).unwrap_or_default();
    let mut counts: Vec<Option<usize>> = names.iter().filter_map(|n| ssv_design_count(n)).collect();
    counts.sort_by_key(|k| k.unwrap_or(usize::MAX));
    counts.dedup();
    counts
        .into_iter()
        .map(|at_design| {
            let read = |stem: &str| {
                let name = ssv_file_name(stem, at_design);
                std::fs::read_to_string(dir.join(&name)).ok().map(|text| (name, text))
            };
            let (seen, unseen, states) = (read("ssv_seen"), read("ssv_unseen"), read("ssv_states"));
            let mut rows = |file: Option<(String, String)>| {
                file.map_or_else(Vec::new, |(name, text)| {
                    parse_ssv(&text).unwrap_or_else(|why| {
                        problems.push(format!("{name}: {why}"));
                        Vec::new()
                    })
                })
            };
            let (seen, unseen) = (rows(seen), rows(unseen));
            let states = states.map_or_else(Vec::new, |(name, text)| {
                parse_ssv_states(&text).unwrap_or_else(|why| {
                    problems.push(format!("{name}: {why}"));
                    Vec::new()
                })
            });
            SsvAnalysis { at_design, seen, unseen, states }
        })
        .collect()
}

/// `Some(None)` for `ssv_seen.csv` / `ssv_unseen.csv`, `Some(Some(K))` for their
/// `-at-design-K` forms, `None` for any other name.
fn ssv_design_count(name: &str) -> Option<Option<usize>> {
    let stem = name.strip_suffix(".csv")?;
    let rest = stem.strip_prefix("ssv_seen").or_else(|| stem.strip_prefix("ssv_unseen"))?;
    match rest {
        "" => Some(None),
        _ => Some(Some(rest.strip_prefix("-at-design-")?.parse().ok()?)),
    }
}

/// Parses `ssv_states.csv` (`set,design,state,q`): one block of values per design, the
/// states in file order.
pub fn parse_ssv_states(text: &str) -> Result<Vec<StateValues>, String> {
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header = lines.next().ok_or("empty")?;
    if header.trim() != "set,design,state,q" {
        return Err(format!("unexpected header `{header}`"));
    }
    let mut blocks: Vec<StateValues> = Vec::new();
    for (n, line) in lines.enumerate() {
        let bad = || format!("line {}: `{line}` is not set,design,state,q", n + 2);
        let [set, design, _state, q] = line.split(',').map(str::trim).collect::<Vec<_>>()[..] else { return Err(bad()) };
        let seen = match set {
            "seen" => true,
            "unseen" => false,
            _ => return Err(bad()),
        };
        let (design, q): (usize, f64) = (design.parse().map_err(|_| bad())?, q.parse().map_err(|_| bad())?);
        match blocks.last_mut() {
            Some(b) if b.seen == seen && b.design == design => b.q.push(q),
            _ => blocks.push(StateValues { seen, design, q: vec![q] }),
        }
    }
    Ok(blocks)
}

/// Parses a start-state-variance CSV: the std column (`std`, `sigma`, or any name containing
/// `std`) and, if present, the mean (`mu` or `mean`).
pub fn parse_ssv(text: &str) -> Result<Vec<SsvRow>, String> {
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<String> = lines.next().ok_or("empty")?.split(',').map(|c| c.trim().to_ascii_lowercase()).collect();
    let find = |names: &[&str]| header.iter().position(|c| names.contains(&c.as_str()));
    let std_col = find(&["std", "sigma"])
        .or_else(|| header.iter().position(|c| c.contains("std")))
        .ok_or_else(|| format!("no std column in header `{}`", header.join(",")))?;
    let mu_col = find(&["mu", "mean"]);
    lines
        .enumerate()
        .map(|(n, line)| {
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            let value = |col: usize| fields.get(col).and_then(|v| v.parse::<f64>().ok());
            let std = value(std_col).ok_or_else(|| format!("line {}: no std value", n + 2))?;
            Ok(SsvRow { mu: mu_col.and_then(value), std })
        })
        .collect()
}

/// The surrogate analysis's files, when `surrogate_summary.csv` exists (older runs have none);
/// a damaged file is a problem and reads as empty.
fn read_surrogate(dir: &Path, problems: &mut Vec<String>) -> Option<SurrogateAnalysis> {
    if !dir.join(SUMMARY_FILE).is_file() {
        return None;
    }
    Some(SurrogateAnalysis {
        summary: read_rows(dir, SUMMARY_FILE, parse_surrogate_summary, problems),
        panel: read_rows(dir, PANEL_FILE, parse_surrogate_panel, problems),
        trained: read_rows(dir, TRAINED_FILE, parse_surrogate_trained, problems),
    })
}

/// The rows of file `name` by `parse`: none when it is absent, none and a problem when it does
/// not parse.
fn read_rows<T>(dir: &Path, name: &str, parse: fn(&str) -> Result<Vec<T>, String>, problems: &mut Vec<String>) -> Vec<T> {
    let Ok(text) = std::fs::read_to_string(dir.join(name)) else { return Vec::new() };
    parse(&text).unwrap_or_else(|why| {
        problems.push(format!("{name}: {why}"));
        Vec::new()
    })
}

/// The fields of `columns` (found by name in the header) of every line of a CSV `text`, in
/// that order; a line with another number of fields than the header is an error.
fn csv_columns<'a>(text: &'a str, columns: &[&str]) -> Result<Vec<Vec<&'a str>>, String> {
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<&str> = lines.next().ok_or("empty")?.split(',').collect();
    let at = columns.iter().map(|c| header.iter().position(|h| h == c).ok_or_else(|| format!("no column `{c}`")));
    let at: Vec<usize> = at.collect::<Result<_, _>>()?;
    lines
        .enumerate()
        .map(|(n, line)| {
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != header.len() {
                return Err(format!("line {}: {} of {} fields", n + 2, fields.len(), header.len()));
            }
            Ok(at.iter().map(|&i| fields[i]).collect())
        })
        .collect()
}

/// A field's value, or an error naming the column.
fn field<T: std::str::FromStr>(text: &str, what: &str) -> Result<T, String> {
    text.parse().map_err(|_| format!("{what} value `{text}` is not a number"))
}

/// An optional field's value (empty: none).
fn optional_field(text: &str, what: &str) -> Result<Option<f64>, String> {
    if text.is_empty() { Ok(None) } else { field(text, what).map(Some) }
}

/// Parses `surrogate_summary.csv`.
pub fn parse_surrogate_summary(text: &str) -> Result<Vec<SurrogateSummaryRow>, String> {
    let columns = ["snapshot", "global_episode", "source", "group", "n", "rho_discounted", "rho_return", "mean_error", "mean_abs_error"];
    csv_columns(text, &columns)?
        .into_iter()
        .map(|f| {
            Ok(SurrogateSummaryRow {
                snapshot: field(f[0], columns[0])?,
                global_episode: field(f[1], columns[1])?,
                source: f[2].to_string(),
                group: f[3].to_string(),
                n: field(f[4], columns[4])?,
                rho_discounted: optional_field(f[5], columns[5])?,
                rho_return: optional_field(f[6], columns[6])?,
                mean_error: field(f[7], columns[7])?,
                mean_abs_error: field(f[8], columns[8])?,
            })
        })
        .collect()
}

/// Parses `surrogate_panel.csv`.
pub fn parse_surrogate_panel(text: &str) -> Result<Vec<SurrogatePanelRow>, String> {
    let columns = ["snapshot", "corner", "nearest_seen", "zero_shot_discounted", "source", "mu"];
    csv_columns(text, &columns)?
        .into_iter()
        .map(|f| {
            Ok(SurrogatePanelRow {
                snapshot: field(f[0], columns[0])?,
                corner: field(f[1], columns[1])?,
                nearest_seen: field(f[2], columns[2])?,
                zero_shot: field(f[3], columns[3])?,
                source: f[4].to_string(),
                mu: field(f[5], columns[5])?,
            })
        })
        .collect()
}

/// Parses `surrogate_trained.csv`.
pub fn parse_surrogate_trained(text: &str) -> Result<Vec<SurrogateTrainedRow>, String> {
    let columns = ["snapshot", "zero_shot_discounted", "zero_shot_return", "best_return", "robust_return"];
    csv_columns(text, &columns)?
        .into_iter()
        .map(|f| {
            Ok(SurrogateTrainedRow {
                snapshot: field(f[0], columns[0])?,
                zero_shot: field(f[1], columns[1])?,
                zero_shot_return: field(f[2], columns[2])?,
                best: field(f[3], columns[3])?,
                robust: optional_field(f[4], columns[4])?.unwrap_or(f64::NAN),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const CSV: &str = "design,kind,objective,xi_0,xi_1,mu,sigma,mu_after,sigma_after,episodes,best_return,final_return,returns\n\
                       1,preset,preset,1,1.5,,,0.5,,3,3,2,1;3;2\n\
                       2,exploit,mean,1.2,0.9,4.5,0,4,0,2,5,5,1;5\n";

    /// Bug: `designs.csv` numbered designs from 0 (`index`) while the CLI and the report
    /// numbered them from 1. It now writes `design` from 1; a file of an older run still reads
    /// as the same designs.
    #[test]
    fn a_designs_csv_numbered_from_0_reads_as_the_same_designs() {
        let legacy = CSV.replacen("design,", "index,", 1).replace("\n1,preset", "\n0,preset").replace("\n2,exploit", "\n1,exploit");
        let (mut problems, mut legacy_problems) = (Vec::new(), Vec::new());
        let rows = parse_designs(CSV, &mut problems);
        assert_eq!(parse_designs(&legacy, &mut legacy_problems), rows);
        assert!(problems.is_empty() && legacy_problems.is_empty(), "{problems:?} {legacy_problems:?}");
        assert_eq!(rows.iter().map(|r| r.index).collect::<Vec<_>>(), [0, 1]);
        let zero = CSV.replace("\n1,preset", "\n0,preset");
        assert!(parse_designs(&zero, &mut problems).len() == 1 && problems[0].contains("not a number from 1"), "{problems:?}");
    }

    /// Bug: runs given one by one were labelled by their folder's name alone, so the three
    /// methods' `seed-0` of a sweep shared one label and overwrote each other's figures (maps,
    /// gallery, start-state variance). A shared label now takes parents until it is unique.
    #[test]
    fn runs_given_one_by_one_get_labels_as_unique_as_their_paths() {
        let tmp = tempfile::tempdir().unwrap();
        let dirs: Vec<PathBuf> = ["baseline", "qprime"].iter().map(|m| tmp.path().join(m).join("half-cheetah/seed-0")).collect();
        let single = tmp.path().join("other/seed-1");
        for dir in dirs.iter().chain([&single]) {
            std::fs::create_dir_all(dir).unwrap();
            std::fs::write(dir.join("config.toml"), "").unwrap();
        }
        let loaded = load(&[dirs[0].clone(), dirs[1].clone(), single]);
        let labels: Vec<&str> = loaded.runs.iter().map(|r| r.label.as_str()).collect();
        assert_eq!(labels, ["baseline/half-cheetah/seed-0", "qprime/half-cheetah/seed-0", "seed-1"]);
    }

    #[test]
    fn a_whole_designs_csv_reads_back_every_field() {
        let mut problems = Vec::new();
        let rows = parse_designs(CSV, &mut problems);
        assert!(problems.is_empty(), "{problems:?}");
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].xi, [1.0, 1.5]);
        assert_eq!(rows[0].mu_after, Some(0.5));
        assert_eq!(rows[0].mu, None);
        assert_eq!(rows[1].kind, DesignKind::Exploit);
        assert_eq!(rows[1].returns, [1.0, 5.0]);
        assert_eq!(rows[1].sigma_after, Some(0.0));
    }

    #[test]
    fn a_cut_line_is_a_problem_not_a_row() {
        for cut in [CSV.len() - 1, CSV.len() - 3, CSV.len() - 12] {
            let mut problems = Vec::new();
            let rows = parse_designs(&CSV[..cut], &mut problems);
            assert_eq!(rows.len(), 1, "cut at {cut}: {rows:?}");
            assert!(problems.iter().any(|p| p.contains("line 3") && p.contains("truncated")), "cut at {cut}: {problems:?}");
        }
    }

    #[test]
    fn a_cut_returns_list_is_caught_by_the_episode_count() {
        let mut problems = Vec::new();
        let text = "design,kind,objective,xi_0,mu,sigma,mu_after,sigma_after,episodes,best_return,final_return,returns\n\
                    1,preset,preset,1,,,,,3,3,2,1;3\n";
        assert!(parse_designs(text, &mut problems).is_empty());
        assert!(problems[0].contains("episodes = 3"), "{problems:?}");
    }

    #[test]
    fn null_metrics_are_kept_as_divergences() {
        let mut problems = Vec::new();
        let text = "{\"step\":1,\"losses/q1\":2.5,\"charts/eval_return\":1.0}\n{\"step\":2,\"losses/q1\":null}\n{\"step\":3,\"los";
        let rows = parse_metrics(text, &mut problems);
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].values["losses/q1"], None);
        assert_eq!(rows[0].values["losses/q1"], Some(2.5));
        assert_eq!(problems.len(), 1, "{problems:?}");
    }

    #[test]
    fn ssv_csv_accepts_the_usual_column_names() {
        let rows = parse_ssv("design_index,mu,std\n0,1.5,0.25\n1,2,0.5\n").unwrap();
        assert_eq!(rows, [SsvRow { mu: Some(1.5), std: 0.25 }, SsvRow { mu: Some(2.0), std: 0.5 }]);
        let rows = parse_ssv("design,q_std\n0,0.1\n").unwrap();
        assert_eq!(rows[0].std, 0.1);
        assert!(parse_ssv("a,b\n1,2\n").is_err());
    }

    #[test]
    fn ssv_states_csv_reads_into_one_block_per_design() {
        let text = "set,design,state,q\nseen,0,0,1.5\nseen,0,1,2\nseen,1,0,-1\nunseen,0,0,4\n";
        let blocks = parse_ssv_states(text).unwrap();
        assert_eq!(
            blocks,
            [
                StateValues { seen: true, design: 0, q: vec![1.5, 2.0] },
                StateValues { seen: true, design: 1, q: vec![-1.0] },
                StateValues { seen: false, design: 0, q: vec![4.0] },
            ]
        );
        assert!(parse_ssv_states("set,design,state,q\nother,0,0,1\n").unwrap_err().contains("line 2"));
        assert!(parse_ssv_states("design,q\n").is_err());
    }

    /// The surrogate files read by column name; an undefined ρ (an empty cell) reads as none,
    /// a missing column or a cut line is an error naming it.
    #[test]
    fn surrogate_files_read_by_column_name() {
        let text = "snapshot,global_episode,source,group,n,rho_discounted,rho_return,mean_error,mean_abs_error,rho_error_distance\n\
                    3,7,q-prime,corner,8,,0.25,-0.5,0.5,\n";
        let rows = parse_surrogate_summary(text).unwrap();
        assert_eq!(
            rows,
            [SurrogateSummaryRow {
                snapshot: 3,
                global_episode: 7,
                source: "q-prime".into(),
                group: "corner".into(),
                n: 8,
                rho_discounted: None,
                rho_return: Some(0.25),
                mean_error: -0.5,
                mean_abs_error: 0.5,
            }]
        );
        assert!(parse_surrogate_summary("snapshot,global_episode,source\n1,20,x\n").unwrap_err().contains("no column `group`"));
        assert!(parse_surrogate_summary(&text[..text.len() - 5]).unwrap_err().contains("line 2"));
        let trained = "snapshot,panel,corner,zero_shot_discounted,zero_shot_return,best_return,robust_return\n15,7,false,0.5,1.5,2,\n";
        let row = &parse_surrogate_trained(trained).unwrap()[0];
        assert!((row.snapshot, row.zero_shot, row.zero_shot_return, row.best) == (15, 0.5, 1.5, 2.0) && row.robust.is_nan(), "{row:?}");
    }

    #[test]
    fn analyses_at_a_design_count_are_told_apart_from_the_newest() {
        assert_eq!(ssv_design_count("ssv_seen.csv"), Some(None));
        assert_eq!(ssv_design_count("ssv_unseen-at-design-10.csv"), Some(Some(10)));
        for other in ["ssv_states.csv", "ssv_seen-at-design-x.csv", "ssv_seen.csv.tmp", "designs.csv"] {
            assert_eq!(ssv_design_count(other), None, "{other}");
        }
    }
}
