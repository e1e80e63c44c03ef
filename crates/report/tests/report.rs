//! The report of a real `smoke` sweep made during the test: two finished seeds, one run cut off
//! (no DONE, designs.csv truncated mid-line) and one run folder that never started. Every
//! figure must be written and readable, the damaged runs must be listed as such, and the page
//! must load every image in headless Chromium.

use coadapt::analysis::surrogate::{SurrogateParams, surrogate};
use coadapt::analysis::{SsvParams, start_state_variance};
use coadapt::{Config, session};
use coadapt_report::page::num;
use coadapt_report::{ReportOptions, generate};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The fixture: a sweep folder with its runs and the report written from it.
struct Fixture {
    sweep: PathBuf,
    out: PathBuf,
    report: coadapt_report::Report,
}

fn smoke_run(seed: u64, dir: &Path) {
    let mut cfg = Config::load("smoke").unwrap();
    cfg.seed = seed;
    let s = session::start(cfg, dir).unwrap();
    let (cfg, mut run_dir) = (s.cfg, s.dir);
    coadapt::run(&cfg, &mut run_dir, s.state, &mut ()).unwrap();
}

/// Cuts the run off: no DONE, and designs.csv ends in the middle of its last row.
fn make_partial(dir: &Path) {
    std::fs::remove_file(dir.join("DONE")).unwrap();
    let csv = std::fs::read(dir.join("designs.csv")).unwrap();
    let last_row = csv[..csv.len() - 1].iter().rposition(|&b| b == b'\n').unwrap() + 1;
    std::fs::write(dir.join("designs.csv"), &csv[..last_row + (csv.len() - last_row) / 2]).unwrap();
}

/// Built once per test process, under cargo's per-target temp folder (recreated each run), in
/// the layout `coadapt sweep` writes (`SWEEP/method/env/seed-N`).
fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("report-fixture");
        let _ = std::fs::remove_dir_all(&root);
        let sweep = root.join("sweep");
        for seed in 0..3 {
            smoke_run(seed, &sweep.join(format!("baseline/half-cheetah/seed-{seed}")));
        }
        make_partial(&sweep.join("baseline/half-cheetah/seed-2"));
        std::fs::create_dir_all(sweep.join("baseline/half-cheetah/seed-3")).unwrap();
        // The start-state-variance analysis, as `coadapt analyze start-state-variance` runs it,
        // on the newest checkpoint and after the first design.
        let ssv = SsvParams { states: 40, actions: 5, unseen: Some(12), seed: 0, at_design: None };
        start_state_variance(&sweep.join("baseline/half-cheetah/seed-0"), &ssv).unwrap();
        start_state_variance(&sweep.join("baseline/half-cheetah/seed-0"), &SsvParams { at_design: Some(1), ..ssv }).unwrap();
        // The surrogate analysis, as `coadapt analyze surrogate --rollouts 2 --train 3` runs it.
        let params = SurrogateParams { rollouts: 2, every: 1, train: 3 };
        surrogate(&sweep.join("baseline/half-cheetah/seed-0"), &params, &|| false).unwrap();
        // The report reads the checkpoints' networks and start states, never their buffers.
        for seed in 0..3 {
            let root = sweep.join(format!("baseline/half-cheetah/seed-{seed}/checkpoints"));
            for ckpt in std::fs::read_dir(root).unwrap() {
                std::fs::remove_file(ckpt.unwrap().path().join("buffers.bin")).unwrap();
            }
        }
        let out = root.join("report");
        let report = generate(std::slice::from_ref(&sweep), &out, &ReportOptions::default()).unwrap();
        Fixture { sweep, out, report }
    })
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Every `src="…"` of the page.
fn image_sources(html: &str) -> Vec<String> {
    html.split("<img src=\"").skip(1).map(|rest| rest[..rest.find('"').unwrap()].to_string()).collect()
}

