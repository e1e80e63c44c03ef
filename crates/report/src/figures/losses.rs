//! Section 4: Q and policy losses over training, per method, one panel per logged loss and one
//! line per seed, with design boundaries and divergences marked (the seed's Fig. 4.6).

use super::Ctx;
use crate::ReportError;
use crate::chart::{ALERT, Chart, Dash, PALETTE, PALETTE_NAMES, Shape, grid};
use crate::group::Method;
use crate::load::RunData;
use crate::page::{Item, slug};
use crate::stats::{finite_range, median, quantile};

/// A value this many times the median |loss| of its series counts as exploding.
pub const EXPLODING: f64 = 100.0;

/// The order panels appear in; other `losses/*` keys follow alphabetically.
const ORDER: [&str; 6] = ["losses/q1", "losses/q2", "losses/policy", "losses/pop_q1", "losses/pop_q2", "losses/pop_policy"];

/// One run's series of one loss: `(step, value)`, `None` where the run logged null.
fn series(run: &RunData, key: &str) -> Vec<(f64, Option<f64>)> {
    run.metrics.iter().filter_map(|m| m.values.get(key).map(|v| (m.step as f64, *v))).collect()
}

/// Steps at which a series diverged: null (non-finite) or exploding values.
pub fn divergences(points: &[(f64, Option<f64>)]) -> Vec<f64> {
    let magnitudes: Vec<f64> = points.iter().filter_map(|p| p.1).map(f64::abs).collect();
    let limit = median(&magnitudes).map_or(f64::INFINITY, |m| EXPLODING * m.max(f64::MIN_POSITIVE));
    points.iter().filter(|(_, v)| v.is_none_or(|v| !v.is_finite() || v.abs() > limit)).map(|(s, _)| *s).collect()
}

fn keys(method: &Method<'_>) -> Vec<String> {
    let mut keys: Vec<String> = method
        .runs
        .iter()
        .flat_map(|r| r.metrics.iter().flat_map(|m| m.values.keys()))
        .filter(|k| k.starts_with("losses/"))
        .cloned()
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    keys.sort_by_key(|k| (ORDER.iter().position(|o| o == k).unwrap_or(ORDER.len()), k.clone()));
    keys
}

/// First step of each design after the first, from a run's `charts/design`.
fn design_starts(run: &RunData) -> Vec<f64> {
    let mut starts = Vec::new();
    let mut last = None;
    for m in &run.metrics {
        let design = m.values.get("charts/design").copied().flatten();
        if last.is_some() && design != last {
            starts.push(m.step as f64 - 0.5);
        }
        last = design;
    }
    starts
}

/// Section 4: one figure per method that logged losses.
pub fn figures(ctx: &Ctx<'_>) -> Result<Vec<Item>, ReportError> {
    let mut items = Vec::new();
    for method in &ctx.methods {
        let keys = keys(method);
        if keys.is_empty() {
            items.push(Item::NotAvailable(format!("{}: no losses in metrics.jsonl (no updates ran)", method.label)));
            continue;
        }
        let mut notes = Vec::new();
        let charts: Vec<Chart> = keys.iter().map(|key| panel(method, key, &mut notes)).collect();
        let svg = grid(&charts, 3);
        let diverged = if notes.is_empty() {
            "No divergence: every logged loss is finite and below the limit.".to_string()
        } else {
            format!("Divergences: {}.", notes.join("; "))
        };
        let caption = format!(
            "Every loss the runs logged, averaged over each training episode's updates (losses/q1 etc.: the individual \
             networks; losses/pop_*: the population networks), one line per seed, against the training episode. Dotted \
             verticals: a new design starts. Red ▲ at the top of a panel: a divergence, i.e. a null (non-finite) value or \
             one over {EXPLODING}× the median |loss| of that seed; the y range leaves such values out. {diverged} Colours: {}.",
            seed_colors(method)
        );
        let stem = format!("losses-{}", slug(&method.label));
        items.push(Item::Figure(ctx.out.chart(&stem, &svg, format!("Losses per design — {}", method.label), caption)?));
    }
    Ok(items)
}

/// "run (colour), …": which line is which run.
fn seed_colors(method: &Method<'_>) -> String {
    let named = method.runs.iter().enumerate().map(|(k, r)| format!("{} {}", r.label, PALETTE_NAMES[k % PALETTE_NAMES.len()]));
    named.collect::<Vec<_>>().join(", ")
}

fn panel(method: &Method<'_>, key: &str, notes: &mut Vec<String>) -> Chart {
    let all: Vec<Vec<(f64, Option<f64>)>> = method.runs.iter().map(|r| series(r, key)).collect();
    let bad: Vec<Vec<f64>> = all.iter().map(|s| divergences(s)).collect();
    let kept: Vec<f64> =
        all.iter().zip(&bad).flat_map(|(s, b)| s.iter().filter(|(step, _)| !b.contains(step)).filter_map(|p| p.1)).collect();
    let log = !kept.is_empty() && kept.iter().all(|v| *v > 0.0);
    let (lo, hi) = y_range(&kept, log);
    let mut chart = Chart::new(key, 420.0, 260.0).labels("training episode", if log { "loss (log)" } else { "loss" }).y_range(lo, hi);
    if log {
        chart = chart.y_log();
    }
    if let Some(run) = method.runs.first() {
        for x in design_starts(run) {
            chart.vline(x, "#9a9a9a", Dash::Dotted);
        }
    }
    for (k, ((s, b), run)) in all.iter().zip(&bad).zip(&method.runs).enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let pts = s.iter().map(|&(step, v)| [step, if b.contains(&step) { f64::NAN } else { v.unwrap_or(f64::NAN) }]).collect();
        chart.line(pts, color, 1.4, Dash::Solid);
        if !b.is_empty() {
            let top = if log { 10f64.powf(0.95 * hi.log10() + 0.05 * lo.log10()) } else { hi - 0.05 * (hi - lo) };
            chart.points(b.iter().map(|&x| [x, top]).collect(), ALERT, Shape::Triangle, 4.0);
            notes.push(format!("{} {key}: {} episode(s), first at episode {}", run.label, b.len(), b[0]));
        }
    }
    if kept.is_empty() {
        chart.note("no finite value");
    }
    chart
}

/// The y range of a loss panel: the data's, but for a linear axis within the 1st–99th
/// percentile widened by half its span, so one spike does not flatten the rest.
fn y_range(values: &[f64], log: bool) -> (f64, f64) {
    let Some((lo, hi)) = finite_range(values.iter().copied()) else { return (0.0, 1.0) };
    if log {
        let (lo, hi) = (lo.log10(), hi.log10());
        let pad = 0.05 * (hi - lo).max(0.5);
        return (10f64.powf(lo - pad), 10f64.powf(hi + pad));
    }
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let (p1, p99) = (quantile(&sorted, 0.01), quantile(&sorted, 0.99));
    let span = (p99 - p1).max(1e-9 * p1.abs().max(1.0));
    ((p1 - 0.5 * span).max(lo) - 0.05 * span, (p99 + 0.5 * span).min(hi) + 0.05 * span)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn null_and_exploding_losses_are_divergences() {
        let mut points: Vec<(f64, Option<f64>)> = (0..20).map(|i| (i as f64, Some(1.0 + 0.1 * i as f64))).collect();
        points[5].1 = None;
        points[12].1 = Some(1e6);
        assert_eq!(divergences(&points), [5.0, 12.0]);
        points[12].1 = Some(50.0);
        assert_eq!(divergences(&points), [5.0], "50 is under 100× the median");
    }
}
