//! Section 9: the surrogate's quality (issue 28). From `designs.csv` alone (every run): μ at
//! selection against the robust return each chosen design reached, pooled per method and kind
//! of choice, and its calibration scatter. From `coadapt analyze surrogate`'s files (runs that
//! have them): ρ of each surrogate's μ against π_pop's zero-shot value on the held-out panel
//! per snapshot, the error against the distance to the nearest seen design, corners against
//! the interior, the trend of ρ with the training data, and the zero-shot value against trained
//! returns.

use super::Ctx;
use crate::ReportError;
use crate::chart::{Chart, Dash, EXPLOIT, EXPLORE, PALETTE, Shape};
use crate::group::Method;
use crate::load::{RunData, SurrogateAnalysis, SurrogateSummaryRow, SurrogateTrainedRow};
use crate::page::{Figure, Item, Table, num, slug};
use crate::stats::mean_std;
use coadapt::DesignKind;
use coadapt::analysis::surrogate::{TrainedRho, chosen_pairs, chosen_rho};

mod trend;

/// The kinds of choice the chosen designs are split by (`None`: both).
const KINDS: [(&str, Option<DesignKind>); 3] =
    [("chosen", None), ("explore", Some(DesignKind::Explore)), ("exploit", Some(DesignKind::Exploit))];

/// Section 9: the pooled table and each method's calibration scatter, then each analysed run's
/// figures and tables, the trend of ρ with data, the trained designs, and the runs not analysed (never dropped silently).
pub fn items(ctx: &Ctx<'_>) -> Result<Vec<Item>, ReportError> {
    let mut items: Vec<Item> = pooled_table(ctx).into_iter().map(Item::Table).collect();
    for method in &ctx.methods {
        items.extend(calibration_figure(ctx, method)?.map(Item::Figure));
    }
    let mut not_analysed = Vec::new();
    for run in ctx.usable_runs() {
        match &run.surrogate {
            Some(a) if !a.summary.is_empty() => {
                items.push(Item::Figure(rho_figure(ctx, run, a)?));
                items.push(Item::Figure(error_figure(ctx, run, a)?));
                items.push(Item::Table(groups_table(run, a)));
            }
            _ => not_analysed.push(run.label.as_str()),
        }
    }
    items.extend(trend::table(&ctx.methods).map(Item::Table));
    items.extend(trained_table(ctx).map(Item::Table));
    if !items.is_empty() && !not_analysed.is_empty() {
        items.push(Item::NotAvailable(format!(
            "no held-out panel for {} (no surrogate_summary.csv): run `coadapt analyze surrogate RUN` on a run with snapshots",
            not_analysed.join(", ")
        )));
    }
    Ok(items)
}

/// ρ as a table cell.
fn rho_cell(r: Option<f64>) -> String {
    r.map_or("–".into(), |r| format!("{r:+.2}"))
}

/// Per method and kind of choice: Spearman ρ of μ at selection against the robust return,
/// over the designs of all its runs pooled, and the mean of the runs' own ρ.
fn pooled_table(ctx: &Ctx<'_>) -> Option<Table> {
    let mut rows = Vec::new();
    for m in &ctx.methods {
        for (name, kind) in KINDS {
            let per_run: Vec<Vec<(f64, f64)>> = m.runs.iter().map(|r| chosen_pairs(&r.designs, kind)).collect();
            let pooled: Vec<(f64, f64)> = per_run.concat();
            if pooled.is_empty() {
                continue;
            }
            let rhos: Vec<f64> = per_run.iter().filter_map(|p| chosen_rho(p)).collect();
            let mean = mean_std(&rhos).map(|(mean, _)| mean);
            rows.push(vec![
                m.label.clone(),
                name.to_string(),
                pooled.len().to_string(),
                rho_cell(chosen_rho(&pooled)),
                format!("{} (of {} runs)", rho_cell(mean), rhos.len()),
            ]);
        }
    }
    (!rows.is_empty()).then(|| Table {
        title: "Chosen designs: μ at selection against the robust return reached".into(),
        caption: "Per method and kind of choice (explore, exploit; presets left out): Spearman ρ of the μ the design search \
                  predicted for each chosen design against the robust return the design reached after its training \
                  (designs.csv), over the designs of all the method's runs pooled, and the mean of each run's own ρ (runs \
                  with at least 3 such designs). A surrogate worth searching has ρ well above 0."
            .into(),
        header: ["method", "kind", "designs", "pooled ρ", "mean ρ per run"].map(String::from).to_vec(),
        rows,
    })
}

