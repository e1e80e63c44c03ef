//! The 2-D plane that best fits a set of designs (principal component analysis), for the μ(ξ)
//! and σ(ξ) maps: designs are projected onto it and grid points on it are lifted back to ξ.

/// A plane through the mean of the points, spanned by their two leading principal axes.
#[derive(Clone, Debug, PartialEq)]
pub struct Plane {
    /// Mean of the points (the origin of the plane).
    pub mean: Vec<f64>,
    /// Two orthonormal axes, the first along the largest variance.
    pub axes: [Vec<f64>; 2],
    /// Variance of the points along each axis.
    pub variance: [f64; 2],
    /// Total variance of the points (trace of their covariance).
    pub total_variance: f64,
}

impl Plane {
    /// Fits the plane to `points` (all of one dimension ≥ 2). `None` for fewer than two points
    /// or a dimension below 2.
    pub fn fit(points: &[Vec<f64>]) -> Option<Self> {
        let dim = points.first()?.len();
        if points.len() < 2 || dim < 2 || points.iter().any(|p| p.len() != dim) {
            return None;
        }
        let n = points.len() as f64;
        let mean: Vec<f64> = (0..dim).map(|j| points.iter().map(|p| p[j]).sum::<f64>() / n).collect();
        let mut cov = vec![vec![0.0; dim]; dim];
        for p in points {
            for i in 0..dim {
                for j in 0..dim {
                    cov[i][j] += (p[i] - mean[i]) * (p[j] - mean[j]) / (n - 1.0);
                }
            }
        }
        let total_variance = (0..dim).map(|i| cov[i][i]).sum();
        let (values, vectors) = symmetric_eigen(cov);
        let mut order: Vec<usize> = (0..dim).collect();
        order.sort_by(|&a, &b| values[b].total_cmp(&values[a]));
        let axis = |k: usize| -> Vec<f64> {
            let v: Vec<f64> = (0..dim).map(|i| vectors[i][order[k]]).collect();
            // A fixed sign (largest component positive) so the same designs give the same picture.
            let big = v.iter().copied().fold(0.0f64, |m, x| if x.abs() > m.abs() { x } else { m });
            v.into_iter().map(|x| if big < 0.0 { -x } else { x }).collect()
        };
        Some(Self { axes: [axis(0), axis(1)], variance: [values[order[0]].max(0.0), values[order[1]].max(0.0)], total_variance, mean })
    }

    /// Coordinates of `point` on the plane.
    pub fn project(&self, point: &[f64]) -> [f64; 2] {
        let centred = || point.iter().zip(&self.mean).map(|(p, m)| p - m);
        [dot(centred(), &self.axes[0]), dot(centred(), &self.axes[1])]
    }

    /// The design at plane coordinates `uv`.
    pub fn lift(&self, uv: [f64; 2]) -> Vec<f64> {
        (0..self.mean.len()).map(|i| self.mean[i] + uv[0] * self.axes[0][i] + uv[1] * self.axes[1][i]).collect()
    }

    /// Share of the points' variance that the plane shows (1 for points on a plane).
    pub fn explained(&self) -> f64 {
        if self.total_variance > 0.0 { (self.variance[0] + self.variance[1]) / self.total_variance } else { 1.0 }
    }
}

/// Rotates entries `p` and `q` of `row` by (c, s).
fn rotate(row: &mut [f64], p: usize, q: usize, c: f64, s: f64) {
    let (x, y) = (row[p], row[q]);
    (row[p], row[q]) = (c * x - s * y, s * x + c * y);
}

fn dot(a: impl Iterator<Item = f64>, b: &[f64]) -> f64 {
    a.zip(b).map(|(x, y)| x * y).sum()
}

