//! coadapt-report: reads run and sweep directories and writes every figure of the seed thesis as
//! SVG and PNG, plus one self-contained `index.html` and a `summary.md` for documents.
//!
//! ```no_run
//! let opts = coadapt_report::ReportOptions::default();
//! let report = coadapt_report::generate(&["runs/sweep".into()], "report".as_ref(), &opts)?;
//! println!("{}", report.index.display());
//! # Ok::<(), coadapt_report::ReportError>(())
//! ```
//!
//! - [`load`]: run directories → typed data; whatever is missing or damaged is kept as a
//!   problem of the run and shown, never dropped and never a panic;
//! - [`stats`]: mean ± std, deterministic bootstrap intervals, best-so-far curves;
//! - [`pca`]: the plane of the visited designs for the μ/σ maps;
//! - [`chart`] and [`png`]: a small SVG chart and its rasterisation with an embedded font;
//! - [`figures`]: one module per figure; [`html`]: the page and the Markdown summary.
//!
//! Every figure reads only the run directories (the μ/σ maps and the animation load the
//! networks the runs saved).
#![warn(missing_docs)]

pub mod chart;
pub mod figures;
pub mod group;
pub mod html;
pub mod load;
pub mod page;
pub mod pca;
pub mod png;
pub mod stats;

pub use load::{RewardPick, RunData};

use coadapt::config::Score;
use coadapt::fsio::write_atomic;
use figures::Ctx;
use page::{Item, Section, Table, Writer};
use std::path::{Path, PathBuf};

/// Start states of the μ/σ maps by default: the seed's number (Fig. 4.11/4.12).
pub const MAP_STATES: usize = 256;

/// What the user can choose.
#[derive(Clone, Debug, PartialEq)]
pub struct ReportOptions {
    /// Reward threshold of the "designs to reach" column; `None`: 80 % of the median final
    /// best-so-far of all runs of the body.
    pub threshold: Option<f64>,
    /// Which evaluation return stands for a design; `None`: the runs' `designs.score` (the
    /// median where every run with a config ranks by it, else the best).
    pub reward: Option<RewardPick>,
    /// Also write the summary to this file (e.g. `docs/results/cpu-compare.md`), its figure
    /// links relative to the file's folder, which must hold `out`.
    pub markdown: Option<PathBuf>,
    /// Start states each point of the μ/σ maps averages over ([`MAP_STATES`] by default).
    pub map_states: usize,
    /// The method the paired table compares every other with; `None`: the one named
    /// `baseline` (no paired table without it).
    pub baseline: Option<String>,
}

impl Default for ReportOptions {
    fn default() -> Self {
        Self { threshold: None, reward: None, markdown: None, map_states: MAP_STATES, baseline: None }
    }
}

/// Why the report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file of the report could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A chart could not be rasterised (a bug in the chart).
    #[error("figure {figure}: {source}")]
    Png {
        /// The figure's file stem.
        figure: String,
        /// What went wrong.
        source: png::PngError,
    },
    /// The env's renderer failed.
    #[error("drawing: {0}")]
    Render(String),
    /// An option cannot be met as given (checked before anything is written).
    #[error("{0}")]
    Invalid(String),
}

impl ReportError {
    fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io { path: path.to_path_buf(), source }
    }

    /// Whether the error is in what was asked (a usage error) rather than in writing it.
    pub fn is_usage(&self) -> bool {
        matches!(self, Self::Invalid(_))
    }
}

/// What was written.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// `index.html`.
    pub index: PathBuf,
    /// `summary.md`.
    pub summary: PathBuf,
    /// Runs found.
    pub runs: usize,
    /// Of those, runs that are partial (unfinished or damaged).
    pub partial: usize,
    /// Folders listed as holding no run.
    pub missing: usize,
    /// Figures written.
    pub figures: usize,
}

/// The report of one finished run in `RUN/report/`, with the default options: what `coadapt
/// run` and `coadapt.run` write at the end of a run.
pub fn generate_for_run(run_dir: &Path) -> Result<Report, ReportError> {
    generate(&[run_dir.to_path_buf()], &run_dir.join("report"), &ReportOptions::default())
}