/// The calibration scatter of a method's chosen designs: μ at selection against the robust
/// return, explore and exploit apart.
fn calibration_figure(ctx: &Ctx<'_>, m: &Method<'_>) -> Result<Option<Figure>, ReportError> {
    let pairs = |kind| m.runs.iter().flat_map(|r| chosen_pairs(&r.designs, Some(kind))).collect::<Vec<_>>();
    let (explore, exploit) = (pairs(DesignKind::Explore), pairs(DesignKind::Exploit));
    if explore.is_empty() && exploit.is_empty() {
        return Ok(None);
    }
    let title = format!("Predicted against realised value of the chosen designs — {}", m.label);
    let mut chart = Chart::new(&title, 760.0, 420.0).labels("μ at selection (predicted discounted return)", "robust return reached");
    for (points, color, shape, name) in [(&explore, EXPLORE, Shape::Circle, "explore"), (&exploit, EXPLOIT, Shape::Square, "exploit")] {
        if !points.is_empty() {
            chart.points(points.iter().map(|&(mu, r)| [mu, r]).collect(), color, shape, 5.0);
            chart.legend(format!("{name}, ρ {} (n = {})", rho_cell(chosen_rho(points)), points.len()), color, Dash::Solid, Some(shape));
        }
    }
    let caption = format!(
        "Every chosen design of the runs of {} ({}): the μ the design search predicted when it chose the design (x; Q's \
         discounted, reward-scaled value averaged over start states) against the robust return the design reached after \
         its training (y; undiscounted). The two are on different scales, so calibration here is rank agreement: \
         Spearman ρ in the legend.",
        m.label,
        m.run_labels()
    );
    ctx.out.chart(&format!("surrogate-calibration-{}", slug(&m.label)), &chart.to_svg(), title, caption).map(Some)
}

/// The rows of one group (`all`, `corner`, `interior`) of the summary, by source, in order.
fn group_rows<'a>(a: &'a SurrogateAnalysis, group: &str) -> impl Iterator<Item = &'a SurrogateSummaryRow> {
    a.summary.iter().filter(move |r| r.group == group)
}

/// The surrogates of some analyses, each once, in the order of their files.
fn sources<'a>(analyses: impl IntoIterator<Item = &'a SurrogateAnalysis>) -> Vec<&'a str> {
    let mut names: Vec<&str> = Vec::new();
    for r in analyses.into_iter().flat_map(|a| &a.summary) {
        if !names.contains(&r.source.as_str()) {
            names.push(&r.source);
        }
    }
    names
}

/// ρ of every surrogate's μ against the zero-shot value on the whole panel, per snapshot.
fn rho_figure(ctx: &Ctx<'_>, run: &RunData, a: &SurrogateAnalysis) -> Result<Figure, ReportError> {
    let title = format!("Surrogate against zero-shot value on the held-out panel — {}", run.label);
    let mut chart =
        Chart::new(&title, 760.0, 380.0).labels("designs seen (snapshot)", "Spearman ρ over the panel").y_range(-1.0, 1.0).integer_x();
    chart.hline(0.0, "#999999", Dash::Dotted);
    let mut parts = Vec::new();
    for (i, source) in sources([a]).into_iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let rows: Vec<&SurrogateSummaryRow> = group_rows(a, "all").filter(|r| r.source == source).collect();
        let line =
            |f: fn(&SurrogateSummaryRow) -> Option<f64>| rows.iter().map(|r| [r.snapshot as f64, f(r).unwrap_or(f64::NAN)]).collect();
        chart.line(line(|r| r.rho_discounted), color, 2.0, Dash::Solid);
        chart.line(line(|r| r.rho_return), color, 1.2, Dash::Dashed);
        chart.points(line(|r| r.rho_discounted), color, Shape::Circle, 3.5);
        chart.legend(source, color, Dash::Solid, Some(Shape::Circle));
        if let Some(last) = rows.last() {
            parts.push(format!("{source} after design {}: ρ {}", last.snapshot, rho_cell(last.rho_discounted)));
        }
    }
    let caption = format!(
        "Run {}: at each analysed snapshot, Spearman ρ of each surrogate's μ against π_pop's zero-shot value over the \
         held-out panel (32 uniform designs and 8 corners of the design box, fixed by the run's seed): solid against \
         the discounted value Q estimates, dashed against the undiscounted return. The zero-shot value is π_pop's \
         deterministic episodes on the design from fixed reset seeds, whose first states are the ones μ averages over \
         (surrogate_summary.csv). {}.",
        run.label,
        parts.join("; ")
    );
    ctx.out.chart(&format!("surrogate-rho-{}", slug(&run.label)), &chart.to_svg(), title, caption)
}

