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
    farthest_point_sampling_admitted(items, k, first, dist, 1, |_| true)
}

/// [`farthest_point_sampling`] over the items `admit` accepts, asked lazily — only of
/// the items about to be picked, so an expensive test (an IK solve, a physics trial) runs
/// about `k` times, not `n`. The farthest unjudged items are asked a few at once (up to
/// `max_batch`, see [`first_admitted`]): the picks are those of asking one at a time
/// (each step picks the farthest admitted item, and a verdict does not depend on when it
/// is asked), so only the items asked beyond each step's pick are extra work. An item is asked at
/// most once; a rejected one is never picked. `first` must be admitted (it is not asked);
/// fewer than `k` indices come back when fewer are admitted.
pub fn farthest_point_sampling_admitted<T, F, A>(
    items: &[T],
    k: usize,
    first: usize,
    dist: F,
    max_batch: usize,
    admit: A,
) -> Vec<usize>
where
    F: Fn(&T, &T) -> f64,
    A: Fn(usize) -> bool + Sync,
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
    let mut verdicts: Vec<Option<bool>> = vec![None; n];
    while picked.len() < k.min(n) {
        // The farthest item; ties to the lowest index.
        let mut best = 0;
        for i in 1..n {
            if nearest[i] > nearest[best] {
                best = i;
            }
        }
        if nearest[best] == f64::NEG_INFINITY {
            break;
        }
        match verdicts[best] {
            Some(true) => {}
            Some(false) => {
                nearest[best] = f64::NEG_INFINITY;
                continue;
            }
            None => {
                // Ask it, and with it the next farthest unjudged items when the verdicts so
                // far expect rejections (up to one known to be admitted: past it nothing
                // needs asking).
                let batch = batch_size(&verdicts, max_batch);
                let ask = if batch == 1 {
                    vec![best]
                } else {
                    let mut order: Vec<usize> =
                        (0..n).filter(|&i| nearest[i] > f64::NEG_INFINITY).collect();
                    order.sort_by(|&a, &b| nearest[b].total_cmp(&nearest[a]).then(a.cmp(&b)));
                    unjudged(&order, &verdicts, batch)
                };
                ask_all(&ask, &admit, &mut verdicts);
                continue;
            }
        }
        picked.push(best);
        nearest[best] = f64::NEG_INFINITY;
        for (i, d) in nearest.iter_mut().enumerate() {
            if *d != f64::NEG_INFINITY {
                *d = d.min(dist(&items[best], &items[i]));
            }
        }
    }
    picked
}

/// The first item of `order` that `admit` accepts. Unjudged items are asked a few at a
/// time on rayon's threads — as many as the verdicts so far say one admitted item takes
/// (asked + 1 over admitted + 1), at most `max_batch` — so a test that mostly admits runs
/// one at a time and one that mostly rejects in parallel; the answer is that of asking
/// them one by one. `verdicts` holds every item's verdict once asked, so none is asked
/// twice.
pub fn first_admitted<A>(
    order: &[usize],
    max_batch: usize,
    admit: &A,
    verdicts: &mut [Option<bool>],
) -> Option<usize>
where
    A: Fn(usize) -> bool + Sync,
{
    let mut at = 0;
    loop {
        // Judged items up to the first unjudged one decide without asking.
        while let Some(&i) = order.get(at) {
            match verdicts[i] {
                Some(true) => return Some(i),
                Some(false) => at += 1,
                None => break,
            }
        }
        if at == order.len() {
            return None;
        }
        let batch = batch_size(verdicts, max_batch);
        let ask = unjudged(&order[at..], verdicts, batch);
        ask_all(&ask, admit, verdicts);
    }
}

/// How many items to ask at once: as many as the verdicts so far say one admitted item
/// takes (asked + 1 over admitted + 1), at least 1 and at most `max_batch`.
fn batch_size(verdicts: &[Option<bool>], max_batch: usize) -> usize {
    let asked = verdicts.iter().filter(|v| v.is_some()).count();
    let admitted = verdicts.iter().filter(|v| **v == Some(true)).count();
    (asked + 1)
        .div_ceil(admitted + 1)
        .clamp(1, max_batch.max(1))
}

/// The first `batch` unjudged items of `order`, up to an item known to be admitted.
fn unjudged(order: &[usize], verdicts: &[Option<bool>], batch: usize) -> Vec<usize> {
    order
        .iter()
        .copied()
        .take_while(|&i| verdicts[i] != Some(true))
        .filter(|&i| verdicts[i].is_none())
        .take(batch)
        .collect()
}

/// Asks `admit` about `items` on rayon's threads and records the verdicts.
fn ask_all<A>(items: &[usize], admit: &A, verdicts: &mut [Option<bool>])
where
    A: Fn(usize) -> bool + Sync,
{
    use rayon::prelude::*;
    let answers: Vec<bool> = items.par_iter().map(|&i| admit(i)).collect();
    for (&i, a) in items.iter().zip(answers) {
        verdicts[i] = Some(a);
    }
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
        let asked = std::sync::Mutex::new(Vec::new());
        let picked = farthest_point_sampling_admitted(&xs, 3, 0, d, 1, |i| {
            asked.lock().unwrap().push(i);
            i != 10
        });
        // 10 is rejected, so 9 is the farthest admitted, then the middle of 0 and 9.
        assert_eq!(picked, vec![0, 9, 4]);
        assert_eq!(asked.into_inner().unwrap(), vec![10, 9, 4]);
        let none = farthest_point_sampling_admitted(&xs, 5, 0, d, 1, |_| false);
        assert_eq!(none, vec![0]);
    }

    proptest! {
        #[test]
        fn asking_in_batches_picks_as_asking_one_by_one(
            pts in proptest::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 2..60),
            rejected in proptest::collection::vec(any::<bool>(), 60),
            k in 1usize..12,
            batch in 2usize..9,
        ) {
            let d = |a: &(f64, f64), b: &(f64, f64)| ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt();
            let run = |batch: usize| {
                let asked = std::sync::Mutex::new(vec![0usize; pts.len()]);
                let picked = farthest_point_sampling_admitted(&pts, k, 0, d, batch, |i| {
                    asked.lock().unwrap()[i] += 1;
                    !rejected[i]
                });
                (picked, asked.into_inner().unwrap())
            };
            let (one, _) = run(1);
            let (many, asked) = run(batch);
            prop_assert_eq!(one, many.clone());
            prop_assert!(asked.iter().all(|&n| n <= 1));
            // A test that admits everything is asked one item at a time: no extra work.
            if rejected[..pts.len()].iter().all(|r| !r) {
                prop_assert_eq!(asked.iter().sum::<usize>(), many.len() - 1);
            }
        }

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