/// Reads every run below `inputs` (run directories, or folders with run directories up to two
/// levels down) and writes the report into `out`.
pub fn generate(inputs: &[PathBuf], out: &Path, opts: &ReportOptions) -> Result<Report, ReportError> {
    let links = opts.markdown.as_deref().map(|md| markdown_links(md, out)).transpose()?;
    let loaded = load::load(inputs);
    let methods = group::methods(&loaded.runs);
    check_baseline(opts, &methods)?;
    let writer = Writer::new(out)?;
    let reward = opts.reward.unwrap_or_else(|| scored_by(&loaded.runs));
    let ctx = Ctx { runs: &loaded.runs, methods, opts, reward, out: &writer };
    let sections = sections(&ctx, &loaded.missing)?;
    let (title, intro) = ("coadapt report", intro(&ctx, inputs));
    let index = out.join("index.html");
    let summary = out.join("summary.md");
    writer.file("index.html", html::page(title, &intro, &sections).as_bytes())?;
    writer.file("summary.md", html::markdown(title, &intro, &sections, "").as_bytes())?;
    if let (Some(md), Some(prefix)) = (&opts.markdown, links) {
        write_atomic(md, html::markdown(title, &intro, &sections, &prefix).as_bytes()).map_err(|e| ReportError::io(md, e))?;
    }
    Ok(Report {
        index,
        summary,
        runs: loaded.runs.len(),
        partial: loaded.runs.iter().filter(|r| !r.is_complete()).count(),
        missing: loaded.missing.len(),
        figures: sections.iter().map(|s| s.figures().count()).sum(),
    })
}

/// The measure the runs rank designs by, where the user names none: the median where every
/// run with a config says `designs.score = "median"`, else the best (the reference).
fn scored_by(runs: &[RunData]) -> RewardPick {
    let mut scores = runs.iter().filter_map(|r| r.config.as_ref().map(|c| c.designs.score)).peekable();
    let median = scores.peek().is_some() && scores.all(|s| s == Score::Median);
    if median { RewardPick::Median } else { RewardPick::Best }
}

/// The prefix of the Markdown file's links into `out` (`out` relative to the file's folder).
fn markdown_links(md: &Path, out: &Path) -> Result<String, ReportError> {
    let folder = md.parent().unwrap_or(Path::new(""));
    match out.strip_prefix(folder) {
        Ok(prefix) => Ok(format!("{}/", prefix.display())),
        Err(_) => Err(ReportError::Invalid(format!(
            "--out {} is not inside the folder of the markdown file {} (its links point into --out)",
            out.display(),
            md.display()
        ))),
    }
}