#[test]
fn every_figure_is_written_and_readable() {
    let f = fixture();
    let html = read(&f.report.index);
    let sources = image_sources(&html);
    for name in [
        "reward-per-design-half-cheetah.svg",
        "best-so-far-half-cheetah.svg",
        "losses-baseline.svg",
        "maps-baseline_half-cheetah_seed-0.svg",
        "maps-baseline_half-cheetah_seed-1.svg",
        "sigma-change-baseline.svg",
        "best-baseline.gif",
        "ssv-baseline_half-cheetah_seed-0.svg",
        "ssv-mean-baseline_half-cheetah_seed-0.svg",
        "ssv-states-baseline_half-cheetah_seed-0.svg",
        "ssv-baseline_half-cheetah_seed-0-at-design-1.svg",
        "ssv-mean-baseline_half-cheetah_seed-0-at-design-1.svg",
        "ssv-states-baseline_half-cheetah_seed-0-at-design-1.svg",
        "gallery/baseline_half-cheetah_seed-0/design-003.svg",
        "surrogate-calibration-baseline.svg",
        "surrogate-rho-baseline_half-cheetah_seed-0.svg",
        "surrogate-error-baseline_half-cheetah_seed-0.svg",
    ] {
        assert!(sources.iter().any(|s| s == name), "{name} not shown; shown: {sources:?}");
    }
    for src in &sources {
        let bytes = std::fs::read(f.out.join(src)).unwrap_or_else(|e| panic!("{src}: {e}"));
        if src.ends_with(".svg") {
            // resvg parses and draws every SVG the page shows.
            coadapt_report::png::svg_to_png(&String::from_utf8(bytes).unwrap()).unwrap_or_else(|e| panic!("{src}: {e}"));
        } else {
            assert!(bytes.starts_with(b"GIF89a"), "{src} is not a GIF");
        }
    }
    let png = std::fs::read(f.out.join("reward-per-design-half-cheetah.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"));
    assert_eq!(f.report.runs, 3);
    assert_eq!(f.report.missing, 1);
    assert!(f.report.figures >= 14, "{} figures", f.report.figures);
}

#[test]
fn partial_and_missing_runs_are_listed_as_such() {
    let f = fixture();
    let html = read(&f.report.index);
    let row = |label: &str| {
        let start = html.find(&format!("<td>{label}</td>")).unwrap_or_else(|| panic!("{label} not listed"));
        html[start..start + html[start..].find("</tr>").unwrap()].to_string()
    };
    assert!(row("baseline/half-cheetah/seed-0").contains("class=\"complete\""), "{}", row("baseline/half-cheetah/seed-0"));
    let partial = row("baseline/half-cheetah/seed-2");
    assert!(partial.contains("class=\"partial\""), "{partial}");
    assert!(partial.contains("no DONE"), "{partial}");
    assert!(partial.contains("designs.csv line 4: truncated"), "{partial}");
    assert!(partial.contains("2 of 3 designs"), "{partial}");
    let missing = row("seed-3");
    assert!(missing.contains("class=\"partial\"") && missing.contains("without config.toml"), "{missing}");
    assert_eq!(f.report.partial, 1);
    // Its two whole designs still count where they can: the caption names it among the runs.
    assert!(html.contains("baseline: baseline/half-cheetah/seed-0, baseline/half-cheetah/seed-1, baseline/half-cheetah/seed-2"));
}

/// The summary's "best so far @last" is the mean, over the finished seeds, of the best design
/// reward in each designs.csv: recomputed here from the files.
#[test]
fn the_summary_table_holds_the_runs_numbers() {
    let f = fixture();
    let best_of = |seed: u64| -> f64 {
        let csv = read(&f.sweep.join(format!("baseline/half-cheetah/seed-{seed}/designs.csv")));
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        let col = header.iter().position(|c| *c == "best_return").unwrap();
        csv.lines().skip(1).map(|l| l.split(',').nth(col).unwrap().parse::<f64>().unwrap()).fold(f64::MIN, f64::max)
    };
    let mean = (best_of(0) + best_of(1)) / 2.0;
    let summary = read(&f.report.summary);
    let table = summary.split("Summary — ").nth(1).unwrap_or_else(|| panic!("no summary table: {summary}"));
    let row = table.lines().find(|l| l.starts_with("| baseline |")).unwrap_or_else(|| panic!("{summary}"));
    let cells: Vec<&str> = row.split(" | ").collect();
    assert_eq!(cells[1], "2/3", "complete runs: {row}");
    let last = cells[4];
    assert!(last.starts_with(&format!("{} [", coadapt_report::page::num(mean))), "@last {last} vs mean {mean}: {row}");
    assert!(last.contains("(n = 2)") && last.contains("(design 3)"), "{last}");
    assert!(cells[2].starts_with("– (budget 3)"), "a 3-design budget has no design 10: {row}");
}

