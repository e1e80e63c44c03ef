//! Section 1 (reward per design evaluation and best so far, the seed's Fig. 4.9/4.10/6.9) and
//! section 2 (the summary table with bootstrap intervals over seeds).

use super::Ctx;
use crate::ReportError;
use crate::chart::{Chart, Dash, Shape};
use crate::group::Method;
use crate::load::RewardPick;
use crate::page::{Item, Table, num, slug};
use crate::stats::{BOOTSTRAP_SEED, Interval, RESAMPLES, area, bootstrap_mean_ci, designs_to_reach, mean_std_by_position, median};
use coadapt::DesignKind;
use coadapt::fidelity::spearman;
use coadapt_env::EnvKind;

/// Design counts at which the table reads the best-so-far curve (plus the last design).
const CHECKPOINTS: [usize; 2] = [10, 20];
/// Horizontal offset between the methods' points at one design (in designs).
const DODGE: f64 = 0.08;
/// The default threshold is this share of the median final best-so-far of all runs of a body.
const DEFAULT_THRESHOLD_SHARE: f64 = 0.8;

/// Section 1: per body, the reward of each design and the best-so-far curve.
pub fn figures(ctx: &Ctx<'_>) -> Result<Vec<Item>, ReportError> {
    let mut items = Vec::new();
    for env in &ctx.envs() {
        let methods = ctx.methods_of(env);
        items.push(Item::Figure(reward_per_design(ctx, env, &methods)?));
        items.push(Item::Figure(best_so_far_figure(ctx, env, &methods)?));
        items.extend(measures_table(env, &methods).map(Item::Table));
    }
    Ok(items)
}