/// A baseline named in the options must be a method of the runs: else its paired table would
/// silently be missing.
fn check_baseline(opts: &ReportOptions, methods: &[group::Method<'_>]) -> Result<(), ReportError> {
    match &opts.baseline {
        Some(name) if !methods.iter().any(|m| &m.name == name) => {
            let mut names: Vec<&str> = methods.iter().map(|m| m.name.as_str()).collect();
            names.sort_unstable();
            names.dedup();
            let found = if names.is_empty() { "no runs found".to_string() } else { format!("methods: {}", names.join(", ")) };
            Err(ReportError::Invalid(format!("--baseline {name}: no run of that method ({found})")))
        }
        _ => Ok(()),
    }
}

fn intro(ctx: &Ctx<'_>, inputs: &[PathBuf]) -> String {
    let partial = ctx.runs.iter().filter(|r| !r.is_complete()).count();
    let mut text = format!(
        "{} run(s) of {} method(s) read from {}; {partial} of them partial (see section 0). Rewards are each design's {} \
         evaluation return. Every figure is read from the run directories alone.",
        ctx.runs.len(),
        ctx.methods.len(),
        inputs.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "),
        ctx.reward.word()
    );
    if let Some(warning) = mixed_arithmetic(ctx) {
        text.push(' ');
        text.push_str(&warning);
    }
    text
}

/// A warning where the runs compared did not all multiply on the same kernels (section 0 says
/// which ran where): their results are not bit-comparable, and paired differences then mix a
/// method's effect with the arithmetic's. `None` where every run that recorded its arithmetic
/// used the same.
fn mixed_arithmetic(ctx: &Ctx<'_>) -> Option<String> {
    let mut kinds: Vec<String> = ctx.runs.iter().filter_map(|r| r.arithmetic_kinds()).map(|k| k.join(" then ")).collect();
    kinds.sort();
    kinds.dedup();
    (kinds.len() > 1).then(|| {
        format!(
            "WARNING: these runs used different arithmetic ({}); their results are not bit-comparable, and a paired \
             comparison mixes the methods with the kernels (section 0 lists each run's).",
            kinds.join("; ")
        )
    })
}

fn sections(ctx: &Ctx<'_>, missing: &[load::Missing]) -> Result<Vec<Section>, ReportError> {
    let no_runs = || "no run with a readable config.toml".to_string();
    let (dropout, other_sweeps) = figures::sweeps::figures(ctx)?;
    Ok(vec![
        Section::new("0. Runs", runs_items(ctx, missing), || "no run found".into()),
        Section::new("1. Reward per design evaluation", figures::rewards::figures(ctx)?, no_runs),
        Section::new("2. Summary per method", [figures::paired::tables(ctx), figures::rewards::summary_tables(ctx)].concat(), no_runs),
        Section::new("3a. Dropout-rate sweep on the presets (Fig. 4.5)", dropout, || {
            "no dropout-rate sweep: no runs that differ only in a dropout rate (a config field `…p` or `…dropout…`)".into()
        }),
        Section::new("3b. Sweeps against the baseline: passes U, target updates, … (Fig. 4.7)", other_sweeps, || {
            "no sweep: no runs whose configs differ in exactly one field (seed, name and checkpointing aside)".into()
        }),
        Section::new("4. Q and policy losses per design (Fig. 4.6)", figures::losses::figures(ctx)?, no_runs),
        Section::new("5. μ(ξ) and σ(ξ) maps (Fig. 4.11/4.12)", figures::landscape::figures(ctx)?, no_runs),
        Section::new("6. Change of σ after training (Fig. 4.13)", figures::sigma::figures(ctx)?, no_runs),
        Section::new(
            "7. Visited designs and the best design in motion (Fig. 4.14)",
            [figures::choices::tables(ctx), figures::gallery::items(ctx)?].concat(),
            no_runs,
        ),
        Section::new("8. Start-state variance, seen vs unseen designs (Fig. 4.3, 4.4, 6.1)", figures::ssv::figures(ctx)?, || {
            "no run has ssv_seen.csv / ssv_unseen.csv (written by the start-state-variance analysis)".into()
        }),
        Section::new("9. Surrogate quality: predicted against realised design value (issue 28)", figures::surrogate::items(ctx)?, || {
            "no chosen design with μ and a robust return, and no surrogate_summary.csv: run `coadapt analyze surrogate RUN`".into()
        }),
    ])
}

/// Section 0: every run with its state, and every folder that holds none.
fn runs_items(ctx: &Ctx<'_>, missing: &[load::Missing]) -> Vec<Item> {
    let mut rows: Vec<Vec<String>> = ctx
        .runs
        .iter()
        .map(|r| {
            let cfg = r.config.as_ref();
            vec![
                r.label.clone(),
                r.method().to_string(),
                cfg.map_or("?".into(), |c| c.env.to_string()),
                cfg.map_or("?".into(), |c| c.seed.to_string()),
                if r.is_complete() { "complete" } else { "partial" }.to_string(),
                format!("{}/{}", r.designs.len(), cfg.map_or("?".into(), |c| c.designs.total.to_string())),
                r.arithmetic_kinds().map_or("not recorded".into(), |k| k.join(" then ")),
                if r.problems.is_empty() { "–".into() } else { r.problems.join("; ") },
                r.dir.display().to_string(),
            ]
        })
        .collect();
    rows.extend(missing.iter().map(|m| {
        let mut row = vec![
            m.dir.file_name().map_or_else(|| m.dir.display().to_string(), |n| n.to_string_lossy().into()),
            "?".into(),
            "?".into(),
            "?".into(),
        ];
        row.extend(["partial".into(), "0/?".into(), "?".into(), format!("missing: {}", m.reason), m.dir.display().to_string()]);
        row
    }));
    if rows.is_empty() {
        return Vec::new();
    }
    vec![Item::Table(Table {
        title: "Runs read".into(),
        caption: "Every run directory found (a folder with config.toml, up to three levels below each folder given) and every \
                  folder that should hold a run but does not. Partial: the run did not finish (no DONE) or a file is missing \
                  or damaged; the figures use what it has, and its problems are listed here. Arithmetic: what the \
                  networks' products ran on (arithmetic.jsonl: bf16 kernel and fp32 kernel, each kind its starts and \
                  resumes used); results are bit-exact only between runs on the same kernels."
            .into(),
        header: ["run", "method", "env", "seed", "status", "designs", "arithmetic", "problems", "directory"].map(String::from).to_vec(),
        rows,
    })]
}