/// A copy of a run as another method whose every evaluation return is `shift` higher.
fn shifted_copy(from: &Path, to: &Path, method: &str, shift: f64) {
    std::fs::create_dir_all(to).unwrap();
    for name in ["config.toml", "DONE", "metrics.jsonl", "arithmetic.jsonl"] {
        std::fs::copy(from.join(name), to.join(name)).unwrap();
    }
    let config = read(&from.join("config.toml")).replace("name = \"baseline\"", &format!("name = \"{method}\""));
    std::fs::write(to.join("config.toml"), config).unwrap();
    let csv = read(&from.join("designs.csv"));
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let shifted_cols = ["best_return", "final_return", "returns"].map(|c| header.iter().position(|h| *h == c).unwrap());
    let shift_list = |cell: &str| cell.split(';').map(|v| (v.parse::<f64>().unwrap() + shift).to_string()).collect::<Vec<_>>().join(";");
    let rows = csv.lines().skip(1).map(|line| {
        let cells: Vec<String> =
            line.split(',').enumerate().map(|(i, c)| if shifted_cols.contains(&i) { shift_list(c) } else { c.to_string() }).collect();
        cells.join(",")
    });
    let text: Vec<String> = std::iter::once(csv.lines().next().unwrap().to_string()).chain(rows).collect();
    std::fs::write(to.join("designs.csv"), text.join("\n") + "\n").unwrap();
}

/// A sweep in a fresh folder `name` of the fixture's two finished seeds as `baseline` and as
/// `method`, whose every return is `shift` higher; returns the folder and the sweep in it.
fn two_methods(name: &str, method: &str, shift: f64) -> (PathBuf, PathBuf) {
    let f = fixture();
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&root);
    let sweep = root.join("sweep");
    for seed in 0..2 {
        let run = format!("half-cheetah/seed-{seed}");
        let base = f.sweep.join("baseline").join(&run);
        shifted_copy(&base, &sweep.join("baseline").join(&run), "baseline", 0.0);
        shifted_copy(&base, &sweep.join(method).join(&run), method, shift);
    }
    (root, sweep)
}

/// Where every run ranks designs by the median (`designs.score = "median"`) and the user names
/// no `--reward`, the report's rewards are each design's median evaluation return: the summary's
/// "best so far @last" is the mean over seeds of the best design median, recomputed here from
/// designs.csv's `returns`; `--reward best` still gives the best.
#[test]
fn the_report_ranks_by_the_runs_score_unless_told_otherwise() {
    let (root, sweep) = two_methods("report-median", "shifted", 0.0);
    for entry in walk_configs(&sweep) {
        let config = read(&entry);
        assert!(config.contains("score = \"best\"\n"), "the resolved config names its score: {config}");
        std::fs::write(&entry, config.replace("score = \"best\"\n", "score = \"median\"\n")).unwrap();
    }
    let median_of = |seed: u64| -> f64 {
        let csv = read(&sweep.join(format!("baseline/half-cheetah/seed-{seed}/designs.csv")));
        let returns: Vec<Vec<f32>> = column(&csv, "returns").iter().map(|c| c.split(';').map(|v| v.parse().unwrap()).collect()).collect();
        returns.iter().map(|r| f64::from(coadapt::rundir::median_return(r))).fold(f64::MIN, f64::max)
    };
    let last_cell = |opts: &ReportOptions, name: &str| -> String {
        let report = generate(std::slice::from_ref(&sweep), &root.join(name), opts).unwrap();
        let summary = read(&report.summary);
        let table = summary.split("Summary — ").nth(1).unwrap_or_else(|| panic!("no summary table: {summary}"));
        let row = table.lines().find(|l| l.starts_with("| baseline |")).unwrap_or_else(|| panic!("{summary}"));
        row.split(" | ").nth(4).unwrap().to_string()
    };
    let median = (median_of(0) + median_of(1)) / 2.0;
    let by_score = last_cell(&ReportOptions::default(), "by-score");
    assert!(by_score.starts_with(&format!("{} [", num(median))), "@last {by_score} vs mean median {median}");
    let best = last_cell(&ReportOptions { reward: Some(coadapt_report::RewardPick::Best), ..ReportOptions::default() }, "by-best");
    assert_ne!(best, by_score, "--reward best reads the best return");
}

