//! Ordering observations to cut drive distance: an open travelling-salesman path from a fixed
//! start, built by nearest neighbour and improved by 2-opt (the paper's "simple traveling salesman
//! heuristic"), plus an exact solver for tiny instances (the tests' oracle).

use crate::contract::Point2;

/// Length of the open path `start -> points[order[0]] -> points[order[1]] -> ...`.
pub fn path_length(start: &Point2, points: &[Point2], order: &[usize]) -> f64 {
    let mut len = 0.0;
    let mut at = *start;
    for &i in order {
        len += (points[i] - at).norm();
        at = points[i];
    }
    len
}

/// Nearest-neighbour order from `start` (ties: lower index first).
pub fn nearest_neighbour(start: &Point2, points: &[Point2]) -> Vec<usize> {
    let mut left: Vec<usize> = (0..points.len()).collect();
    let mut order = Vec::with_capacity(points.len());
    let mut at = *start;
    while !left.is_empty() {
        let mut best = 0;
        for k in 1..left.len() {
            if (points[left[k]] - at).norm() < (points[left[best]] - at).norm() {
                best = k;
            }
        }
        let i = left.remove(best);
        at = points[i];
        order.push(i);
    }
    order
}

/// Improves an open path by 2-opt moves (reverse `order[i..=j]`) until none shortens it by more
/// than a micrometre. Never makes the path longer.
pub fn two_opt(start: &Point2, points: &[Point2], order: &mut [usize]) {
    let n = order.len();
    if n < 2 {
        return;
    }
    let p = |k: usize, order: &[usize]| -> Point2 { if k == 0 { *start } else { points[order[k - 1]] } };
    // Positions 0..=n on the path: 0 is the start, k >= 1 is order[k - 1].
    let mut improved = true;
    let mut rounds = 0;
    while improved && rounds < 100 {
        improved = false;
        rounds += 1;
        for i in 1..n {
            for j in i + 1..=n {
                // edge (i-1, i) and edge (j, j+1) (none when j == n: open end)
                let a = p(i - 1, order);
                let b = p(i, order);
                let c = p(j, order);
                let before = (b - a).norm() + if j < n { (p(j + 1, order) - c).norm() } else { 0.0 };
                let after = (c - a).norm() + if j < n { (p(j + 1, order) - b).norm() } else { 0.0 };
                if after + 1e-6 < before {
                    order[i - 1..j].reverse();
                    improved = true;
                }
            }
        }
    }
}

/// Nearest neighbour followed by 2-opt.
pub fn plan_tour(start: &Point2, points: &[Point2]) -> Vec<usize> {
    let mut order = nearest_neighbour(start, points);
    two_opt(start, points, &mut order);
    order
}

/// The shortest open path by trying every permutation (n <= 8), for tests.
pub fn exact(start: &Point2, points: &[Point2]) -> Vec<usize> {
    assert!(points.len() <= 8, "exact TSP is for tiny instances");
    let mut perm: Vec<usize> = (0..points.len()).collect();
    let mut best = perm.clone();
    let mut best_len = path_length(start, points, &perm);
    // Heap's algorithm
    let n = perm.len();
    let mut c = vec![0usize; n];
    let mut i = 0;
    while i < n {
        if c[i] < i {
            if i % 2 == 0 {
                perm.swap(0, i);
            } else {
                perm.swap(c[i], i);
            }
            let l = path_length(start, points, &perm);
            if l < best_len {
                best_len = l;
                best = perm.clone();
            }
            c[i] += 1;
            i = 0;
        } else {
            c[i] = 0;
            i += 1;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_points(rng: &mut ChaCha8Rng, n: usize) -> Vec<Point2> {
        (0..n).map(|_| Point2::new(rng.random_range(0.0..50.0), rng.random_range(0.0..50.0))).collect()
    }

    fn is_permutation(order: &[usize], n: usize) -> bool {
        let mut seen = vec![false; n];
        order.len() == n && order.iter().all(|&i| i < n && !std::mem::replace(&mut seen[i], true))
    }

    #[test]
    fn two_opt_is_never_worse_than_nearest_neighbour() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for n in 0..40 {
            let pts = random_points(&mut rng, n);
            let start = Point2::new(25.0, 0.0);
            let nn = nearest_neighbour(&start, &pts);
            let mut opt = nn.clone();
            two_opt(&start, &pts, &mut opt);
            assert!(is_permutation(&opt, n));
            assert!(path_length(&start, &pts, &opt) <= path_length(&start, &pts, &nn) + 1e-9);
        }
    }

    #[test]
    fn two_opt_untangles_a_crossing() {
        // NN from the origin goes 0 -> 1 -> 2 -> 3 and crosses itself; 2-opt finds the optimum.
        let start = Point2::new(0.0, 0.0);
        let pts = [Point2::new(1.0, 0.0), Point2::new(2.0, 1.0), Point2::new(2.0, -1.0), Point2::new(3.0, 0.0)];
        let mut order = vec![0, 1, 2, 3];
        two_opt(&start, &pts, &mut order);
        let best = exact(&start, &pts);
        assert!((path_length(&start, &pts, &order) - path_length(&start, &pts, &best)).abs() < 1e-9);
    }

    #[test]
    fn small_cases_match_the_exact_optimum() {
        // points on a line, in scrambled order: the optimum walks them in order
        let start = Point2::new(0.0, 0.0);
        let pts: Vec<Point2> = [5.0, 1.0, 4.0, 2.0, 3.0].iter().map(|&x| Point2::new(x, 0.0)).collect();
        let order = plan_tour(&start, &pts);
        assert_eq!(order, vec![1, 3, 4, 2, 0]);
        assert!((path_length(&start, &pts, &order) - 5.0).abs() < 1e-12);
        // random tiny instances: heuristic >= exact, and exact <= every permutation tried
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut gap_sum = 0.0;
        for _ in 0..30 {
            let pts = random_points(&mut rng, 6);
            let best = exact(&start, &pts);
            let heur = plan_tour(&start, &pts);
            let (lb, lh) = (path_length(&start, &pts, &best), path_length(&start, &pts, &heur));
            assert!(lb <= lh + 1e-9);
            assert!(lb <= path_length(&start, &pts, &[0, 1, 2, 3, 4, 5]) + 1e-9);
            gap_sum += lh / lb - 1.0;
        }
        // 2-opt on 6 points is close to optimal on average (a few percent at most)
        assert!(gap_sum / 30.0 < 0.05, "mean gap {}", gap_sum / 30.0);
    }
}