/// Eigenvalues and eigenvectors (as the columns of the returned matrix) of a symmetric matrix,
/// by cyclic Jacobi rotations: exact to rounding for the small (design-sized) matrices here.
fn symmetric_eigen(mut a: Vec<Vec<f64>>) -> (Vec<f64>, Vec<Vec<f64>>) {
    let n = a.len();
    let mut v: Vec<Vec<f64>> = (0..n).map(|i| (0..n).map(|j| f64::from(u8::from(i == j))).collect()).collect();
    for _sweep in 0..100 {
        let off: f64 = (0..n).flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j))).map(|(i, j)| a[i][j].powi(2)).sum();
        let scale: f64 = (0..n).map(|i| a[i][i].powi(2)).sum::<f64>().max(f64::MIN_POSITIVE);
        if off <= 1e-30 * scale {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                if a[p][q] == 0.0 {
                    continue;
                }
                // The rotation that zeroes a[p][q] (Golub & Van Loan, Alg. 8.4.1).
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                // signum(0) = 1: a 45° rotation when the diagonal entries are equal.
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                // A ← Jᵀ A J: rotate columns p, q, then rows p, q; V ← V J.
                for row in a.iter_mut().chain(v.iter_mut()) {
                    rotate(row, p, q, c, s);
                }
                let (head, tail) = a.split_at_mut(q);
                for (x, y) in head[p].iter_mut().zip(tail[0].iter_mut()) {
                    (*x, *y) = (c * *x - s * *y, s * *x + c * *y);
                }
            }
        }
    }
    ((0..n).map(|i| a[i][i]).collect(), v)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points spread along two known orthogonal directions in 4-D (10 : 1 in spread) plus a
    /// tiny third, with uncorrelated coefficients: the fitted axes are those directions, in
    /// that order, and lifting a projection returns the point up to the dropped component.
    #[test]
    fn pca_recovers_a_known_plane() {
        let s = 0.5f64.sqrt();
        let d1 = [s, s, 0.0, 0.0];
        let d2 = [0.0, 0.0, s, -s];
        let d3 = [s, -s, 0.0, 0.0];
        let centre = [1.0, 2.0, 3.0, 4.0];
        // A 5 × 5 grid of coefficients: zero mean and zero sample covariance between them.
        let points: Vec<Vec<f64>> = (0..25)
            .map(|k| {
                let (i, j) = ((k / 5) as f64 - 2.0, (k % 5) as f64 - 2.0);
                let (a, b, c) = (10.0 * i, j, 1e-3 * i * j);
                (0..4).map(|k| centre[k] + a * d1[k] + b * d2[k] + c * d3[k]).collect()
            })
            .collect();
        let plane = Plane::fit(&points).unwrap();
        for (axis, want) in plane.axes.iter().zip([d1, d2]) {
            let cos: f64 = axis.iter().zip(want).map(|(a, w)| a * w).sum();
            assert!((cos.abs() - 1.0).abs() < 1e-9, "axis {axis:?} vs {want:?}");
        }
        assert!(plane.variance[0] > 50.0 * plane.variance[1] && plane.variance[1] > 0.1);
        assert!(plane.explained() > 0.999_99);
        let p = &points[7];
        let back = plane.lift(plane.project(p));
        assert!(back.iter().zip(p).all(|(b, x)| (b - x).abs() < 1e-2), "{back:?} vs {p:?}");
        let mean_uv = plane.project(&plane.mean);
        assert_eq!(mean_uv, [0.0, 0.0]);
    }

    #[test]
    fn eigen_of_a_known_symmetric_matrix() {
        // [[2, 1], [1, 2]] has eigenvalues 1 and 3.
        let (mut values, _) = symmetric_eigen(vec![vec![2.0, 1.0], vec![1.0, 2.0]]);
        values.sort_by(f64::total_cmp);
        assert!((values[0] - 1.0).abs() < 1e-12 && (values[1] - 3.0).abs() < 1e-12, "{values:?}");
    }

    #[test]
    fn two_points_still_give_a_plane_and_one_point_none() {
        let plane = Plane::fit(&[vec![0.0, 0.0, 0.0], vec![2.0, 0.0, 0.0]]).unwrap();
        assert!((plane.axes[0][0].abs() - 1.0).abs() < 1e-12);
        let dot: f64 = plane.axes[0].iter().zip(&plane.axes[1]).map(|(a, b)| a * b).sum();
        assert!(dot.abs() < 1e-12);
        assert!(Plane::fit(&[vec![1.0, 2.0]]).is_none());
    }
}