/// Every config.toml below `dir`.
fn walk_configs(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            found.extend(walk_configs(&path));
        } else if path.file_name().is_some_and(|n| n == "config.toml") {
            found.push(path);
        }
    }
    found
}

/// The paired table leads section 2: a method whose every return is the baseline's + 10 on
/// the same seeds differs by exactly +10 at every best-so-far column, wins on every seed
/// (sign test: 2 of 2, p = 0.5) and needs the fewest seeds (its differences do not vary).
#[test]
fn the_paired_table_gives_each_seeds_difference_to_the_baseline() {
    let (root, sweep) = two_methods("report-paired", "shifted", 10.0);
    let report = generate(std::slice::from_ref(&sweep), &root.join("report"), &ReportOptions::default()).unwrap();
    let summary = read(&report.summary);
    let paired = summary.find("Paired differences to baseline").unwrap_or_else(|| panic!("{summary}"));
    assert!(paired < summary.find("### Summary").unwrap(), "the paired table leads the section");
    let row = summary.lines().find(|l| l.starts_with("| shifted | 2 |")).unwrap_or_else(|| panic!("{summary}"));
    let ten = format!("{} [{0}, {0}] (n = 2); 2+ / 0−, p = 0.50", num(10.0));
    let cells: Vec<&str> = row.split(" | ").collect();
    assert_eq!(cells[2], ten, "Δ best so far @last: {row}");
    assert!(cells[3].starts_with(&format!("{} [", num(30.0))), "Δ area over 3 designs: {row}");
    assert!(cells[5].starts_with("2 (sd of Δ 0.00"), "{row}");
}

/// Issue 29: section 0 says what each run's products ran on, and the report warns where the
/// runs compared did not all use the same kernels (here one method's runs rewritten as if run
/// on gemm's FMA kernel), but not where they did.
#[test]
fn a_comparison_of_runs_on_different_arithmetic_is_flagged() {
    let f = fixture();
    let (root, sweep) = two_methods("report-arithmetic", "other", 0.0);
    let warning = "WARNING: these runs used different arithmetic";
    let same = generate(std::slice::from_ref(&sweep), &root.join("same"), &ReportOptions::default()).unwrap();
    let kernel = coadapt::arithmetic::read(&f.sweep.join("baseline/half-cheetah/seed-0")).unwrap()[0].fp32_kernel.clone();
    let html = read(&same.index);
    assert!(!html.contains(warning), "one arithmetic: no warning");
    assert!(html.contains(&format!("<td>fp32 ({kernel})</td>")), "section 0 names each run's arithmetic");
    let other = if kernel == "fma" { "avx512f" } else { "fma" };
    for seed in 0..2 {
        let file = sweep.join(format!("other/half-cheetah/seed-{seed}/arithmetic.jsonl"));
        std::fs::write(&file, read(&file).replace(&format!("\"fp32_kernel\":\"{kernel}\""), &format!("\"fp32_kernel\":\"{other}\"")))
            .unwrap();
    }
    let mixed = generate(std::slice::from_ref(&sweep), &root.join("mixed"), &ReportOptions::default()).unwrap();
    let summary = read(&mixed.summary);
    assert!(summary.contains(warning), "{summary}");
    assert!(summary.contains(&format!("fp32 ({kernel})")) && summary.contains(&format!("fp32 ({other})")), "{summary}");
}

