//! Section 2's lead table: each method against the baseline seed by seed. The methods of a
//! seed share its presets bit for bit, so the difference of two runs of one seed removes the
//! seed's own luck from the comparison (paired statistics).

use super::Ctx;
use super::rewards::{Measure, threshold};
use crate::group::Method;
use crate::page::{Item, Table, num};
use crate::stats::{BOOTSTRAP_SEED, RESAMPLES, bootstrap_mean_ci, mean_std, seeds_for_half_width, sign_test};
use coadapt_env::EnvKind;

/// The name of the method the others are compared with, unless `--baseline` names another.
pub const DEFAULT_BASELINE: &str = "baseline";

/// The half-width the seed count is sized for, as a share of the baseline's mean at the last design.
const HALF_WIDTH_SHARE: f64 = 0.1;

/// Per body with a baseline and another method: one row per other method.
pub fn tables(ctx: &Ctx<'_>) -> Vec<Item> {
    ctx.envs().into_iter().filter_map(|env| table(ctx, &env)).map(Item::Table).collect()
}

/// The baseline of `env`'s methods: the one named by `--baseline` (or `baseline`).
fn baseline<'m, 'a>(ctx: &Ctx<'a>, methods: &[&'m Method<'a>]) -> Option<&'m Method<'a>> {
    let name = ctx.opts.baseline.as_deref().unwrap_or(DEFAULT_BASELINE);
    methods.iter().copied().find(|m| m.name == name)
}

fn table(ctx: &Ctx<'_>, env: &EnvKind) -> Option<Table> {
    let methods = ctx.methods_of(env);
    let base = baseline(ctx, &methods)?;
    let others: Vec<&Method<'_>> = methods.iter().copied().filter(|m| m.name != base.name).collect();
    if others.is_empty() {
        return None;
    }
    let (threshold, why) = threshold(ctx, env);
    let total = base.total_designs();
    let measures = Measure::of_budget(total);
    let mut header = vec![format!("method − {}", base.label), "paired seeds".to_string()];
    header.extend(measures.iter().map(|m| format!("Δ {}", m.name(total, threshold))));
    header.push(format!("seeds for a ±{:.0} % CI (@last)", 100.0 * HALF_WIDTH_SHARE));
    let rows = others.iter().map(|m| row(ctx, base, m, &measures, total, threshold)).collect();
    Some(Table {
        title: format!("Paired differences to {} — {env}", base.label),
        caption: format!(
            "Each cell: the mean over seeds of (method − {base}) on the same seed, its 95 % percentile-bootstrap interval \
             [lo, hi] ({RESAMPLES} resamples, fixed seed) and the number of paired seeds n; then the sign test: seeds where \
             the method was ahead (+) and behind (−), ties left out, with the exact two-sided p-value. For designs to reach \
             the threshold {} ({why}), a negative difference means the method got there sooner (seeds where both did). \
             Seeds for ±{:.0} %: how many paired seeds would give a 95 % t interval of the best-so-far difference at the \
             last design no wider than ±{:.0} % of {base}'s mean there, from the spread of these differences.",
            num(threshold),
            100.0 * HALF_WIDTH_SHARE,
            100.0 * HALF_WIDTH_SHARE,
            base = base.label,
        ),
        header,
        rows,
    })
}

fn row(ctx: &Ctx<'_>, base: &Method<'_>, m: &Method<'_>, measures: &[Measure], total: usize, threshold: f64) -> Vec<String> {
    let pick = ctx.reward;
    let (base_curves, curves) = (base.best_so_far_by_seed(pick), m.best_so_far_by_seed(pick));
    let pairs: Vec<(&[f64], &[f64])> = curves
        .iter()
        .filter_map(|(seed, c)| base_curves.iter().find(|(s, _)| s == seed).map(|(_, b)| (c.as_slice(), b.as_slice())))
        .collect();
    let diffs = |measure: Measure| -> Vec<f64> {
        pairs.iter().filter_map(|(c, b)| Some(measure.of(c, total, threshold)? - measure.of(b, total, threshold)?)).collect()
    };
    let mut cells = vec![m.label.clone(), pairs.len().to_string()];
    cells.extend(measures.iter().map(|&measure| paired_cell(&diffs(measure))));
    let base_last: Vec<f64> = base_curves.iter().filter_map(|(_, b)| Measure::Last.of(b, total, threshold)).collect();
    cells.push(seeds_needed(&diffs(Measure::Last), &base_last));
    cells
}

/// "Δ [lo, hi] (n = k); a+ / b−, p = x", or "–" without pairs.
fn paired_cell(diffs: &[f64]) -> String {
    let Some(ci) = bootstrap_mean_ci(diffs, 0.95, RESAMPLES, BOOTSTRAP_SEED) else { return "–".into() };
    let test = match sign_test(diffs) {
        Some(t) => format!("{}+ / {}−, p = {:.2}", t.wins, t.losses, t.p),
        None => "all tied".into(),
    };
    format!("{} [{}, {}] (n = {}); {test}", num(ci.mean), num(ci.lo), num(ci.hi), ci.n)
}

/// Seeds for the target half-width, from the spread of the paired differences at the last design.
fn seeds_needed(diffs: &[f64], base_last: &[f64]) -> String {
    let (Some((_, sd)), Some((base_mean, _))) = (mean_std(diffs), mean_std(base_last)) else { return "–".into() };
    if diffs.len() < 2 {
        return "– (one pair)".into();
    }
    let target = HALF_WIDTH_SHARE * base_mean.abs();
    match seeds_for_half_width(sd, target) {
        Some(n) => format!("{n} (sd of Δ {}, target ±{})", num(sd), num(target)),
        None => format!("more than {} (sd of Δ {})", crate::stats::MAX_SEEDS, num(sd)),
    }
}
