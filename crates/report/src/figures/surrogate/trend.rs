//! How far the panel ρ is from useful: its trend against the training data behind each
//! snapshot, and the data at which that trend would reach ρ = 0.8 (issue 28's yardstick of a
//! surrogate worth searching). A design search that never beats random is explained by a ρ
//! that is low; this says how much more data would be needed, on the trend seen, for it not
//! to be.

use super::sources;
use crate::group::Method;
use crate::load::{RunData, SurrogateAnalysis};
use crate::page::Table;
use crate::stats::{BOOTSTRAP_SEED, RESAMPLES, fit_line, mean_std, quantile_nearest};
use coadapt::DesignKind;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The panel ρ the trend is extrapolated to.
pub const RHO_TARGET: f64 = 0.8;

/// One run's panel ρ (all 40 designs, against the zero-shot discounted value) of `source`, as
/// (ln of the training episodes behind the snapshot, ρ), in snapshot order. The episodes are
/// the analysis's own record of the snapshot, not a sum over `designs.csv`, whose damaged rows
/// the loader skips.
fn points(a: &SurrogateAnalysis, source: &str) -> Vec<(f64, f64)> {
    a.summary
        .iter()
        .filter(|r| r.group == "all" && r.source == source)
        .filter_map(|r| Some(((r.global_episode as f64).ln(), r.rho_discounted?)).filter(|&(x, _)| x.is_finite()))
        .collect()
}

/// ρ = a + b · ln(episodes) fitted to the points of some runs pooled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trend {
    /// a.
    pub intercept: f64,
    /// b.
    pub slope: f64,
}

impl Trend {
    /// The least-squares line through `points` (`None` with fewer than two distinct x).
    pub fn fit(points: &[(f64, f64)]) -> Option<Self> {
        fit_line(points).map(|(intercept, slope)| Self { intercept, slope })
    }

    /// The gain of ρ per doubling of the training episodes.
    pub fn per_doubling(&self) -> f64 {
        self.slope * std::f64::consts::LN_2
    }

    /// The training episodes at which the line reaches [`RHO_TARGET`]; +∞ where ρ does not
    /// rise with data, and [`f64::MAX`] where it rises too slowly for the count to be a
    /// number (so that it still sorts below "never").
    pub fn episodes_to_target(&self) -> f64 {
        match self.slope > 0.0 {
            true => ((RHO_TARGET - self.intercept) / self.slope).exp().min(f64::MAX),
            false => f64::INFINITY,
        }
    }
}

/// The trend over a method's runs with its percentile-bootstrap interval, the runs resampled
/// (the snapshots of one run are not independent of each other).
#[derive(Clone, Debug, PartialEq)]
pub struct TrendCi {
    /// The fit to every run's points.
    pub trend: Trend,
    /// 95 % interval of [`Trend::per_doubling`].
    pub per_doubling: (f64, f64),
    /// 95 % interval of [`Trend::episodes_to_target`] (+∞ at the top when more than 2.5 % of
    /// the resamples had ρ not rising).
    pub episodes: (f64, f64),
    /// The resamples the intervals rest on: those with two distinct x to fit a line to.
    pub fitted: usize,
}

impl TrendCi {
    /// The fit and its bootstrap over `runs`, each run's points apart; `None` without two
    /// distinct x among them (or in any resample).
    pub fn of(runs: &[Vec<(f64, f64)>]) -> Option<Self> {
        let trend = Trend::fit(&runs.concat())?;
        let mut rng = ChaCha8Rng::seed_from_u64(BOOTSTRAP_SEED);
        let (mut slopes, mut episodes) = (Vec::with_capacity(RESAMPLES), Vec::with_capacity(RESAMPLES));
        for _ in 0..RESAMPLES {
            let sample: Vec<(f64, f64)> = (0..runs.len()).flat_map(|_| runs[rng.random_range(0..runs.len())].iter().copied()).collect();
            // A resample of one run's repeats may have a single x: it says nothing of a slope.
            if let Some(t) = Trend::fit(&sample) {
                slopes.push(t.per_doubling());
                episodes.push(t.episodes_to_target());
            }
        }
        if slopes.is_empty() {
            return None;
        }
        slopes.sort_by(f64::total_cmp);
        episodes.sort_by(f64::total_cmp);
        let ci = |v: &[f64]| (quantile_nearest(v, 0.025), quantile_nearest(v, 0.975));
        Some(Self { trend, per_doubling: ci(&slopes), episodes: ci(&episodes), fitted: slopes.len() })
    }
}