#[test]
fn sections_without_data_say_not_available() {
    let html = read(&fixture().report.index);
    assert!(html.contains("Not available: no dropout-rate sweep"));
    assert!(html.contains("Not available: no sweep"));
    assert!(html.contains("σ = 0 everywhere"), "the baseline's σ map is flat and says so");
    // Seed 0 has the start-state-variance analysis; the others are named, not dropped.
    let ssv = &html[html.find("8. Start-state variance").unwrap()..];
    assert!(ssv.contains("not analysed") && ssv.contains("baseline/half-cheetah/seed-1"), "{ssv}");
}

/// Section 9 shows the surrogate analysis's numbers, recomputed here from its files and from
/// designs.csv: the pooled ρ of μ at selection against the robust return over the chosen
/// designs of all three runs, ρ after the last design of the panel, corners and interior, the
/// trend of ρ with the training data, the trained designs; the runs without the analysis are
/// named.
#[test]
fn the_surrogate_section_holds_the_analysis_numbers() {
    let f = fixture();
    let (html, summary) = (read(&f.report.index), read(&f.report.summary));
    let section = &summary[summary.find("## 9. Surrogate quality").unwrap_or_else(|| panic!("no section 9: {summary}"))..];
    let (mut mu, mut robust) = (Vec::new(), Vec::new());
    for seed in 0..3 {
        let dir = f.sweep.join(format!("baseline/half-cheetah/seed-{seed}"));
        for d in coadapt_report::load::read_run(&dir, "run").designs.iter().filter(|d| d.kind != coadapt::DesignKind::Preset) {
            mu.push(f64::from(d.mu.unwrap()));
            robust.push(f64::from(d.robust_return.unwrap()));
        }
    }
    assert!(mu.len() >= 4, "two chosen designs in each whole run: {mu:?}");
    let rho = coadapt::fidelity::spearman(&mu, &robust).map_or("–".into(), |r| format!("{r:+.2}"));
    let pooled = format!("| baseline | chosen | {} | {rho} |", mu.len());
    assert!(section.contains(&pooled), "{pooled} not in {section}");

    let run = f.sweep.join("baseline/half-cheetah/seed-0");
    let csv = read(&run.join("surrogate_summary.csv"));
    let at = |row: &str, name: &str| {
        row.split(',').nth(csv.lines().next().unwrap().split(',').position(|c| c == name).unwrap()).unwrap().to_string()
    };
    let last = csv.lines().find(|l| l.starts_with("3,") && l.contains(",deterministic-q,all,")).unwrap();
    let rho: f64 = at(last, "rho_discounted").parse().unwrap();
    let caption = caption(&html, "Surrogate against zero-shot value on the held-out panel — baseline/half-cheetah/seed-0");
    assert!(caption.contains(&format!("deterministic-q after design 3: ρ {rho:+.2}")), "{caption}");
    let corner = csv.lines().find(|l| l.starts_with("3,") && l.contains(",deterministic-q,corner,")).unwrap();
    let mean_error = num(at(corner, "mean_error").parse().unwrap());
    assert!(section.lines().any(|l| l.starts_with("| deterministic-q | corner | 8 |") && l.contains(&mean_error)), "{section}");
    // The trend of ρ with data: the least-squares line of ρ against ln of the episodes before
    // each snapshot (the file's global episode), its gain per doubling and its first and last ρ.
    let points: Vec<(f64, f64)> = csv
        .lines()
        .skip(1)
        .filter(|l| l.contains(",deterministic-q,all,"))
        .filter_map(|l| Some((at(l, "global_episode").parse::<f64>().ok()?.ln(), at(l, "rho_discounted").parse::<f64>().ok()?)))
        .collect();
    assert!(points.len() >= 2, "{csv}");
    let n = points.len() as f64;
    let (mx, my) = (points.iter().map(|p| p.0).sum::<f64>() / n, points.iter().map(|p| p.1).sum::<f64>() / n);
    let slope = points.iter().map(|(x, y)| (x - mx) * (y - my)).sum::<f64>() / points.iter().map(|(x, _)| (x - mx).powi(2)).sum::<f64>();
    let trend = format!(
        "| baseline | deterministic-q | 1 | {:+.2} | {:+.2} | {:+.3} |",
        points[0].1,
        points[points.len() - 1].1,
        slope * std::f64::consts::LN_2
    );
    assert!(section.contains(&trend) && section.contains("| – (1 run) |"), "{trend} not in {section}");
    let trained = read(&run.join("surrogate_trained.csv"));
    assert_eq!(trained.lines().count(), 4, "3 trained designs: {trained}");
    assert!(section.contains("| baseline/half-cheetah/seed-0 | 3 | 3 |"), "{section}");
    assert!(section.contains("no held-out panel for baseline/half-cheetah/seed-1, baseline/half-cheetah/seed-2"), "{section}");
}

