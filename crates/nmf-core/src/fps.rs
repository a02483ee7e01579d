//! Farthest point sampling over any distance: points of a cloud, or grasps under the
//! keypoint distance (anchor grasps).

/// Picks `k` items greedily, each the one farthest (by `dist`) from those already
/// picked, starting with `first`. Returns indices in the order picked; ties go to the
/// lowest index, so the result is deterministic. O(n·k) distance evaluations.
///
/// Returns fewer than `k` indices only when there are fewer than `k` items.
pub fn farthest_point_sampling<T, F>(items: &[T], k: usize, first: usize, dist: F) -> Vec<usize>
where
    F: Fn(&T, &T) -> f64,
{
    farthest_point_sampling_admitted(items, k, first, dist, |_| true)
}

/// [`farthest_point_sampling`] over the items `admit` accepts, asked lazily — only of
/// each item about to be picked, so an expensive test (an IK solve) runs about `k`
/// times, not `n`. A rejected item is never asked again nor picked. `first` must be
/// admitted (it is not asked); fewer than `k` indices come back when fewer are admitted.
pub fn farthest_point_sampling_admitted<T, F, A>(
    items: &[T],
    k: usize,
    first: usize,
    dist: F,
    mut admit: A,
) -> Vec<usize>
where
    F: Fn(&T, &T) -> f64,
    A: FnMut(usize) -> bool,
{
    let n = items.len();
    if n == 0 || k == 0 {
        return Vec::new();
    }
    let first = first.min(n - 1);
    let mut picked = Vec::with_capacity(k.min(n));
    picked.push(first);
    // Distance from every item to its nearest picked item; NEG_INFINITY once picked or
    // rejected.
    let mut nearest: Vec<f64> = items.iter().map(|x| dist(&items[first], x)).collect();
    nearest[first] = f64::NEG_INFINITY;
    while picked.len() < k.min(n) {
        let mut best = 0;
        for i in 1..n {
            if nearest[i] > nearest[best] {
                best = i;
            }
        }
        if nearest[best] == f64::NEG_INFINITY {
            break;
        }
        nearest[best] = f64::NEG_INFINITY;
        if !admit(best) {
            continue;
        }
        picked.push(best);
        for (i, d) in nearest.iter_mut().enumerate() {
            if *d != f64::NEG_INFINITY {
                *d = d.min(dist(&items[best], &items[i]));
            }
        }
    }
    picked
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn picks_the_extremes_then_the_middle() {
        let xs: Vec<f64> = (0..=10).map(|i| i as f64).collect();
        let d = |a: &f64, b: &f64| (a - b).abs();
        assert_eq!(farthest_point_sampling(&xs, 3, 0, d), vec![0, 10, 5]);
        assert_eq!(farthest_point_sampling(&xs, 0, 0, d), Vec::<usize>::new());
        assert_eq!(farthest_point_sampling(&xs, 50, 3, d).len(), 11);
    }

    #[test]
    fn rejected_items_are_skipped_and_asked_once() {
        let xs: Vec<f64> = (0..=10).map(|i| i as f64).collect();
        let d = |a: &f64, b: &f64| (a - b).abs();
        let mut asked = Vec::new();
        let picked = farthest_point_sampling_admitted(&xs, 3, 0, d, |i| {
            asked.push(i);
            i != 10
        });
        // 10 is rejected, so 9 is the farthest admitted, then the middle of 0 and 9.
        assert_eq!(picked, vec![0, 9, 4]);
        assert_eq!(asked, vec![10, 9, 4]);
        let none = farthest_point_sampling_admitted(&xs, 5, 0, d, |_| false);
        assert_eq!(none, vec![0]);
    }

    proptest! {
        #[test]
        fn greedy_choice_is_spread_out(pts in proptest::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 5..60), k in 2usize..5) {
            let d = |a: &(f64, f64), b: &(f64, f64)| ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt();
            let idx = farthest_point_sampling(&pts, k, 0, d);
            let mut unique = idx.clone();
            unique.sort();
            unique.dedup();
            prop_assert_eq!(unique.len(), idx.len());
            // Greedy FPS is a 2-approximation of the best k-centre covering radius: every
            // point is within 2× the spacing of the chosen set of the closest pick.
            let min_sep = idx.iter().enumerate()
                .flat_map(|(i, &a)| idx[..i].iter().map(move |&b| (a, b)))
                .map(|(a, b)| d(&pts[a], &pts[b]))
                .fold(f64::INFINITY, f64::min);
            for p in &pts {
                let cover = idx.iter().map(|&i| d(p, &pts[i])).fold(f64::INFINITY, f64::min);
                prop_assert!(cover <= min_sep + 1e-12);
            }
        }
    }
}
