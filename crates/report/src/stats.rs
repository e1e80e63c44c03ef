//! Statistics over seeds: mean ± std, percentile-bootstrap confidence intervals (deterministic),
//! best-so-far curves and what the summary table reads off them.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Resamples of every bootstrap in the report.
pub const RESAMPLES: usize = 10_000;
/// Seed of every bootstrap in the report: the same runs give the same intervals.
pub const BOOTSTRAP_SEED: u64 = 0x5eed;

/// The least-squares line y = a + b·x through the finite points, as (a, b); `None` without two
/// distinct x.
pub fn fit_line(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let finite: Vec<(f64, f64)> = points.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
    let n = finite.len() as f64;
    let (mx, my) = (finite.iter().map(|p| p.0).sum::<f64>() / n, finite.iter().map(|p| p.1).sum::<f64>() / n);
    let sxx: f64 = finite.iter().map(|(x, _)| (x - mx).powi(2)).sum();
    let sxy: f64 = finite.iter().map(|(x, y)| (x - mx) * (y - my)).sum();
    // Distinct x give sxx > 0 by far more than rounding; equal ones give exactly 0.
    (sxx > 0.0).then(|| (my - sxy / sxx * mx, sxy / sxx))
}

/// Mean and sample standard deviation (n − 1; 0 for one value) of the finite values.
pub fn mean_std(values: &[f64]) -> Option<(f64, f64)> {
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    let n = finite.len();
    if n == 0 {
        return None;
    }
    let mean = finite.iter().sum::<f64>() / n as f64;
    let var = if n > 1 { finite.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64 } else { 0.0 };
    Some((mean, var.sqrt()))
}

/// A mean with its confidence interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// Mean of the values.
    pub mean: f64,
    /// Lower end of the interval.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// How many values (seeds) it rests on.
    pub n: usize,
}

/// Percentile bootstrap of the mean: `resamples` resamples with replacement drawn from a
/// ChaCha8 stream seeded with `seed`, the interval between the (1 − level)/2 and (1 + level)/2
/// quantiles of their means. Non-finite values are left out; `None` when none is left.
pub fn bootstrap_mean_ci(values: &[f64], level: f64, resamples: usize, seed: u64) -> Option<Interval> {
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    let n = finite.len();
    let (mean, _) = mean_std(&finite)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut means: Vec<f64> =
        (0..resamples.max(1)).map(|_| (0..n).map(|_| finite[rng.random_range(0..n)]).sum::<f64>() / n as f64).collect();
    means.sort_by(f64::total_cmp);
    let tail = (1.0 - level) / 2.0;
    Some(Interval { mean, lo: quantile(&means, tail), hi: quantile(&means, 1.0 - tail), n })
}

/// Nearest-rank quantile of sorted values: one of them, so that +∞ among them stays +∞ (where
/// interpolating would give NaN).
pub fn quantile_nearest(sorted: &[f64], q: f64) -> f64 {
    sorted[(q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64).round() as usize]
}

/// Linear-interpolation quantile of sorted values (numpy's default).
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let (i, frac) = (pos.floor() as usize, pos.fract());
    match sorted.get(i + 1) {
        Some(next) => sorted[i] + frac * (next - sorted[i]),
        None => sorted[i],
    }
}

/// Running maximum, skipping non-finite values (NaN until the first finite one).
pub fn best_so_far(rewards: &[f64]) -> Vec<f64> {
    let mut best = f64::NAN;
    rewards
        .iter()
        .map(|&r| {
            if r.is_finite() && (best.is_nan() || r > best) {
                best = r;
            }
            best
        })
        .collect()
}

/// Area under a best-so-far curve with one unit of width per design (the sum of its values):
/// larger means good designs were found earlier and kept.
pub fn area(curve: &[f64]) -> f64 {
    curve.iter().filter(|v| v.is_finite()).sum()
}

/// Number of designs (1-based) until the curve first reaches `threshold`; `None` if never.
pub fn designs_to_reach(curve: &[f64], threshold: f64) -> Option<usize> {
    curve.iter().position(|&v| v >= threshold).map(|i| i + 1)
}

/// Mean ± std over runs at each position, using the runs that reach that position.
pub fn mean_std_by_position(series: &[Vec<f64>]) -> Vec<Option<(f64, f64, usize)>> {
    let len = series.iter().map(Vec::len).max().unwrap_or(0);
    (0..len)
        .map(|i| {
            let at: Vec<f64> = series.iter().filter_map(|s| s.get(i).copied()).filter(|v| v.is_finite()).collect();
            mean_std(&at).map(|(m, s)| (m, s, at.len()))
        })
        .collect()
}