/// The error μ − zero-shot of every surrogate on every panel design and snapshot against the
/// distance to the nearest design the snapshot had seen.
fn error_figure(ctx: &Ctx<'_>, run: &RunData, a: &SurrogateAnalysis) -> Result<Figure, ReportError> {
    let title = format!("Surrogate error against distance to the nearest seen design — {}", run.label);
    let mut chart = Chart::new(&title, 760.0, 400.0).labels("distance to the nearest seen design (unit box)", "μ − zero-shot value");
    chart.hline(0.0, "#999999", Dash::Dotted);
    for (i, source) in sources([a]).into_iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        for (corner, shape) in [(false, Shape::Circle), (true, Shape::Square)] {
            let pts = a.panel.iter().filter(|p| p.source == source && p.corner == corner).map(|p| [p.nearest_seen, p.mu - p.zero_shot]);
            chart.points(pts.collect(), color, shape, 3.0);
        }
        chart.legend(source, color, Dash::Solid, Some(Shape::Circle));
    }
    chart.legend("corners (squares)", "#555555", Dash::Solid, Some(Shape::Square));
    let snapshots = a.summary.iter().map(|r| r.snapshot).max().map_or("–".into(), |k| k.to_string());
    let caption = format!(
        "Run {}: every panel design at every analysed snapshot (up to design {snapshots}), the surrogate's μ minus π_pop's \
         zero-shot discounted value (y) against the distance from the design to the nearest design the snapshot had \
         trained on (x; Euclidean in the design box scaled to [0, 1] per dimension). Corners are squares. A Q that \
         extrapolates badly errs more to the right (surrogate_panel.csv).",
        run.label
    );
    ctx.out.chart(&format!("surrogate-error-{}", slug(&run.label)), &chart.to_svg(), title, caption)
}

/// Corners against the interior at the last snapshot, with ρ's mean over the snapshots.
fn groups_table(run: &RunData, a: &SurrogateAnalysis) -> Table {
    let last = a.summary.iter().map(|r| r.snapshot).max().unwrap_or(0);
    let mut rows = Vec::new();
    for source in sources([a]) {
        for group in ["all", "corner", "interior"] {
            let of: Vec<&SurrogateSummaryRow> = group_rows(a, group).filter(|r| r.source == source).collect();
            let Some(at_last) = of.iter().find(|r| r.snapshot == last) else { continue };
            let rhos: Vec<f64> = of.iter().filter_map(|r| r.rho_discounted).collect();
            let mean = mean_std(&rhos).map(|(mean, _)| mean);
            rows.push(vec![
                source.to_string(),
                group.to_string(),
                at_last.n.to_string(),
                rho_cell(at_last.rho_discounted),
                rho_cell(at_last.rho_return),
                num(at_last.mean_error),
                num(at_last.mean_abs_error),
                rho_cell(mean),
            ]);
        }
    }
    Table {
        title: format!("Corners against the interior of the panel — {}", run.label),
        caption: format!(
            "Run {}, after design {last}: per surrogate and group of the panel (all 40, the 8 corners, the 32 uniform \
             designs), Spearman ρ of μ against the zero-shot discounted value and return, and the mean error and mean \
             absolute error of μ against the discounted value; the last column is ρ (discounted) averaged over every \
             analysed snapshot (surrogate_summary.csv).",
            run.label
        ),
        header: ["surrogate", "group", "designs", "ρ discounted", "ρ return", "mean error", "mean |error|", "mean ρ over snapshots"]
            .map(String::from)
            .to_vec(),
        rows,
    }
}