/// The caption of the figure titled `title`.
fn caption<'a>(html: &'a str, title: &str) -> &'a str {
    let at = html.find(&format!("<h3>{title}</h3>")).unwrap_or_else(|| panic!("no figure `{title}`"));
    let start = at + html[at..].find("<figcaption>").unwrap() + "<figcaption>".len();
    &html[start..start + html[start..].find("</figcaption>").unwrap()]
}

/// A column of a CSV file, by name.
fn column(csv: &str, name: &str) -> Vec<String> {
    let col = csv.lines().next().unwrap().split(',').position(|c| c == name).unwrap();
    csv.lines().skip(1).map(|l| l.split(',').nth(col).unwrap().to_string()).collect()
}

/// Fig. 6.1 and 4.3 of seed 0 show the analysis's numbers, recomputed here from its files:
/// the mean over designs of the per-design means, and for the seen design of median std its
/// mean over the 40 start states of `ssv_states.csv`.
#[test]
fn the_start_state_figures_hold_the_analysis_numbers() {
    let f = fixture();
    let html = read(&f.report.index);
    let run = f.sweep.join("baseline/half-cheetah/seed-0");
    let label = "baseline/half-cheetah/seed-0";
    let (seen, unseen) = (read(&run.join("ssv_seen.csv")), read(&run.join("ssv_unseen.csv")));
    let floats = |csv: &str, name: &str| column(csv, name).iter().map(|v| v.parse::<f64>().unwrap()).collect::<Vec<f64>>();
    let mean_of = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let fig61 = caption(&html, &format!("Per-design mean of Q, seen vs unseen — {label}"));
    let (seen_means, unseen_means) = (floats(&seen, "mean"), floats(&unseen, "mean"));
    assert!(fig61.contains(&format!("seen (trained on): 3 designs, mean {} (", num(mean_of(&seen_means)))), "{fig61}");
    assert!(fig61.contains(&format!("unseen (random): 12 designs, mean {} (", num(mean_of(&unseen_means)))), "{fig61}");

    let stds = floats(&seen, "std");
    let mut order: Vec<usize> = (0..stds.len()).collect();
    order.sort_by(|&a, &b| stds[a].total_cmp(&stds[b]));
    let median = order[stds.len() / 2];
    let states = read(&run.join("ssv_states.csv"));
    let q: Vec<f64> = states
        .lines()
        .skip(1)
        .filter(|l| l.starts_with(&format!("seen,{median},")))
        .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(q.len(), 40);
    let fig43 = caption(&html, &format!("Q over start states — {label}"));
    let expected = format!(
        "seen design {} (median std of its set): mean {}, std {} over 40 start states",
        median + 1,
        num(mean_of(&q)),
        num(stds[median])
    );
    assert!(fig43.contains(&expected), "{expected}\nnot in: {fig43}");
    assert!(fig43.contains("unseen design "), "{fig43}");

    let at1 = caption(&html, &format!("Per-design mean of Q, seen vs unseen — {label}, after design 1"));
    assert!(at1.contains("seen (trained on): 1 designs") && at1.contains("after design 1 (its design-boundary snapshot"), "{at1}");
}

/// The μ/σ maps average over the seed's 256 start states unless told otherwise.
#[test]
fn the_maps_average_over_256_start_states_by_default_and_32_on_request() {
    let f = fixture();
    let html = read(&f.report.index);
    let title = "μ(ξ) and σ(ξ) maps — baseline/half-cheetah/seed-0";
    assert!(caption(&html, title).contains("averages over 256 start states"), "{}", caption(&html, title));
    let out = f.out.with_file_name("report-32");
    let opts = ReportOptions { map_states: 32, ..ReportOptions::default() };
    let report = generate(std::slice::from_ref(&f.sweep), &out, &opts).unwrap();
    let html32 = read(&report.index);
    assert!(caption(&html32, title).contains("averages over 32 start states"), "{}", caption(&html32, title));
    let map = "maps-baseline_half-cheetah_seed-0.svg";
    assert_ne!(read(&f.out.join(map)), read(&out.join(map)), "other start states, other values");
}

