//! Section 8: the start-state-variance analysis (the seed's Fig. 4.3, 4.4 and 6.1), from the
//! run's `ssv_seen.csv` / `ssv_unseen.csv` / `ssv_states.csv` (and their `-at-design-K` forms):
//! per analysis, histograms of the standard deviation (Fig. 4.4) and of the mean (Fig. 6.1) of
//! Q over start states for designs the run trained on (seen) and random ones (unseen), and the
//! distribution of Q over the start states for one seen and one unseen design (Fig. 4.3).

use super::Ctx;
use crate::ReportError;
use crate::chart::{Chart, Dash, EXPLOIT, EXPLORE};
use crate::load::{RunData, SsvAnalysis, SsvRow, StateValues};
use crate::page::{Item, num, slug};
use crate::stats::{finite_range, histogram, mean_std};

const BINS: usize = 24;

/// Section 8: three figures per analysis of each run that has one, then the runs that lack
/// it (when some have it: a run is never dropped silently).
pub fn figures(ctx: &Ctx<'_>) -> Result<Vec<Item>, ReportError> {
    let mut items = Vec::new();
    let mut not_analysed = Vec::new();
    for run in ctx.usable_runs() {
        let analyses: Vec<&SsvAnalysis> = run.ssv.iter().filter(|a| !(a.seen.is_empty() && a.unseen.is_empty())).collect();
        if analyses.is_empty() {
            not_analysed.push(run.label.as_str());
            continue;
        }
        for a in analyses {
            items.push(Item::Figure(std_figure(ctx, run, a)?));
            items.push(Item::Figure(mean_figure(ctx, run, a)?));
            items.push(states_figure(ctx, run, a)?);
        }
    }
    if !items.is_empty() && !not_analysed.is_empty() {
        items.push(Item::NotAvailable(format!(
            "not analysed (no ssv_seen.csv / ssv_unseen.csv; `coadapt analyze start-state-variance RUN` writes them): {}",
            not_analysed.join(", ")
        )));
    }
    Ok(items)
}

/// Which networks the analysis read, for titles and captions.
fn networks_of(a: &SsvAnalysis) -> String {
    match a.at_design {
        Some(k) => format!("after design {k} (its design-boundary snapshot; seen: designs 1 to {k})"),
        None => "of the newest checkpoint".into(),
    }
}

/// File-stem suffix and title suffix of an analysis.
fn naming(run: &RunData, a: &SsvAnalysis) -> (String, String) {
    match a.at_design {
        Some(k) => (format!("{}-at-design-{k}", slug(&run.label)), format!("{}, after design {k}", run.label)),
        None => (slug(&run.label), run.label.clone()),
    }
}

/// Fig. 4.4: the standard deviation of Q over start states, seen vs unseen.
fn std_figure(ctx: &Ctx<'_>, run: &RunData, a: &SsvAnalysis) -> Result<crate::page::Figure, ReportError> {
    let stds = |rows: &[SsvRow]| rows.iter().map(|r| r.std).collect::<Vec<f64>>();
    let title = format!("Start-state std of Q — {}", naming(run, a).1);
    let (chart, parts) =
        seen_vs_unseen(&title, "std of Q over start states", "share of designs", &stds(&a.seen), &stds(&a.unseen), "designs", "mean std");
    let caption = format!(
        "Standard deviation of Q over the start states for each design, from the start-state-variance analysis of run \
         {} (networks {}; ssv_seen, ssv_unseen); bars are shares of each set, dashed lines their means, as the seed's \
         Fig. 4.4. {}.",
        run.label,
        networks_of(a),
        parts.join("; ")
    );
    let stem = format!("ssv-{}", naming(run, a).0);
    ctx.out.chart(&stem, &chart.to_svg(), format!("Start-state variance, seen vs unseen — {}", naming(run, a).1), caption)
}

/// Fig. 6.1: the mean of Q over start states of each design, seen vs unseen.
fn mean_figure(ctx: &Ctx<'_>, run: &RunData, a: &SsvAnalysis) -> Result<crate::page::Figure, ReportError> {
    let means = |rows: &[SsvRow]| rows.iter().filter_map(|r| r.mu).collect::<Vec<f64>>();
    let title = format!("Mean of Q over start states — {}", naming(run, a).1);
    let (chart, parts) =
        seen_vs_unseen(&title, "mean of Q over start states", "share of designs", &means(&a.seen), &means(&a.unseen), "designs", "mean");
    let caption = format!(
        "Mean of Q over the start states for each design (its predicted return), from the same analysis of run {} \
         (networks {}); bars are shares of each set, dashed lines their means, as the seed's Fig. 6.1. {}.",
        run.label,
        networks_of(a),
        parts.join("; ")
    );
    let stem = format!("ssv-mean-{}", naming(run, a).0);
    ctx.out.chart(&stem, &chart.to_svg(), format!("Per-design mean of Q, seen vs unseen — {}", naming(run, a).1), caption)
}

