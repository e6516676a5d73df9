//! Rank statistics for the experiment: medians, Spearman's rho and Kendall's tau-b.

/// The median of `v` (mean of the two middle values for an even count); NaN when empty.
pub fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) }
}

/// The mean of `v`; NaN when empty.
pub fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Ranks 1..=n of `v` (ascending), ties sharing the mean of their ranks.
pub fn average_ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut ranks = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let r = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            ranks[k] = r;
        }
        i = j + 1;
    }
    ranks
}

/// Pearson's correlation, with the degenerate cases resolved as for rankings: when both sides
/// are constant (every item tied on both) the orderings agree (1); when only one side is
/// constant it carries no order information (0).
fn pearson(x: &[f64], y: &[f64]) -> f64 {
    let (mx, my) = (mean(x), mean(y));
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    match (sxx > 0.0, syy > 0.0) {
        (false, false) => 1.0,
        (true, true) => (sxy / (sxx * syy).sqrt()).clamp(-1.0, 1.0),
        _ => 0.0,
    }
}

/// Spearman's rank correlation of two equally long score vectors (Pearson on average ranks).
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    assert_eq!(x.len(), y.len(), "spearman needs paired values");
    pearson(&average_ranks(x), &average_ranks(y))
}

/// Kendall's tau-b of two equally long score vectors (ties handled as tau-b does); the same
/// degenerate-case rule as [`spearman`].
pub fn kendall_tau_b(x: &[f64], y: &[f64]) -> f64 {
    assert_eq!(x.len(), y.len(), "kendall needs paired values");
    let n = x.len();
    let (mut concordant, mut discordant, mut tie_x, mut tie_y) = (0i64, 0i64, 0i64, 0i64);
    for i in 0..n {
        for j in i + 1..n {
            let dx = x[i].total_cmp(&x[j]) as i64;
            let dy = y[i].total_cmp(&y[j]) as i64;
            match (dx, dy) {
                (0, 0) => {}
                (0, _) => tie_x += 1,
                (_, 0) => tie_y += 1,
                _ if dx == dy => concordant += 1,
                _ => discordant += 1,
            }
        }
    }
    // pairs not tied in x (n0 - n1 of the usual formula) and not tied in y (n0 - n2)
    let untied_x = (concordant + discordant + tie_y) as f64;
    let untied_y = (concordant + discordant + tie_x) as f64;
    match (untied_x > 0.0, untied_y > 0.0) {
        (false, false) => 1.0,
        (true, true) => ((concordant - discordant) as f64 / (untied_x * untied_y).sqrt()).clamp(-1.0, 1.0),
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&[]).is_nan());
    }

    #[test]
    fn ties_share_their_mean_rank() {
        assert_eq!(average_ranks(&[10.0, 20.0, 10.0, 5.0]), vec![2.5, 4.0, 2.5, 1.0]);
    }

    #[test]
    fn identical_reversed_and_known_orderings() {
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        let r = [5.0, 4.0, 3.0, 2.0, 1.0];
        assert_eq!(spearman(&x, &x), 1.0);
        assert_eq!(kendall_tau_b(&x, &x), 1.0);
        assert_eq!(spearman(&x, &r), -1.0);
        assert_eq!(kendall_tau_b(&x, &r), -1.0);
        // one adjacent swap of 5: rho = 1 - 6 * 2 / (5 * 24) = 0.9, tau = (9 - 1) / 10 = 0.8
        let s = [1.0, 2.0, 4.0, 3.0, 5.0];
        assert!((spearman(&x, &s) - 0.9).abs() < 1e-12);
        assert!((kendall_tau_b(&x, &s) - 0.8).abs() < 1e-12);
        // scale does not matter, only order
        let scaled: Vec<f64> = s.iter().map(|v| v * 1e-4 + 7.0).collect();
        assert_eq!(spearman(&x, &s), spearman(&x, &scaled));
    }

    #[test]
    fn tau_b_with_ties_matches_a_hand_count() {
        // x = 1 2 3 4, y = 1 1 2 3: pairs (0,1) tied in y; the other 5 concordant
        // tau_b = 5 / sqrt(6 * 5)
        let t = kendall_tau_b(&[1.0, 2.0, 3.0, 4.0], &[1.0, 1.0, 2.0, 3.0]);
        assert!((t - 5.0 / 30f64.sqrt()).abs() < 1e-12, "{t}");
    }

    #[test]
    fn degenerate_cases() {
        let c = [2.0, 2.0, 2.0];
        let x = [1.0, 2.0, 3.0];
        assert_eq!(spearman(&c, &c), 1.0);
        assert_eq!(kendall_tau_b(&c, &c), 1.0);
        assert_eq!(spearman(&x, &c), 0.0);
        assert_eq!(kendall_tau_b(&c, &x), 0.0);
    }
}