/// The same runs give the same report (bootstrap and start states are seeded).
#[test]
fn the_report_is_deterministic() {
    let f = fixture();
    let again = f.out.with_file_name("report-again");
    let report = generate(std::slice::from_ref(&f.sweep), &again, &ReportOptions::default()).unwrap();
    assert_eq!(read(&f.report.summary), read(&report.summary));
    assert_eq!(read(&f.out.join("maps-baseline_half-cheetah_seed-0.svg")), read(&again.join("maps-baseline_half-cheetah_seed-0.svg")));
}

/// `markdown` writes the summary a second time, where documents want it, with links into the
/// report folder beside it; a report folder outside that file's folder is refused.
#[test]
fn the_summary_can_be_written_for_docs_with_relative_links() {
    let f = fixture();
    let docs = f.out.with_file_name("docs");
    let md = docs.join("compare.md");
    let opts = ReportOptions { markdown: Some(md.clone()), ..ReportOptions::default() };
    generate(std::slice::from_ref(&f.sweep), &docs.join("compare"), &opts).unwrap();
    let text = read(&md);
    assert!(text.contains("](compare/") && !text.contains("]()"), "{text}");
    let outside = generate(std::slice::from_ref(&f.sweep), &f.out.with_file_name("elsewhere"), &opts).unwrap_err();
    assert!(outside.to_string().contains("not inside"), "{outside}");
}

/// Headless Chromium opens a copy of the page with a check script and reports every image
/// that did not load. Chromium is required: without it the test fails and says how to get it.
#[test]
fn every_image_loads_in_headless_chromium() {
    let chromium = ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .find(|name| Command::new(name).arg("--version").output().is_ok_and(|o| o.status.success()))
        .unwrap_or_else(|| {
            panic!("headless Chromium is needed for this test and was not found: install it with `apt-get install -y chromium` (Debian)")
        });
    let f = fixture();
    let html = read(&f.report.index);
    let check = r#"<pre id="check"></pre><script>
window.addEventListener('load', () => {
  const images = Array.from(document.images);
  const bad = images.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.getAttribute('src'));
  document.getElementById('check').textContent = 'CHECK images=' + images.length + ' bad=' + bad.length + ' ' + bad.join(' ');
});
</script></body>"#;
    let page = f.out.join("chromium-check.html");
    std::fs::write(&page, html.replace("</body>", check)).unwrap();
    let profile = tempfile::tempdir().unwrap();
    // Output to files and a deadline: a hung browser fails the test instead of stalling it.
    let (dom_path, err_path) = (profile.path().join("dom.html"), profile.path().join("stderr.txt"));
    let mut child = Command::new(chromium)
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update"])
        .args(["--disable-sync", "--no-first-run", "--virtual-time-budget=10000", "--dump-dom"])
        .arg(format!("--user-data-dir={}", profile.path().join("profile").display()))
        .arg(format!("file://{}", page.display()))
        .stdout(std::fs::File::create(&dom_path).unwrap())
        .stderr(std::fs::File::create(&err_path).unwrap())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            child.kill().unwrap();
            panic!("{chromium} did not finish within 60 s; stderr:\n{}", read(&err_path));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let dom = read(&dom_path);
    let marker = "<pre id=\"check\">CHECK images=";
    let at = dom.find(marker).unwrap_or_else(|| panic!("no check result from {chromium}; stderr:\n{}", read(&err_path)));
    let result = &dom[at + marker.len()..][..dom[at + marker.len()..].find("</pre>").unwrap()];
    let images: usize = result.split(' ').next().unwrap().parse().unwrap();
    assert_eq!(images, image_sources(&html).len(), "{result}");
    assert!(result.contains(" bad=0"), "images that did not load: {result}");
}