/// Per run with trained panel designs: ρ of the zero-shot value against the trained returns,
/// then their mean over the runs (a few designs a run give each ρ a wide spread).
fn trained_table(ctx: &Ctx<'_>) -> Option<Table> {
    let per_run: Vec<(&RunData, usize, usize, TrainedRho)> = ctx
        .usable_runs()
        .filter_map(|run| {
            let trained = &run.surrogate.as_ref()?.trained;
            let first = trained.first()?;
            let column = |f: fn(&SurrogateTrainedRow) -> f64| trained.iter().map(f).collect::<Vec<f64>>();
            let rho = TrainedRho::of(&column(|t| t.zero_shot), &column(|t| t.zero_shot_return), &column(|t| t.best), &column(|t| t.robust));
            Some((run, first.snapshot, trained.len(), rho))
        })
        .collect();
    let picks: [fn(&TrainedRho) -> Option<f64>; 3] = [|r| r.discounted_robust, |r| r.discounted_best, |r| r.undiscounted_robust];
    let mut rows: Vec<Vec<String>> = per_run
        .iter()
        .map(|(run, snapshot, designs, rho)| {
            let mut row = vec![run.label.clone(), snapshot.to_string(), designs.to_string()];
            row.extend(picks.map(|pick| rho_cell(pick(rho))));
            row
        })
        .collect();
    if per_run.len() > 1 {
        let mean = |pick: fn(&TrainedRho) -> Option<f64>| {
            let rhos: Vec<f64> = per_run.iter().filter_map(|(.., rho)| pick(rho)).collect();
            format!("{} (of {})", rho_cell(mean_std(&rhos).map(|(mean, _)| mean)), rhos.len())
        };
        let designs: usize = per_run.iter().map(|(_, _, designs, _)| designs).sum();
        let mut row = vec![format!("mean of the {} runs", per_run.len()), "–".into(), designs.to_string()];
        row.extend(picks.map(mean));
        rows.push(row);
    }
    (!rows.is_empty()).then(|| Table {
        title: "Zero-shot value against trained returns".into(),
        caption: "Per run analysed with `--train N`: N panel designs, spread over π_pop's zero-shot ranking at the snapshot, \
                  each trained from that design boundary for the run's budget of a chosen design, as the loop trains one; \
                  Spearman ρ of the zero-shot value (discounted, or the undiscounted return) against the trained design's \
                  robust and best returns (surrogate_trained.csv), and with several runs the mean of each ρ over them. High \
                  ρ: ranking designs by π_pop's zero-shot value is ranking them by what training on them gives."
            .into(),
        header: ["run", "after design", "designs", "ρ zero-shot vs robust", "ρ zero-shot vs best", "ρ zero-shot return vs robust"]
            .map(String::from)
            .to_vec(),
        rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figures::with_rewards;

    /// A run whose 4 trained designs' zero-shot values rank their robust returns as `robust`
    /// does (zero-shot 1, 2, 3, 4; best returns in the zero-shot order).
    fn trained(label: &str, seed: u64, robust: [f64; 4]) -> RunData {
        let mut run = with_rewards(label, |c| c.seed = seed, &[1.0, 2.0, 3.0]);
        let row = |(i, robust): (usize, f64)| SurrogateTrainedRow {
            snapshot: 3,
            zero_shot: i as f64,
            zero_shot_return: i as f64,
            best: i as f64,
            robust,
        };
        run.surrogate = Some(SurrogateAnalysis { trained: robust.into_iter().enumerate().map(row).collect(), ..Default::default() });
        run
    }

    /// Each run's ρ, then their mean: ρ +1 and +0.8 (one swap of neighbours in 4) average to
    /// +0.90 over 2 runs and 8 designs.
    #[test]
    fn the_trained_table_gives_each_runs_rho_and_their_mean() {
        let runs = vec![trained("a/seed-0", 0, [1.0, 2.0, 3.0, 4.0]), trained("a/seed-1", 1, [1.0, 3.0, 2.0, 4.0])];
        let tmp = tempfile::tempdir().unwrap();
        let out = crate::page::Writer::new(tmp.path()).unwrap();
        let opts = crate::ReportOptions::default();
        let ctx = Ctx { runs: &runs, methods: crate::group::methods(&runs), opts: &opts, reward: crate::RewardPick::Best, out: &out };
        let table = trained_table(&ctx).unwrap();
        let cells = |row: &[String]| row[3..].to_vec();
        assert_eq!(cells(&table.rows[0]), ["+1.00", "+1.00", "+1.00"]);
        assert_eq!(cells(&table.rows[1]), ["+0.80", "+1.00", "+0.80"].map(String::from));
        assert_eq!(table.rows[2][..3], ["mean of the 2 runs", "–", "8"].map(String::from));
        assert_eq!(cells(&table.rows[2]), ["+0.90 (of 2)", "+1.00 (of 2)", "+0.90 (of 2)"].map(String::from));
    }
}