/// Bins of a histogram: `(left edge, right edge, count)`, `bins` of equal width over the
/// range of the values (one bin of width 1 around a constant).
pub fn histogram(values: &[f64], lo: f64, hi: f64, bins: usize) -> Vec<(f64, f64, usize)> {
    let (lo, hi) = if hi > lo { (lo, hi) } else { (lo - 0.5, lo + 0.5) };
    let width = (hi - lo) / bins as f64;
    let mut counts = vec![0usize; bins];
    for v in values.iter().filter(|v| v.is_finite()) {
        let b = (((v - lo) / width).floor() as isize).clamp(0, bins as isize - 1) as usize;
        counts[b] += 1;
    }
    counts.into_iter().enumerate().map(|(i, c)| (lo + i as f64 * width, lo + (i + 1) as f64 * width, c)).collect()
}

/// Smallest and largest finite value.
pub fn finite_range(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values.into_iter().filter(|v| v.is_finite()).fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// Median of the finite values.
pub fn median(values: &[f64]) -> Option<f64> {
    let mut finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if finite.is_empty() {
        return None;
    }
    finite.sort_by(f64::total_cmp);
    Some(quantile(&finite, 0.5))
}

/// Two-sided exact sign test of paired differences: the probability, if each nonzero
/// difference were positive or negative with equal chance, of a split at least as uneven as
/// the one seen. Zero and non-finite differences are left out; `None` when none is left.
pub fn sign_test(diffs: &[f64]) -> Option<SignTest> {
    let wins = diffs.iter().filter(|d| d.is_finite() && **d > 0.0).count();
    let losses = diffs.iter().filter(|d| d.is_finite() && **d < 0.0).count();
    let n = wins + losses;
    if n == 0 {
        return None;
    }
    // P(X <= k) for X ~ Binomial(n, 1/2), k the smaller side, doubled; one term at a time so
    // that no factorial overflows.
    let mut term = 0.5f64.powi(n as i32);
    let mut tail = term;
    for i in 0..wins.min(losses) {
        term *= (n - i) as f64 / (i + 1) as f64;
        tail += term;
    }
    Some(SignTest { wins, losses, p: (2.0 * tail).min(1.0) })
}

/// The result of [`sign_test`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SignTest {
    /// Positive differences.
    pub wins: usize,
    /// Negative differences.
    pub losses: usize,
    /// Two-sided p-value.
    pub p: f64,
}

/// The 97.5 % quantile of Student's t with `dof` degrees of freedom (a 95 % two-sided
/// interval): tabulated up to 10, then the Cornish–Fisher expansion (error < 1e-3 there).
pub fn t_975(dof: usize) -> f64 {
    const Z: f64 = 1.959_963_984_540_054;
    const TABLE: [f64; 10] =
        [12.706_205, 4.302_653, 3.182_446, 2.776_445, 2.570_582, 2.446_912, 2.364_624, 2.306_004, 2.262_157, 2.228_139];
    match dof {
        0 => f64::INFINITY,
        1..=10 => TABLE[dof - 1],
        _ => {
            let v = dof as f64;
            let (z3, z5, z7) = (Z.powi(3), Z.powi(5), Z.powi(7));
            Z + (z3 + Z) / (4.0 * v)
                + (5.0 * z5 + 16.0 * z3 + 3.0 * Z) / (96.0 * v * v)
                + (3.0 * z7 + 19.0 * z5 + 17.0 * z3 - 15.0 * Z) / (384.0 * v.powi(3))
        }
    }
}

/// Most seeds [`seeds_for_half_width`] looks at.
pub const MAX_SEEDS: usize = 100_000;

