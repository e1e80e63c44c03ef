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

/// How often training on a chosen design (the presets aside) shrank its uncertainty, on the
/// designs with μ and σ both before and after: σ itself, and σ/|μ|, since Q's scale grows as
/// training goes on and a σ that only keeps pace with it has not fallen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Shrinkage {
    /// Chosen designs with μ and σ before and after, all finite and σ not 0 before.
    pub designs: usize,
    /// Of them, those whose σ fell.
    pub sigma_fell: usize,
    /// Of them, those whose σ/|μ| fell (where μ ≠ 0 both times).
    pub relative_fell: usize,
}

impl Shrinkage {
    /// The shrinkage of the chosen designs of `method`'s runs.
    pub fn of(method: &Method<'_>) -> Self {
        let mut s = Self::default();
        let chosen = method.runs.iter().flat_map(|r| &r.designs).filter(|d| d.kind != coadapt::DesignKind::Preset);
        for d in chosen {
            let (Some(mu), Some(sigma), Some(mu_after), Some(sigma_after)) = (d.mu, d.sigma, d.mu_after, d.sigma_after) else { continue };
            let values = [mu, sigma, mu_after, sigma_after].map(f64::from);
            if !values.iter().all(|v| v.is_finite()) || sigma == 0.0 {
                continue;
            }
            let [mu, sigma, mu_after, sigma_after] = values;
            s.designs += 1;
            s.sigma_fell += usize::from(sigma_after < sigma);
            s.relative_fell += usize::from(mu != 0.0 && mu_after != 0.0 && sigma_after / mu_after.abs() < sigma / mu.abs());
        }
        s
    }

    /// "Of the 40 chosen designs … σ fell on 12 (30 %), σ/|μ| on 20 (50 %)."; empty for none.
    pub fn sentence(&self) -> String {
        if self.designs == 0 {
            return String::new();
        }
        let share = |k: usize| 100.0 * k as f64 / self.designs as f64;
        format!(
            " Of the {} chosen designs (presets aside) σ fell on {} ({:.0} %), and σ/|μ| (σ against Q's scale, which grows \
             with training) on {} ({:.0} %).",
            self.designs,
            self.sigma_fell,
            share(self.sigma_fell),
            self.relative_fell,
            share(self.relative_fell)
        )
    }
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
             {fell} of {} designs ({share:.0} %), as the seed's Fig. 4.13.{}{} Runs: {}.",
            changes.len(),
            if all_zero { " Every σ is 0 (a deterministic source): nothing can fall." } else { "" },
            Shrinkage::of(method).sentence(),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figures::with_rewards;

    /// Against counts worked by hand: of three chosen designs, σ falls on the first only, σ/|μ|
    /// on the first and the second (σ grows 1 → 1.5 while |μ| grows 10 → 20); the preset and a
    /// design with σ = 0 before are left out.
    #[test]
    fn shrinkage_counts_sigma_and_sigma_over_mu_on_chosen_designs() {
        let mut run = with_rewards("a", |_| {}, &[1.0, 1.0, 1.0, 1.0, 1.0]);
        let set = [(10.0, 1.0, 10.0, 0.5), (10.0, 1.0, -20.0, 1.5), (10.0, 1.0, 5.0, 1.0), (10.0, 0.0, 10.0, 1.0)];
        for (d, (mu, sigma, mu_after, sigma_after)) in run.designs.iter_mut().zip([(1.0, 1.0, 1.0, 0.1)].into_iter().chain(set)) {
            (d.mu, d.sigma, d.mu_after, d.sigma_after) = (Some(mu), Some(sigma), Some(mu_after), Some(sigma_after));
        }
        let method =
            Method { env: coadapt_env::EnvKind::HalfCheetah, name: "a".into(), label: "a".into(), color: "#000", runs: vec![&run] };
        assert_eq!(Shrinkage::of(&method), Shrinkage { designs: 3, sigma_fell: 1, relative_fell: 2 });
        assert_eq!(
            Shrinkage::of(&method).sentence(),
            " Of the 3 chosen designs (presets aside) σ fell on 1 (33 %), and σ/|μ| (σ against Q's scale, which grows with training) on 2 (67 %)."
        );
    }
}