/// The two measures of a design side by side, per method, over every design that has a robust
/// return: the best evaluation during its training (the seed's measure, a maximum of noisy
/// single episodes) and the mean of the deterministic episodes after it. None when no design
/// has a robust return (runs written before it, or `designs.robust_evals = 0`).
fn measures_table(env: &EnvKind, methods: &[&Method<'_>]) -> Option<Table> {
    let rows: Vec<Vec<String>> = methods
        .iter()
        .filter_map(|m| {
            let pairs: Vec<(f64, f64)> = m
                .runs
                .iter()
                .flat_map(|r| r.designs.iter())
                .map(|d| (RewardPick::Best.of(d), RewardPick::Robust.of(d)))
                .filter(|(b, r)| b.is_finite() && r.is_finite())
                .collect();
            if pairs.is_empty() {
                return None;
            }
            let (best, robust): (Vec<f64>, Vec<f64>) = pairs.iter().copied().unzip();
            let gap: Vec<f64> = pairs.iter().map(|(b, r)| b - r).collect();
            let mean = |v: &[f64]| num(v.iter().sum::<f64>() / v.len() as f64);
            let rho = spearman(&best, &robust).map_or("–".into(), |r| format!("{r:.2}"));
            Some(vec![m.label.clone(), pairs.len().to_string(), mean(&best), mean(&robust), mean(&gap), rho])
        })
        .collect();
    (!rows.is_empty()).then(|| Table {
        title: format!("Best vs robust return per design ({env})"),
        caption: "Per method, over every design with a robust return (all seeds pooled): the mean best evaluation return \
                  during the design's training (the seed's measure), the mean robust return (the mean of \
                  `designs.robust_evals` deterministic episodes after its last training episode, from the run's fixed reset \
                  seeds), their mean gap, and Spearman's rank correlation ρ between the two over the designs. A large gap or a \
                  low ρ says the best-of-episodes measure ranks designs by evaluation noise; `coadapt report --reward robust` \
                  draws every figure with the robust one."
            .into(),
        header: ["method", "designs", "mean best", "mean robust", "mean best − robust", "Spearman ρ"].map(String::from).to_vec(),
        rows,
    })
}

fn reward_per_design(ctx: &Ctx<'_>, env: &EnvKind, methods: &[&Method<'_>]) -> Result<crate::page::Figure, ReportError> {
    let pick = ctx.reward;
    let mut chart = Chart::new(format!("Reward per design evaluation ({env})"), 860.0, 420.0)
        .labels("design evaluation", format!("{} evaluation return of the design", pick.word()))
        .integer_x();
    for (k, m) in methods.iter().enumerate() {
        let stats = mean_std_by_position(&m.rewards(pick));
        let kinds = m.kinds();
        // Methods side by side around each design, so their error bars do not hide each other.
        let x = |i: usize| i as f64 + 1.0 + DODGE * (k as f64 - (methods.len() - 1) as f64 / 2.0);
        let point = |i: usize| [x(i), stats[i].map_or(f64::NAN, |(mean, _, _)| mean)];
        chart.error_bars(
            stats.iter().enumerate().filter_map(|(i, s)| s.map(|(mean, std, _)| [x(i), mean - std, mean + std])).collect(),
            m.color,
        );
        let last_preset = kinds.iter().rposition(|k| *k == DesignKind::Preset);
        let presets: Vec<usize> = (0..kinds.len()).filter(|&i| kinds[i] == DesignKind::Preset).collect();
        chart.line(presets.iter().map(|&i| point(i)).collect(), m.color, 2.0, Dash::Solid);
        chart.points(presets.iter().map(|&i| point(i)).collect(), m.color, Shape::Square, 3.5);
        // Each chosen kind is its own line, starting from the last preset (the seed's style).
        for (kind, dash, shape) in [(DesignKind::Exploit, Dash::Solid, Shape::Circle), (DesignKind::Explore, Dash::Dotted, Shape::Cross)] {
            let idx: Vec<usize> = last_preset.into_iter().chain((0..kinds.len()).filter(|&i| kinds[i] == kind)).collect();
            chart.line(idx.iter().map(|&i| point(i)).collect(), m.color, 2.0, dash);
            chart.points(idx.iter().filter(|&&i| kinds[i] == kind).map(|&i| point(i)).collect(), m.color, shape, 3.0);
        }
        chart.legend(format!("{} (n = {})", m.label, m.runs.len()), m.color, Dash::Solid, None);
    }
    chart.legend("presets", "#333", Dash::Solid, Some(Shape::Square));
    chart.legend("exploitation", "#333", Dash::Solid, Some(Shape::Circle));
    chart.legend("exploration", "#333", Dash::Dotted, Some(Shape::Cross));
    let caption = format!(
        "The {} evaluation return reached on each design, in the order the designs were evaluated; mean over seeds, \
         error bars ±1 std; the methods are drawn slightly apart at each design. Presets ■ first, then exploitation designs (● solid line) and exploration designs \
         (✕ dotted line), each line starting from the last preset, as in the seed's Fig. 4.9/4.10/6.9. A design's kind is \
         the one most seeds gave it. Runs: {}.",
        pick.word(),
        runs_by_method(methods)
    );
    ctx.out.chart(
        &format!("reward-per-design-{}", slug(env.name())),
        &chart.to_svg(),
        chart_title("Reward per design evaluation", env),
        caption,
    )
}

fn best_so_far_figure(ctx: &Ctx<'_>, env: &EnvKind, methods: &[&Method<'_>]) -> Result<crate::page::Figure, ReportError> {
    let mut chart = Chart::new(format!("Best so far ({env})"), 860.0, 420.0).labels("design evaluation", "best reward so far").integer_x();
    for m in methods {
        let curves = m.best_so_far(ctx.reward);
        let stats = mean_std_by_position(&curves);
        let rows = || stats.iter().enumerate().filter_map(|(i, s)| s.map(|s| (i as f64 + 1.0, s)));
        chart.band(rows().map(|(x, (mean, std, _))| [x, mean - std, mean + std]).collect(), m.color);
        chart.line(rows().map(|(x, (mean, _, _))| [x, mean]).collect(), m.color, 2.2, Dash::Solid);
        chart.legend(format!("{} (n = {})", m.label, m.runs.len()), m.color, Dash::Solid, None);
    }
    let caption = format!(
        "Best so far: the highest {} reward among the designs evaluated up to each design; mean over seeds, band ±1 std. \
         Runs: {}.",
        ctx.reward.word(),
        runs_by_method(methods)
    );
    ctx.out.chart(&format!("best-so-far-{}", slug(env.name())), &chart.to_svg(), chart_title("Best so far", env), caption)
}