/// Fig. 4.3: Q over the start states of one seen and one unseen design, each the design of
/// median standard deviation in its set (a typical one, not an extreme).
fn states_figure(ctx: &Ctx<'_>, run: &RunData, a: &SsvAnalysis) -> Result<Item, ReportError> {
    let (seen, unseen) = (typical_design(a, &a.seen, true), typical_design(a, &a.unseen, false));
    if seen.is_none() && unseen.is_none() {
        return Ok(Item::NotAvailable(format!(
            "{}: the distribution over start states (Fig. 4.3) needs {}, written by the analysis since it is drawn: \
             run `coadapt analyze start-state-variance` again",
            run.label,
            coadapt::analysis::ssv_file_name("ssv_states", a.at_design)
        )));
    }
    let q = |p: Option<Typical<'_>>| p.map_or_else(Vec::new, |(_, _, v)| v.q.clone());
    let title = format!("Q over start states — {}", naming(run, a).1);
    let (chart, _) = seen_vs_unseen(
        &title,
        "Q on a start state (mean over policy actions)",
        "share of start states",
        &q(seen),
        &q(unseen),
        "states",
        "mean",
    );
    let describe = |p: Option<Typical<'_>>, name: &str| match p {
        Some((i, row, v)) => format!(
            "{name} design {} (median std of its set): mean {}, std {} over {} start states",
            i + 1,
            row.mu.map_or("–".into(), num),
            num(row.std),
            v.q.len()
        ),
        None => format!("no {name} design"),
    };
    let caption = format!(
        "Q̄(s, ξ), Q_pop averaged over policy actions, on each of the analysis's start states for one seen and one unseen \
         design of run {} (networks {}; ssv_states): of each set, the design whose std over the states is the median. \
         Bars are shares of the states, dashed lines the means, as the seed's Fig. 4.3. {}; {}.",
        run.label,
        networks_of(a),
        describe(seen, "seen"),
        describe(unseen, "unseen")
    );
    let stem = format!("ssv-states-{}", naming(run, a).0);
    let figure = ctx.out.chart(&stem, &chart.to_svg(), title, caption)?;
    Ok(Item::Figure(figure))
}

/// A design picked for Fig. 4.3: its row number, its row and its values per start state.
type Typical<'a> = (usize, &'a SsvRow, &'a StateValues);

/// The design of median standard deviation among `rows` (of the seen set or not), if the
/// analysis kept its values per start state.
fn typical_design<'a>(a: &'a SsvAnalysis, rows: &'a [SsvRow], seen: bool) -> Option<Typical<'a>> {
    let i = median_std_row(rows)?;
    let values = a.states.iter().find(|v| v.seen == seen && v.design == i)?;
    Some((i, &rows[i], values))
}

/// The row of median standard deviation (the upper of the two middle ones for an even count).
fn median_std_row(rows: &[SsvRow]) -> Option<usize> {
    let mut order: Vec<usize> = (0..rows.len()).filter(|&i| rows[i].std.is_finite()).collect();
    order.sort_by(|&i, &j| rows[i].std.total_cmp(&rows[j].std));
    order.get(order.len() / 2).copied()
}

/// Overlaid histograms (shares of each set) of the seen and the unseen values, with dashed
/// means; and a sentence per set ("seen (trained on): 3 designs, mean std 0.12 (±0.01)").
fn seen_vs_unseen(title: &str, x: &str, y: &str, seen: &[f64], unseen: &[f64], unit: &str, statistic: &str) -> (Chart, Vec<String>) {
    let (lo, hi) = finite_range(seen.iter().chain(unseen).copied()).unwrap_or((0.0, 1.0));
    let mut chart = Chart::new(title, 760.0, 380.0).labels(x, y);
    let mut parts = Vec::new();
    for (values, color, name) in [(seen, EXPLOIT, "seen (trained on)"), (unseen, EXPLORE, "unseen (random)")] {
        if values.is_empty() {
            parts.push(format!("no {name} {unit}"));
            continue;
        }
        let n = values.len() as f64;
        chart.bars(histogram(values, lo, hi, BINS).iter().map(|&(l, r, c)| [l, r, c as f64 / n]).collect(), color, 0.5);
        let (mean, std) = mean_std(values).unwrap_or((f64::NAN, f64::NAN));
        chart.vline(mean, color, Dash::Dashed);
        chart.legend(format!("{name}, n = {}", values.len()), color, Dash::Solid, None);
        parts.push(format!("{name}: {} {unit}, {statistic} {} (±{})", values.len(), num(mean), num(std)));
    }
    (chart, parts)
}
