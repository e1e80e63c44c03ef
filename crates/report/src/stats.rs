//! Statistics over seeds: mean ± std, percentile-bootstrap confidence intervals (deterministic),
//! best-so-far curves and what the summary table reads off them.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Resamples of every bootstrap in the report.
pub const RESAMPLES: usize = 10_000;
/// Seed of every bootstrap in the report: the same runs give the same intervals.
pub const BOOTSTRAP_SEED: u64 = 0x5eed;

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

#[cfg(test)]
mod tests {
    use super::*;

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
