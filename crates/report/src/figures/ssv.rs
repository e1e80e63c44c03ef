//! Section 8: the start-state-variance analysis (the seed's Fig. 4.4 and 6.1): histograms of
//! the standard deviation of Q over start states, for designs the run trained on (seen) and
//! random ones (unseen), from the run's `ssv_seen.csv` / `ssv_unseen.csv`.

use super::Ctx;
use crate::ReportError;
use crate::chart::{Chart, Dash, EXPLOIT, EXPLORE};
use crate::load::SsvRow;
use crate::page::{Item, num, slug};
use crate::stats::{finite_range, histogram, mean_std};

const BINS: usize = 24;

/// Section 8: one figure per run that has the analysis, then the runs that lack it (when
/// some have it: a run is never dropped silently).
pub fn figures(ctx: &Ctx<'_>) -> Result<Vec<Item>, ReportError> {
    let mut items = Vec::new();
    let mut not_analysed = Vec::new();
    for run in ctx.usable_runs() {
        let (seen, unseen) = (run.ssv_seen.as_deref().unwrap_or(&[]), run.ssv_unseen.as_deref().unwrap_or(&[]));
        if seen.is_empty() && unseen.is_empty() {
            not_analysed.push(run.label.as_str());
            continue;
        }
        let stds = |rows: &[SsvRow]| rows.iter().map(|r| r.std).collect::<Vec<f64>>();
        let (a, b) = (stds(seen), stds(unseen));
        let (lo, hi) = finite_range(a.iter().chain(&b).copied()).unwrap_or((0.0, 1.0));
        let mut chart = Chart::new(format!("Start-state std of Q — {}", run.label), 760.0, 380.0)
            .labels("std of Q over start states", "share of designs");
        let mut parts = Vec::new();
        for (values, color, name) in [(&a, EXPLOIT, "seen (trained on)"), (&b, EXPLORE, "unseen (random)")] {
            if values.is_empty() {
                parts.push(format!("no {name} designs"));
                continue;
            }
            let n = values.len() as f64;
            chart.bars(
                histogram(values, lo, hi, BINS).iter().map(|&(l, r, c)| [l, r, c as f64 / n]).collect(),
                color,
                0.5,
            );
            let (mean, std) = mean_std(values).unwrap_or((f64::NAN, f64::NAN));
            chart.vline(mean, color, Dash::Dashed);
            chart.legend(format!("{name}, n = {}", values.len()), color, Dash::Solid, None);
            parts.push(format!("{name}: {} designs, mean std {} (±{})", values.len(), num(mean), num(std)));
        }
        let caption = format!(
            "Standard deviation of Q over the start states for each design, from the start-state-variance analysis of run \
             {} (ssv_seen.csv, ssv_unseen.csv); bars are shares of each set, dashed lines their means, as the seed's \
             Fig. 4.4/6.1. {}.",
            run.label,
            parts.join("; ")
        );
        let stem = format!("ssv-{}", slug(&run.label));
        items.push(Item::Figure(ctx.out.chart(
            &stem,
            &chart.to_svg(),
            format!("Start-state variance, seen vs unseen — {}", run.label),
            caption,
        )?));
    }
    if !items.is_empty() && !not_analysed.is_empty() {
        items.push(Item::NotAvailable(format!(
            "not analysed (no ssv_seen.csv / ssv_unseen.csv; `coadapt analyze start-state-variance RUN` writes them): {}",
            not_analysed.join(", ")
        )));
    }
    Ok(items)
}
