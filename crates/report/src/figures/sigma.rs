//! Section 6: did training on a design shrink its uncertainty? The histogram of σ after − σ
//! before training on each design, and the share of designs whose σ fell (the seed's Fig. 4.13).

use super::Ctx;
use crate::ReportError;
use crate::chart::{Chart, Dash};
use crate::group::Method;
use crate::page::{Item, slug};
use crate::stats::{finite_range, histogram};

/// Bins of the histogram.
const BINS: usize = 24;

/// σ after − σ before of every design of the method's runs that has both.
pub fn sigma_changes(method: &Method<'_>) -> Vec<f64> {
    method
        .runs
        .iter()
        .flat_map(|r| &r.designs)
        .filter_map(|d| Some(f64::from(d.sigma_after?) - f64::from(d.sigma?)))
        .filter(|v| v.is_finite())
        .collect()
}

/// Section 6: one histogram per method.
pub fn figures(ctx: &Ctx<'_>) -> Result<Vec<Item>, ReportError> {
    let mut items = Vec::new();
    for method in &ctx.methods {
        let changes = sigma_changes(method);
        if changes.is_empty() {
            items.push(Item::NotAvailable(format!("{}: no design has σ both before and after training", method.label)));
            continue;
        }
        let fell = changes.iter().filter(|c| **c < 0.0).count();
        let share = 100.0 * fell as f64 / changes.len() as f64;
        let (lo, hi) = finite_range(changes.iter().copied()).expect("non-empty, finite");
        let (lo, hi) = (lo.min(0.0), hi.max(0.0));
        let bins = histogram(&changes, lo, hi, BINS);
        let mut chart =
            Chart::new(format!("σ after − σ before training — {}", method.label), 760.0, 380.0).labels("σ after − σ before", "designs");
        chart.bars(bins.iter().map(|&(a, b, c)| [a, b, c as f64]).collect(), method.color, 0.85);
        chart.vline(0.0, "#222", Dash::Dashed);
        let all_zero = changes.iter().all(|c| *c == 0.0);
        if all_zero {
            chart.note("σ = 0 everywhere, before and after: this method's source has no uncertainty");
        } else {
            chart.note(format!("σ fell on {fell} of {} designs ({share:.0} %)", changes.len()));
        }
        let caption = format!(
            "For each design with σ at its selection and σ again after it was trained on (same start states), the \
             change σ after − σ before, pooled over the seeds; left of the dashed line the uncertainty fell. σ fell on \
             {fell} of {} designs ({share:.0} %), as the seed's Fig. 4.13.{} Runs: {}.",
            changes.len(),
            if all_zero { " Every σ is 0 (a deterministic source): nothing can fall." } else { "" },
            method.run_labels()
        );
        let stem = format!("sigma-change-{}", slug(&method.label));
        items.push(Item::Figure(ctx.out.chart(
            &stem,
            &chart.to_svg(),
            format!("Change of σ after training — {}", method.label),
            caption,
        )?));
    }
    Ok(items)
}