/// How a method's training episodes add up to designs: its presets' episodes, and the mean
/// episodes of a chosen design, over its finished runs (an unfinished run's last design is
/// still short of its budget).
struct Budgets {
    presets: f64,
    preset_episodes: f64,
    per_chosen: f64,
}

impl Budgets {
    fn of(m: &Method<'_>) -> Option<Self> {
        let finished: Vec<&RunData> = m.runs.iter().copied().filter(|r| r.is_complete()).collect();
        let mean_of = |f: &dyn Fn(&RunData) -> f64| mean_std(&finished.iter().map(|r| f(r)).collect::<Vec<_>>()).map(|(mean, _)| mean);
        let episodes = |r: &RunData, preset: bool| {
            r.designs.iter().filter(|d| (d.kind == DesignKind::Preset) == preset).map(|d| d.returns.len() as f64).collect::<Vec<_>>()
        };
        Some(Self {
            presets: mean_of(&|r| episodes(r, true).len() as f64)?,
            preset_episodes: mean_of(&|r| episodes(r, true).iter().sum())?,
            per_chosen: mean_std(&finished.iter().flat_map(|r| episodes(r, false)).collect::<Vec<_>>())?.0,
        })
    }

    /// The designs whose training would have taken `episodes` episodes.
    fn designs(&self, episodes: f64) -> f64 {
        self.presets + ((episodes - self.preset_episodes) / self.per_chosen).max(0.0).ceil()
    }
}

/// A count that may be far past the data: whole, and in powers of ten from a million on.
fn count(v: f64) -> String {
    match v >= 1e6 {
        true => format!("{v:.1e}"),
        false => format!("{v:.0}"),
    }
}

/// Episodes as a cell, with the designs they make for the method.
fn episodes_cell(episodes: f64, budgets: &Budgets) -> String {
    if episodes == f64::INFINITY {
        "never (ρ does not rise)".into()
    } else if episodes == f64::MAX {
        format!("beyond {} (ρ rises too slowly to count)", count(f64::MAX))
    } else {
        format!("{} (≈ {} designs)", count(episodes), count(budgets.designs(episodes)))
    }
}

/// The fewest runs a bootstrap over runs gives an interval for: two runs have only three
/// distinct resamples.
const MIN_RUNS_FOR_INTERVAL: usize = 3;

/// The intervals' cells of a trend over `runs` runs: the slope's (appended to the slope) and
/// the episodes'; none from fewer than [`MIN_RUNS_FOR_INTERVAL`] runs.
fn interval_cells(ci: &TrendCi, runs: usize, budgets: &Budgets) -> (String, String) {
    if runs < MIN_RUNS_FOR_INTERVAL {
        return (String::new(), format!("– ({runs} run{})", if runs == 1 { "" } else { "s" }));
    }
    let fitted = match ci.fitted < RESAMPLES {
        true => format!(" ({} of {RESAMPLES} resamples had a line to fit)", ci.fitted),
        false => String::new(),
    };
    (
        format!(" [{:+.3}, {:+.3}]", ci.per_doubling.0, ci.per_doubling.1),
        format!("{} – {}{fitted}", episodes_cell(ci.episodes.0, budgets), episodes_cell(ci.episodes.1, budgets)),
    )
}