/// The fewest seeds (at least 2) whose t interval of a mean, t_975(n − 1) · sd / √n, is at
/// most `half_width` for values of standard deviation `sd`; `None` past [`MAX_SEEDS`].
pub fn seeds_for_half_width(sd: f64, half_width: f64) -> Option<usize> {
    (2..=MAX_SEEDS).find(|&n| t_975(n - 1) * sd / (n as f64).sqrt() <= half_width)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The line through points on y = 2 − 0.5x, and none through points of one x.
    #[test]
    fn a_line_is_fitted_through_distinct_x_only() {
        let (a, b) = fit_line(&[(0.0, 2.0), (2.0, 1.0), (4.0, 0.0), (f64::NAN, 7.0)]).unwrap();
        assert!((a - 2.0).abs() < 1e-12 && (b + 0.5).abs() < 1e-12, "{a} {b}");
        assert_eq!(fit_line(&[(1.0, 2.0), (1.0, 3.0)]), None);
        assert_eq!(quantile_nearest(&[1.0, 2.0, f64::INFINITY], 0.975), f64::INFINITY);
    }

    /// 40 spread-out paired differences (mean 12.69, sd 21.31; 27 positive, 13 negative), not a
    /// constant shift, whose bootstrap interval would collapse to a point. Against values that
    /// scipy 1.17.1 computes from the same numbers (the expression below, evaluated in float64
    /// by numpy): `d.mean()`, `d.std(ddof=1)`, `stats.binomtest(27, 40, 0.5).pvalue` and
    /// `stats.t.ppf(0.975, 39)` with the interval mean ± t·sd/√40. The percentile bootstrap of
    /// the mean is a z interval of the plug-in sd, √(39/40)·1.96/2.02 ≈ 0.96 of the t interval's
    /// width, plus its resampling noise: each end within 10 % of the t half-width of scipy's.
    #[test]
    fn paired_statistics_on_spread_out_differences_match_scipy() {
        let d: Vec<f64> = (0..40i64).map(|i| ((i * 37) % 41 - 17) as f64 * 1.7 + (i % 7) as f64 * 3.1 - 2.0).collect();
        let (mean, sd) = mean_std(&d).unwrap();
        assert!((mean - 12.6925).abs() < 1e-12 && (sd - 21.305_944_608_043_68).abs() < 1e-9, "{mean} {sd}");
        let sign = sign_test(&d).unwrap();
        assert_eq!((sign.wins, sign.losses), (27, 13));
        assert!((sign.p - 0.038_477_308_284_200_26).abs() < 1e-12, "{sign:?}");
        assert!((t_975(39) - 2.022_690_920_036_761).abs() < 1e-3, "{}", t_975(39));
        let half = t_975(39) * sd / 40f64.sqrt();
        let (scipy_lo, scipy_hi) = (5.878_528_342_115_684, 19.506_471_657_884_32);
        assert!(
            (mean - half - scipy_lo).abs() < 1e-2 && (mean + half - scipy_hi).abs() < 1e-2,
            "t interval {} .. {}",
            mean - half,
            mean + half
        );
        let boot = bootstrap_mean_ci(&d, 0.95, RESAMPLES, BOOTSTRAP_SEED).unwrap();
        let scipy_half = (scipy_hi - scipy_lo) / 2.0;
        assert!(
            (boot.lo - scipy_lo).abs() < 0.1 * scipy_half && (boot.hi - scipy_hi).abs() < 0.1 * scipy_half,
            "bootstrap {:.3} .. {:.3} against t {scipy_lo:.3} .. {scipy_hi:.3}",
            boot.lo,
            boot.hi
        );
    }

    /// Binomial(5, 1/2): P(X <= 1) = 6/32, so a 4–1 split has two-sided p = 12/32; 5–0 has
    /// 2/32; ties and NaN are left out.
    #[test]
    fn sign_test_is_the_exact_binomial_tail() {
        let t = sign_test(&[1.0, 2.0, -1.0, 3.0, 0.5, 0.0, f64::NAN]).unwrap();
        assert_eq!((t.wins, t.losses), (4, 1));
        assert!((t.p - 12.0 / 32.0).abs() < 1e-12, "{t:?}");
        assert!((sign_test(&[1.0; 5]).unwrap().p - 2.0 / 32.0).abs() < 1e-12);
        assert_eq!(sign_test(&[2.0, -2.0]).unwrap().p, 1.0);
        assert_eq!(sign_test(&[0.0]), None);
    }

    /// Against tabulated quantiles of Student's t.
    #[test]
    fn t_quantiles_match_the_tables() {
        for (dof, t) in [(1, 12.706), (3, 3.182), (9, 2.262), (11, 2.201), (15, 2.131), (29, 2.045), (1000, 1.962)] {
            assert!((t_975(dof) - t).abs() < 2e-3, "dof {dof}: {} vs {t}", t_975(dof));
        }
    }

    /// sd = 1, half-width 1: n = 7 gives 2.447 / √7 = 0.925 <= 1 while n = 6 gives
    /// 2.571 / √6 = 1.05.
    #[test]
    fn seeds_for_a_half_width() {
        assert_eq!(seeds_for_half_width(1.0, 1.0), Some(7));
        assert_eq!(seeds_for_half_width(0.0, 1.0), Some(2));
        assert_eq!(seeds_for_half_width(1.0, 1e-9), None);
    }

    #[test]
    fn mean_and_sample_std_of_known_data() {
        let (m, s) = mean_std(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]).unwrap();
        assert_eq!(m, 5.0);
        assert!((s - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        assert_eq!(mean_std(&[3.0, f64::NAN]), Some((3.0, 0.0)));
        assert_eq!(mean_std(&[f64::NAN]), None);
    }

    #[test]
    fn bootstrap_of_constant_data_is_a_point() {
        let ci = bootstrap_mean_ci(&[4.0; 5], 0.95, 1000, 1).unwrap();
        assert_eq!((ci.mean, ci.lo, ci.hi, ci.n), (4.0, 4.0, 4.0, 5));
    }

    /// With many values the percentile bootstrap of the mean matches the normal approximation
    /// mean ± 1.96 s/√n.
    #[test]
    fn bootstrap_matches_the_normal_interval_on_large_samples() {
        let values: Vec<f64> = (0..400).map(|i| ((i * 37) % 101) as f64).collect();
        let (mean, std) = mean_std(&values).unwrap();
        let half = 1.959964 * std / (values.len() as f64).sqrt();
        let ci = bootstrap_mean_ci(&values, 0.95, 20_000, 7).unwrap();
        assert!((ci.lo - (mean - half)).abs() < 0.08 * half, "lo {} vs {}", ci.lo, mean - half);
        assert!((ci.hi - (mean + half)).abs() < 0.08 * half, "hi {} vs {}", ci.hi, mean + half);
    }

    /// Two values {0, 1}: every resample mean is k/2 with P(k) = 1/4, 1/2, 1/4, so the 95 %
    /// interval is [0, 1] and a 40 % interval is [0.5, 0.5].
    #[test]
    fn bootstrap_of_two_values_has_the_exact_quantiles() {
        let ci = bootstrap_mean_ci(&[0.0, 1.0], 0.95, 10_000, 3).unwrap();
        assert_eq!((ci.lo, ci.hi), (0.0, 1.0));
        let ci = bootstrap_mean_ci(&[0.0, 1.0], 0.4, 10_000, 3).unwrap();
        assert_eq!((ci.lo, ci.hi), (0.5, 0.5));
    }

    #[test]
    fn bootstrap_is_deterministic_for_a_seed() {
        let values = [1.0, 5.0, 2.0, 8.0, 3.0];
        let a = bootstrap_mean_ci(&values, 0.95, 2000, BOOTSTRAP_SEED).unwrap();
        assert_eq!(a, bootstrap_mean_ci(&values, 0.95, 2000, BOOTSTRAP_SEED).unwrap());
        assert_ne!(a, bootstrap_mean_ci(&values, 0.95, 2000, BOOTSTRAP_SEED + 1).unwrap());
        assert!(a.lo < a.mean && a.mean < a.hi && a.lo >= 1.0 && a.hi <= 8.0, "{a:?}");
    }

    #[test]
    fn best_so_far_area_and_threshold() {
        let curve = best_so_far(&[f64::NAN, 1.0, 3.0, 2.0, f64::NAN, 5.0]);
        assert!(curve[0].is_nan());
        assert_eq!(&curve[1..], [1.0, 3.0, 3.0, 3.0, 5.0]);
        assert_eq!(area(&curve), 15.0);
        assert_eq!(designs_to_reach(&curve, 3.0), Some(3));
        assert_eq!(designs_to_reach(&curve, 6.0), None);
    }

    #[test]
    fn histogram_counts_every_finite_value_once() {
        let bins = histogram(&[0.0, 0.1, 0.5, 1.0, f64::NAN], 0.0, 1.0, 4);
        assert_eq!(bins.iter().map(|b| b.2).collect::<Vec<_>>(), [2, 0, 1, 1]);
        assert_eq!(histogram(&[2.0, 2.0], 2.0, 2.0, 3).iter().map(|b| b.2).sum::<usize>(), 2);
    }
}