fn chart_title(what: &str, env: &EnvKind) -> String {
    format!("{what} — {env}")
}

/// "method: run, run; method: …" for captions.
pub fn runs_by_method(methods: &[&Method<'_>]) -> String {
    methods.iter().map(|m| format!("{}: {}", m.label, m.run_labels())).collect::<Vec<_>>().join("; ")
}

/// Section 2: per body, one row per method.
pub fn summary_tables(ctx: &Ctx<'_>) -> Vec<Item> {
    ctx.envs().into_iter().map(|env| Item::Table(summary_table(ctx, &env))).collect()
}

/// The threshold of a body: the user's, or a share of the median final best-so-far of its runs.
pub fn threshold(ctx: &Ctx<'_>, env: &EnvKind) -> (f64, String) {
    if let Some(t) = ctx.opts.threshold {
        return (t, "given with --threshold".into());
    }
    let finals: Vec<f64> = ctx.methods_of(env).iter().flat_map(|m| m.best_so_far(ctx.reward)).filter_map(|c| c.last().copied()).collect();
    let t = median(&finals).map_or(f64::NAN, |m| DEFAULT_THRESHOLD_SHARE * m);
    (
        t,
        format!(
            "{:.0} % of the median final best-so-far of all {} runs; set it with --threshold",
            100.0 * DEFAULT_THRESHOLD_SHARE,
            finals.len()
        ),
    )
}

fn summary_table(ctx: &Ctx<'_>, env: &EnvKind) -> Table {
    let (threshold, why) = threshold(ctx, env);
    let mut header = vec!["method".to_string(), "complete runs".to_string()];
    header.extend(CHECKPOINTS.iter().map(|k| format!("best so far @{k}")));
    header.extend(["best so far @last".to_string(), "area under best so far".to_string(), format!("designs to reach {}", num(threshold))]);
    let rows = ctx.methods_of(env).iter().map(|m| summary_row(ctx, m, threshold)).collect();
    Table {
        title: format!("Summary — {env}"),
        caption: format!(
            "Mean over seeds with its 95 % percentile-bootstrap interval [lo, hi] ({RESAMPLES} resamples, fixed seed), and the \
             number of seeds n it rests on. Best so far @k: the highest {} reward among the first k designs (seeds that reached \
             k designs). @last: at the method's last design (its budget). Area: the sum of the best-so-far curve over all \
             designs, one unit per design (finished runs only). Designs to reach: the first design whose best so far is at \
             least the threshold {} ({why}), over the seeds that reached it. A percentile bootstrap cannot reach beyond the \
             seeds' own range, so with few seeds its interval is narrow: read n with it. Runs: {}.",
            ctx.reward.word(),
            num(threshold),
            runs_by_method(&ctx.methods_of(env))
        ),
        header,
        rows,
    }
}

fn summary_row(ctx: &Ctx<'_>, m: &Method<'_>, threshold: f64) -> Vec<String> {
    let curves = m.best_so_far(ctx.reward);
    let total = m.total_designs();
    let values = |measure: Measure| -> Vec<f64> { curves.iter().filter_map(|c| measure.of(c, total, threshold)).collect() };
    let mut row = vec![m.label.clone(), m.completeness()];
    row.extend(CHECKPOINTS.iter().map(|&k| if k <= total { cell(&values(Measure::At(k))) } else { format!("– (budget {total})") }));
    row.push(format!("{} (design {total})", cell(&values(Measure::Last))));
    row.push(cell(&values(Measure::Area)));
    let reached = values(Measure::DesignsToReach);
    let decided = curves.iter().filter(|c| c.len() >= total || designs_to_reach(c, threshold).is_some()).count();
    row.push(format!("{} (reached by {}/{decided})", cell(&reached), reached.len()));
    row
}

/// A number the summary reads off one run's best-so-far curve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Measure {
    /// The best so far after k designs.
    At(usize),
    /// The best so far at the budget's last design.
    Last,
    /// The area under the best-so-far curve (runs that finished their budget).
    Area,
    /// Designs until the best so far first reaches the threshold.
    DesignsToReach,
}

