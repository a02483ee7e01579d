//! Validation figures: L1 quantiles for the path-length field; accuracy, precision,
//! recall and AUROC for the collision field.

use serde::{Deserialize, Serialize};

/// The `q` quantile (0..=1) of `values` (sorted in place), by linear interpolation.
pub fn quantile<T: Copy + Into<f64>>(values: &mut [T], q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(|a, b| (*a).into().total_cmp(&(*b).into()));
    let pos = q.clamp(0.0, 1.0) * (values.len() - 1) as f64;
    let (i, t) = (pos.floor() as usize, pos.fract());
    let j = (i + 1).min(values.len() - 1);
    let (a, b): (f64, f64) = (values[i].into(), values[j].into());
    a + (b - a) * t
}

/// Binary classification figures at one threshold, plus the threshold-free AUROC.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Classification {
    pub accuracy: f64,
    pub precision: f64,
    pub recall: f64,
    pub auroc: f64,
}

pub fn classification(probabilities: &[f32], labels: &[f32], threshold: f32) -> Classification {
    let (mut tp, mut fp, mut tn, mut fn_) = (0u64, 0u64, 0u64, 0u64);
    for (&p, &l) in probabilities.iter().zip(labels) {
        match (p >= threshold, l >= 0.5) {
            (true, true) => tp += 1,
            (true, false) => fp += 1,
            (false, false) => tn += 1,
            (false, true) => fn_ += 1,
        }
    }
    let ratio = |a: u64, b: u64| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    Classification {
        accuracy: ratio(tp + tn, tp + tn + fp + fn_),
        precision: ratio(tp, tp + fp),
        recall: ratio(tp, tp + fn_),
        auroc: auroc(probabilities, labels),
    }
}

/// Area under the ROC curve: the probability that a random positive scores above a random
/// negative (ties count half), from the rank sum (Mann–Whitney U).
pub fn auroc(scores: &[f32], labels: &[f32]) -> f64 {
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| scores[a].total_cmp(&scores[b]));
    let (mut rank_sum, mut positives) = (0f64, 0f64);
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && scores[order[j + 1]] == scores[order[i]] {
            j += 1;
        }
        let rank = (i + j) as f64 / 2.0 + 1.0;
        for &o in &order[i..=j] {
            if labels[o] >= 0.5 {
                rank_sum += rank;
                positives += 1.0;
            }
        }
        i = j + 1;
    }
    let negatives = scores.len() as f64 - positives;
    if positives == 0.0 || negatives == 0.0 {
        return f64::NAN;
    }
    (rank_sum - positives * (positives + 1.0) / 2.0) / (positives * negatives)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auroc_by_hand() {
        assert_eq!(auroc(&[0.1, 0.2, 0.8, 0.9], &[0.0, 0.0, 1.0, 1.0]), 1.0);
        assert_eq!(auroc(&[0.9, 0.8, 0.2, 0.1], &[0.0, 0.0, 1.0, 1.0]), 0.0);
        // One positive above one of two negatives, tie with none: 0.5.
        assert_eq!(auroc(&[0.1, 0.5, 0.9], &[0.0, 1.0, 0.0]), 0.5);
        assert_eq!(auroc(&[0.5, 0.5], &[0.0, 1.0]), 0.5);
    }

    #[test]
    fn quantiles_and_classification() {
        let mut v = vec![3.0, 1.0, 2.0, 4.0, 5.0];
        assert_eq!(quantile(&mut v, 0.5), 3.0);
        assert_eq!(quantile(&mut v, 1.0), 5.0);
        assert_eq!(quantile(&mut v, 0.25), 2.0);
        let c = classification(&[0.9, 0.6, 0.4, 0.1], &[1.0, 0.0, 1.0, 0.0], 0.5);
        assert_eq!(c.accuracy, 0.5);
        assert_eq!(c.precision, 0.5);
        assert_eq!(c.recall, 0.5);
        assert_eq!(c.auroc, 0.75);
    }
}