/// Per method and surrogate: the panel ρ at the first and last analysed snapshot, its trend
/// per doubling of the training data, and the data at which the trend reaches [`RHO_TARGET`].
pub fn table(methods: &[Method<'_>]) -> Option<Table> {
    let mut rows = Vec::new();
    for m in methods {
        let analysed: Vec<&SurrogateAnalysis> =
            m.runs.iter().filter_map(|r| r.surrogate.as_ref().filter(|a| !a.summary.is_empty())).collect();
        let Some(budgets) = Budgets::of(m) else { continue };
        for source in sources(analysed.iter().copied()) {
            let runs: Vec<Vec<(f64, f64)>> = analysed.iter().map(|a| points(a, source)).filter(|p| !p.is_empty()).collect();
            let Some(ci) = TrendCi::of(&runs) else { continue };
            let mean_rho = |rhos: Vec<f64>| mean_std(&rhos).map(|(mean, _)| mean);
            let first = mean_rho(runs.iter().filter_map(|p| p.first()).map(|p| p.1).collect());
            let last = mean_rho(runs.iter().filter_map(|p| p.last()).map(|p| p.1).collect());
            let (slope_ci, episodes_ci) = interval_cells(&ci, runs.len(), &budgets);
            rows.push(vec![
                m.label.clone(),
                source.to_string(),
                runs.len().to_string(),
                first.map_or("–".into(), |r| format!("{r:+.2}")),
                last.map_or("–".into(), |r| format!("{r:+.2}")),
                format!("{:+.3}{slope_ci}", ci.trend.per_doubling()),
                episodes_cell(ci.trend.episodes_to_target(), &budgets),
                episodes_ci,
            ]);
        }
    }
    (!rows.is_empty()).then(|| Table {
        title: format!("Panel ρ against the training data behind it, and the data for ρ = {RHO_TARGET}"),
        caption: format!(
            "Per method and surrogate, over its runs analysed with `coadapt analyze surrogate`: the held-out panel's \
             Spearman ρ (all 40 designs, μ against π_pop's zero-shot discounted value) averaged over the runs at their \
             first and last analysed snapshot; then the line ρ = a + b·ln(E) fitted to every snapshot of every run, E the \
             training episodes of the designs before the snapshot (presets included), so that runs of other per-design \
             budgets add points along the same axis. Its gain per doubling of E, and the E at which it reaches \
             ρ = {RHO_TARGET}, in designs of the method's budget (its presets, then its mean episodes per chosen design \
             over its finished runs). Intervals: 95 % percentile bootstrap over the runs ({RESAMPLES} resamples, fixed \
             seed; from {MIN_RUNS_FOR_INTERVAL} runs on); an end is \"never\" where more than 2.5 % of the resamples \
             (the upper end) or more than 97.5 % (the lower) gave a line that does not rise. A line in ln E is an \
             assumption (ρ cannot pass 1, so it bends before then): read E as an order of magnitude, far past the data \
             it is extrapolated from."
        ),
        header: ["method", "surrogate", "runs", "ρ first", "ρ last", "ρ per doubling of E", "E for ρ = 0.8", "95 % interval of E"]
            .map(String::from)
            .to_vec(),
        rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figures::with_rewards;
    use crate::load::SurrogateSummaryRow;

    /// A finished run (3 designs of 2 episodes in `designs.csv`) whose analysis gives ρ = ln(E)/10
    /// at snapshots 1 to 3 behind E = 20, 40 and 80 episodes: E its own, not designs.csv's sum.
    fn analysed(seed: u64) -> RunData {
        let mut run = with_rewards(&format!("m/seed-{seed}"), |c| c.seed = seed, &[1.0, 2.0, 3.0]);
        let row = |(k, episodes): (usize, u64)| SurrogateSummaryRow {
            snapshot: k + 1,
            global_episode: episodes,
            source: "deterministic-q".into(),
            group: "all".into(),
            n: 40,
            rho_discounted: Some((episodes as f64).ln() / 10.0),
            rho_return: None,
            mean_error: 0.0,
            mean_abs_error: 0.0,
        };
        let summary = [20, 40, 80].into_iter().enumerate().map(row).collect();
        run.surrogate = Some(SurrogateAnalysis { summary, ..Default::default() });
        run
    }

    /// Bug: the trend summed each snapshot's E from `designs.csv` (here 2, 4, 6 episodes, and a
    /// damaged row would have been skipped), not the analysis's `global_episode` (20, 40, 80):
    /// the gain per doubling is ln 2 / 10 only on the analysis's E.
    #[test]
    fn the_trend_reads_each_snapshots_episodes_from_the_analysis() {
        let runs: Vec<RunData> = (0..3).map(analysed).collect();
        let table = table(&crate::group::methods(&runs)).unwrap();
        assert_eq!(table.rows.len(), 1, "{:?}", table.rows);
        assert!(table.rows[0][5].starts_with(&format!("{:+.3} [", std::f64::consts::LN_2 / 10.0)), "{:?}", table.rows[0]);
    }

    /// Two runs have only three distinct resamples: the table gives no interval from fewer
    /// than three runs.
    #[test]
    fn fewer_than_three_runs_get_no_interval() {
        let runs: Vec<RunData> = (0..2).map(analysed).collect();
        let table = table(&crate::group::methods(&runs)).unwrap();
        assert_eq!(table.rows[0][7], "– (2 runs)");
        assert!(!table.rows[0][5].contains('['), "{:?}", table.rows[0]);
    }

    /// Bug: a rising ρ too slow for `exp` (ρ = 0.2 + 0.0008·ln E reaches 0.8 at E = e⁷⁵⁰) read
    /// "never (ρ does not rise)" beside its positive gain per doubling.
    #[test]
    fn a_rho_that_rises_too_slowly_to_count_is_not_never() {
        let slow = Trend { intercept: 0.2, slope: 0.0008 };
        assert_eq!(slow.episodes_to_target(), f64::MAX);
        assert!(slow.episodes_to_target() < Trend { intercept: 0.2, slope: -0.1 }.episodes_to_target());
        let budgets = Budgets { presets: 5.0, preset_episodes: 100.0, per_chosen: 32.0 };
        assert!(episodes_cell(slow.episodes_to_target(), &budgets).starts_with("beyond 1.8e308"), "{}", episodes_cell(f64::MAX, &budgets));
        assert_eq!(episodes_cell(f64::INFINITY, &budgets), "never (ρ does not rise)");
    }

    /// Points on ρ = −0.4 + 0.1·ln E (noise of ±0.02 alternating): the fit finds the line, and
    /// ρ = 0.8 at E = e¹² ≈ 162 755 episodes.
    #[test]
    fn a_rising_rho_reaches_the_target_where_its_line_does() {
        let runs: Vec<Vec<(f64, f64)>> = (0..5)
            .map(|run| {
                (1..=15)
                    .map(|k| {
                        ((20.0 * k as f64).ln(), -0.4 + 0.1 * (20.0 * k as f64).ln() + 0.02 * if (k + run) % 2 == 0 { 1.0 } else { -1.0 })
                    })
                    .collect()
            })
            .collect();
        let ci = TrendCi::of(&runs).unwrap();
        assert!((ci.trend.slope - 0.1).abs() < 0.01, "{ci:?}");
        let target = 12f64.exp();
        assert!((ci.trend.episodes_to_target() / target - 1.0).abs() < 0.3, "{ci:?}");
        assert!(ci.episodes.0 <= ci.trend.episodes_to_target() && ci.trend.episodes_to_target() <= ci.episodes.1, "{ci:?}");
        assert!(ci.per_doubling.0 > 0.0, "every resample rises: {ci:?}");
    }

    /// A ρ that does not rise with data never reaches the target, and neither does the top of
    /// its interval when runs disagree on the sign.
    #[test]
    fn a_flat_or_falling_rho_never_reaches_the_target() {
        let falling = Trend::fit(&[(1.0, 0.3), (2.0, 0.2), (3.0, 0.1)]).unwrap();
        assert_eq!(falling.episodes_to_target(), f64::INFINITY);
        let up: Vec<(f64, f64)> = (1..=10).map(|k| (k as f64, 0.05 * k as f64)).collect();
        let down: Vec<(f64, f64)> = (1..=10).map(|k| (k as f64, 0.5 - 0.05 * k as f64)).collect();
        let ci = TrendCi::of(&[up, down]).unwrap();
        assert!(ci.per_doubling.0 < 0.0 && ci.per_doubling.1 > 0.0, "{ci:?}");
        assert_eq!(ci.episodes.1, f64::INFINITY, "{ci:?}");
    }

    /// The designs of a budget: presets first, then whole chosen designs.
    #[test]
    fn episodes_add_up_to_designs_of_the_budget() {
        let b = Budgets { presets: 5.0, preset_episodes: 100.0, per_chosen: 32.0 };
        assert_eq!(b.designs(50.0), 5.0);
        assert_eq!(b.designs(100.0), 5.0);
        assert_eq!(b.designs(101.0), 6.0);
        assert_eq!(b.designs(100.0 + 10.0 * 32.0), 15.0);
    }
}
