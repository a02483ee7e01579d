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
    farthest_point_sampling_admitted(items, k, first, dist, 1, |_| true, |_| true)
}

/// [`farthest_point_sampling`] over the items that `admit` and then `confirm` accept,
/// asked lazily — only of the items about to be picked, so an expensive test (an IK
/// solve, a physics trial) runs about `k` times, not `n`. `admit`, a test that runs on
/// one thread, is asked of the farthest unjudged items a few at once (up to `max_batch`,
/// see [`first_admitted`]); `confirm`, one that keeps every thread busy by itself, is
/// asked of one item at a time, the one each step would pick, so it never runs for an
/// item asked beyond a pick. The picks are those of asking the two tests one item at a
/// time (each step picks the farthest accepted item, and a verdict does not depend on
/// when it is asked). An item is asked each test at most once; a rejected one is never
/// picked. `first` must be accepted (it is not asked); fewer than `k` indices come back
/// when fewer are accepted.
pub fn farthest_point_sampling_admitted<T, F, A, C>(
    items: &[T],
    k: usize,
    first: usize,
    dist: F,
    max_batch: usize,
    admit: A,
    confirm: C,
) -> Vec<usize>
where
    F: Fn(&T, &T) -> f64,
    A: Fn(usize) -> bool + Sync,
    C: Fn(usize) -> bool,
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
            Some(true) => {
                if !confirm(best) {
                    nearest[best] = f64::NEG_INFINITY;
                    continue;
                }
            }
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

/// The first item of `order` that `admit` and then `confirm` accept. Unjudged items are
/// asked `admit` a few at a time on rayon's threads — as many as the verdicts so far say
/// one admitted item takes (asked + 1 over admitted + 1), at most `max_batch` — so a test
/// that mostly admits runs one at a time and one that mostly rejects in parallel;
/// `confirm` is asked of one admitted item at a time, in order. The answer is that of
/// asking them one by one. `verdicts` holds every item's `admit` verdict once asked, so
/// none is asked twice; a refusal by `confirm` is recorded there as a rejection.
pub fn first_admitted<A, C>(
    order: &[usize],
    max_batch: usize,
    admit: &A,
    confirm: &C,
    verdicts: &mut [Option<bool>],
) -> Option<usize>
where
    A: Fn(usize) -> bool + Sync,
    C: Fn(usize) -> bool,
{
    let mut at = 0;
    loop {
        // Judged items up to the first unjudged one decide without asking.
        while let Some(&i) = order.get(at) {
            match verdicts[i] {
                Some(true) if confirm(i) => return Some(i),
                Some(true) => {
                    verdicts[i] = Some(false);
                    at += 1;
                }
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
        let picked = farthest_point_sampling_admitted(
            &xs,
            3,
            0,
            d,
            1,
            |i| {
                asked.lock().unwrap().push(i);
                i != 10
            },
            |_| true,
        );
        // 10 is rejected, so 9 is the farthest admitted, then the middle of 0 and 9.
        assert_eq!(picked, vec![0, 9, 4]);
        assert_eq!(asked.into_inner().unwrap(), vec![10, 9, 4]);
        let none = farthest_point_sampling_admitted(&xs, 5, 0, d, 1, |_| false, |_| true);
        assert_eq!(none, vec![0]);
        let refused = farthest_point_sampling_admitted(&xs, 5, 0, d, 1, |_| true, |_| false);
        assert_eq!(refused, vec![0]);
    }

    proptest! {
        #[test]
        fn asking_in_batches_picks_as_asking_one_by_one(
            pts in proptest::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 2..60),
            rejected in proptest::collection::vec(any::<bool>(), 60),
            refused in proptest::collection::vec(any::<bool>(), 60),
            k in 1usize..12,
            batch in 2usize..9,
        ) {
            let d = |a: &(f64, f64), b: &(f64, f64)| ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt();
            let run = |batch: usize, confirming: bool| {
                let asked = std::sync::Mutex::new(vec![0usize; pts.len()]);
                let confirmed = std::cell::RefCell::new(vec![0usize; pts.len()]);
                let picked = farthest_point_sampling_admitted(
                    &pts,
                    k,
                    0,
                    d,
                    batch,
                    |i| {
                        asked.lock().unwrap()[i] += 1;
                        !rejected[i] && (confirming || !refused[i])
                    },
                    |i| {
                        confirmed.borrow_mut()[i] += 1;
                        !confirming || !refused[i]
                    },
                );
                (picked, asked.into_inner().unwrap(), confirmed.into_inner())
            };
            // Both tests folded into one, asked one item at a time.
            let (one, _, _) = run(1, false);
            let (many, asked, confirmed) = run(batch, true);
            prop_assert_eq!(&one, &many);
            prop_assert!(asked.iter().all(|&n| n <= 1));
            for (i, &n) in confirmed.iter().enumerate() {
                prop_assert!(n <= 1);
                // Confirmed only items it admitted, and each one either picked or refused:
                // none beyond a pick.
                if n == 1 {
                    prop_assert!(!rejected[i]);
                    prop_assert!(many.contains(&i) || refused[i]);
                }
            }
            // A test that admits everything is asked one item at a time: no extra work.
            if rejected[..pts.len()].iter().all(|r| !r) {
                prop_assert_eq!(asked.iter().sum::<usize>(), confirmed.iter().sum::<usize>());
            }
        }

        #[test]
        fn first_admitted_confirms_in_order(
            rejected in proptest::collection::vec(any::<bool>(), 1..40),
            refused in proptest::collection::vec(any::<bool>(), 40),
            batch in 1usize..9,
        ) {
            let n = rejected.len();
            let order: Vec<usize> = (0..n).rev().collect();
            let confirmed = std::cell::RefCell::new(Vec::new());
            let mut verdicts = vec![None; n];
            let found = first_admitted(
                &order,
                batch,
                &|i: usize| !rejected[i],
                &|i: usize| {
                    confirmed.borrow_mut().push(i);
                    !refused[i]
                },
                &mut verdicts,
            );
            let expected = order.iter().copied().find(|&i| !rejected[i] && !refused[i]);
            prop_assert_eq!(found, expected);
            // Confirmed: the admitted items of `order` up to the answer, in order.
            let upto: Vec<usize> = order
                .iter()
                .copied()
                .take_while(|&i| Some(i) != expected)
                .chain(expected)
                .filter(|&i| !rejected[i])
                .collect();
            prop_assert_eq!(confirmed.into_inner(), upto);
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
