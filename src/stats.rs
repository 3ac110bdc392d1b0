//! Paired multi-seed statistics (pure): the mean of a metric over N seeds
//! with its 95 % Student-t interval, and the paired difference between two
//! controllers run on the same seeds with its interval.
//!
//! With samples `x_1..x_N`, mean `m`, sample standard deviation
//! `s = sqrt(sum (x_i - m)^2 / (N - 1))`, the 95 % interval is
//! `m +- t_{0.975, N-1} s / sqrt(N)`. The paired difference of `a` and `b`
//! is the same statistic on `d_i = a_i - b_i`: the seed's own noise cancels
//! in `d_i`, so its interval is narrower than the two intervals side by side.

/// Two-sided 95 % quantiles `t_{0.975, df}` of Student's t for df = 1..30
/// (standard tables).
const T975: [f64; 30] = [
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
    2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
    2.052, 2.048, 2.045, 2.042,
];

/// `t_{0.975, df}`: the table up to df = 30, beyond it the Cornish-Fisher
/// expansion around the normal quantile 1.959964 (error < 1e-3 at df = 31).
/// NaN for df = 0.
pub fn t_quantile_975(df: usize) -> f64 {
    match df {
        0 => f64::NAN,
        1..=30 => T975[df - 1],
        _ => {
            let z = 1.959_964_f64;
            let n = df as f64;
            z + (z.powi(3) + z) / (4.0 * n)
                + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * n * n)
                + (3.0 * z.powi(7) + 19.0 * z.powi(5) + 17.0 * z.powi(3) - 15.0 * z)
                    / (384.0 * n * n * n)
        }
    }
}

/// A mean with its 95 % interval `mean +- half_width`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Interval {
    pub mean: f64,
    /// Half-width of the 95 % t-interval (NaN for a single sample).
    pub half_width: f64,
    /// Sample standard deviation (NaN for a single sample).
    pub sd: f64,
    pub n: usize,
}

impl Interval {
    /// The interval of the samples `x` (mean NaN if empty).
    pub fn of(x: &[f64]) -> Interval {
        let n = x.len();
        if n == 0 {
            return Interval {
                mean: f64::NAN,
                half_width: f64::NAN,
                sd: f64::NAN,
                n,
            };
        }
        let mean = x.iter().sum::<f64>() / n as f64;
        if n == 1 {
            return Interval {
                mean,
                half_width: f64::NAN,
                sd: f64::NAN,
                n,
            };
        }
        let ss: f64 = x.iter().map(|v| (v - mean) * (v - mean)).sum();
        let sd = (ss / (n - 1) as f64).sqrt();
        Interval {
            mean,
            half_width: t_quantile_975(n - 1) * sd / (n as f64).sqrt(),
            sd,
            n,
        }
    }

    pub fn lower(&self) -> f64 {
        self.mean - self.half_width
    }

    pub fn upper(&self) -> f64 {
        self.mean + self.half_width
    }

    /// True if 0 lies outside the interval (a difference significant at 5 %).
    pub fn excludes_zero(&self) -> bool {
        self.half_width.is_finite() && (self.lower() > 0.0 || self.upper() < 0.0)
    }

    /// "m +- h" with `digits` decimals ("m" alone for one sample).
    pub fn fmt(&self, digits: usize) -> String {
        if self.half_width.is_finite() {
            format!("{:.*} ± {:.*}", digits, self.mean, digits, self.half_width)
        } else {
            format!("{:.*}", digits, self.mean)
        }
    }
}

/// Paired difference `a_i - b_i` (same seeds, same order); None if the
/// lengths differ.
pub fn paired_difference(a: &[f64], b: &[f64]) -> Option<Interval> {
    if a.len() != b.len() {
        return None;
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    Some(Interval::of(&d))
}

/// Paired relative improvement of `a` over `b` in percent,
/// `100 (1 - a_i / b_i)` per seed; None if the lengths differ. Seeds with
/// `b_i = 0` are left out.
pub fn paired_improvement_pct(a: &[f64], b: &[f64]) -> Option<Interval> {
    if a.len() != b.len() {
        return None;
    }
    let d: Vec<f64> = a
        .iter()
        .zip(b)
        .filter(|(_, y)| **y != 0.0)
        .map(|(x, y)| 100.0 * (1.0 - x / y))
        .collect();
    Some(Interval::of(&d))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fixed pseudo-random stream (64-bit LCG, Knuth's constants): uniform in [0, 1).
    fn uniform(seed: u64, n: usize) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1_442_695_040_888_963_407);
                (s >> 11) as f64 / (1u64 << 53) as f64
            })
            .collect()
    }

    #[test]
    fn t_quantiles_match_the_tables_and_tend_to_the_normal() {
        assert_eq!(t_quantile_975(1), 12.706);
        assert_eq!(t_quantile_975(9), 2.262);
        // Tables: t(40) = 2.021, t(60) = 2.000, t(120) = 1.980.
        assert!((t_quantile_975(40) - 2.021).abs() < 1e-3);
        assert!((t_quantile_975(60) - 2.000).abs() < 1e-3);
        assert!((t_quantile_975(120) - 1.980).abs() < 1e-3);
        // Continuity at the table's end: t(31) = 2.040.
        assert!((t_quantile_975(31) - 2.040).abs() < 1e-3);
        assert!(t_quantile_975(0).is_nan());
    }

    #[test]
    fn intervals_shrink_as_n_grows_on_a_synthetic_case() {
        // Uniform samples on [0, 1): sd = 1/sqrt(12); the half-width is
        // t s / sqrt(N), so quadrupling N roughly halves it (t falls too).
        let mut last = f64::INFINITY;
        for n in [5, 20, 80, 320, 1280] {
            let x = uniform(7, n);
            let i = Interval::of(&x);
            let expect = t_quantile_975(n - 1) / 12f64.sqrt() / (n as f64).sqrt();
            println!("N = {n}: {} (expected half-width ~{expect:.4})", i.fmt(4));
            assert!(i.half_width < last, "N = {n}: {} >= {last}", i.half_width);
            // Within 30 % of the analytic half-width (sample sd of a uniform).
            assert!((i.half_width / expect - 1.0).abs() < 0.3);
            // The true mean 0.5 inside the interval.
            assert!(i.lower() < 0.5 && 0.5 < i.upper());
            last = i.half_width;
        }
    }

    #[test]
    fn paired_difference_of_identical_samples_is_exactly_zero() {
        let a = uniform(3, 10);
        let d = paired_difference(&a, &a).unwrap();
        assert_eq!(d.mean, 0.0);
        assert_eq!(d.half_width, 0.0);
        assert!(!d.excludes_zero());
        let r = paired_improvement_pct(&a, &a).unwrap();
        assert_eq!((r.mean, r.half_width), (0.0, 0.0));
        assert!(paired_difference(&a, &a[1..]).is_none());
    }

    #[test]
    fn pairing_removes_the_shared_seed_noise() {
        // b = a + 0.1 + small noise: the unpaired intervals overlap, the
        // paired difference is 0.1 with a much narrower interval.
        let a: Vec<f64> = uniform(11, 10);
        let e = uniform(12, 10);
        let b: Vec<f64> = a.iter().zip(&e).map(|(x, n)| x + 0.1 + 0.01 * n).collect();
        let d = paired_difference(&b, &a).unwrap();
        let ia = Interval::of(&a);
        assert!(d.half_width < 0.1 * ia.half_width);
        assert!(d.excludes_zero() && (d.mean - 0.105).abs() < 0.01);
    }
}