impl Measure {
    /// The measures of a budget of `total` designs: the checkpoints before its end, its end,
    /// the area and the designs to the threshold.
    pub fn of_budget(total: usize) -> Vec<Self> {
        let checkpoints = CHECKPOINTS.iter().filter(|&&k| k < total).map(|&k| Self::At(k));
        checkpoints.chain([Self::Last, Self::Area, Self::DesignsToReach]).collect()
    }

    /// Its column name.
    pub fn name(self, total: usize, threshold: f64) -> String {
        match self {
            Self::At(k) => format!("best so far @{k}"),
            Self::Last => format!("best so far @last ({total})"),
            Self::Area => "area under best so far".into(),
            Self::DesignsToReach => format!("designs to reach {}", num(threshold)),
        }
    }

    /// Its value on a run's best-so-far `curve` in a budget of `total` designs; `None` where
    /// the run has not got that far (or never reached the threshold).
    pub fn of(self, curve: &[f64], total: usize, threshold: f64) -> Option<f64> {
        match self {
            Self::At(k) => curve.get(k - 1).copied(),
            Self::Last => curve.get(total.max(1) - 1).copied(),
            Self::Area => (curve.len() >= total).then(|| area(&curve[..total])),
            Self::DesignsToReach => designs_to_reach(curve, threshold).map(|k| k as f64),
        }
    }
}

/// "mean [lo, hi] (n = k)", or "–" without values.
fn cell(values: &[f64]) -> String {
    match bootstrap_mean_ci(values, 0.95, RESAMPLES, BOOTSTRAP_SEED) {
        Some(Interval { mean, lo, hi, n }) => format!("{} [{}, {}] (n = {n})", num(mean), num(lo), num(hi)),
        None => "–".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figures::with_rewards;

    /// Best returns 1, 2, 3 (the first episode of each design) against robust returns 0.5,
    /// 2.5, 1.5: means 2 and 1.5, gap 0.5, ranks (1, 2, 3) vs (1, 3, 2) give ρ = 0.5. A design
    /// without a robust return is left out; a method with none has no row.
    #[test]
    fn the_measures_table_compares_best_and_robust_returns() {
        let mut run = with_rewards("a/0", |_| {}, &[1.0, 2.0, 3.0, 9.0]);
        for (d, robust) in run.designs.iter_mut().zip([Some(0.5), Some(2.5), Some(1.5), None]) {
            d.robust_return = robust;
        }
        let bare = with_rewards("b/0", |c| c.name = "other".into(), &[1.0, 2.0]);
        let method =
            |name: &str, r| Method { env: EnvKind::HalfCheetah, name: name.into(), label: name.into(), color: "#000", runs: vec![r] };
        let (a, b) = (method("baseline", &run), method("other", &bare));
        let table = measures_table(&EnvKind::HalfCheetah, &[&a, &b]).unwrap();
        assert_eq!(table.rows, [["baseline", "3", &num(2.0), &num(1.5), &num(0.5), "0.50"].map(String::from)]);
        assert!(measures_table(&EnvKind::HalfCheetah, &[&b]).is_none());
    }
}
