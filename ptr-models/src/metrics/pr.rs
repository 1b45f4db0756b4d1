//! Precision-recall curve and average precision (`ComputePrCurve` and
//! `ComputeMeanAveragePrecision(PredictionStats)` in motion_metrics.cc;
//! `shared/reference/womd_metrics.md` section 2.5). Precision and recall are float32 as upstream's
//! `PrSample`; the area is summed in f64.

/// One scored prediction: its confidence and whether it was a true positive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub confidence: f32,
    pub true_positive: bool,
}

/// The samples of one trajectory-type bucket and the number of ground truths behind them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PredictionStats {
    pub samples: Vec<Sample>,
    pub num_trajectories: u64,
}

impl PredictionStats {
    pub fn merge(&mut self, other: &PredictionStats) {
        self.samples.extend_from_slice(&other.samples);
        self.num_trajectories += other.num_trajectories;
    }
}

/// One point of the PR curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrPoint {
    pub recall: f32,
    pub precision: f32,
}

/// Sorts by confidence, descending; among equal confidences false positives come first
/// (the pessimistic order upstream uses).
pub fn sort_samples(samples: &mut [Sample]) {
    samples.sort_by(|a, b| {
        b.confidence
            .total_cmp(&a.confidence)
            .then(a.true_positive.cmp(&b.true_positive))
    });
}

/// The PR curve over `samples` with `total_gt` ground truths.
pub fn pr_curve(samples: &[Sample], total_gt: u64) -> Vec<PrPoint> {
    let mut sorted = samples.to_vec();
    sort_samples(&mut sorted);
    let mut tp = 0u64;
    sorted
        .iter()
        .enumerate()
        .map(|(i, s)| {
            tp += s.true_positive as u64;
            PrPoint {
                recall: if total_gt == 0 {
                    0.0
                } else {
                    (tp as f64 / total_gt as f64) as f32
                },
                precision: (tp as f64 / (i + 1) as f64) as f32,
            }
        })
        .collect()
}

/// VOC "all points" interpolated average precision of one bucket; 0 with no samples.
pub fn average_precision(stats: &PredictionStats) -> f64 {
    let curve = pr_curve(&stats.samples, stats.num_trajectories);
    let Some(&last) = curve.last() else {
        return 0.0;
    };
    let mut highest = last;
    let mut area = 0.0f64;
    for p in curve.iter().rev() {
        if p.precision > highest.precision {
            area += highest.precision as f64 * (highest.recall as f64 - p.recall as f64);
            highest = *p;
        }
    }
    area + highest.recall as f64 * highest.precision as f64
}

/// mAP: the mean AP over the buckets that have samples; 0 if none has.
pub fn mean_average_precision(buckets: &[PredictionStats]) -> f64 {
    let aps: Vec<f64> = buckets
        .iter()
        .filter(|b| !b.samples.is_empty())
        .map(average_precision)
        .collect();
    if aps.is_empty() {
        0.0
    } else {
        aps.iter().sum::<f64>() / aps.len() as f64
    }
}
