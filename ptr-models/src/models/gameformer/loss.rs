//! GameFormer's open-loop training loss and metrics (`utils/open_loop_train_utils.py`;
//! `reference/gameformer_dipp.md` section 4.5; fixture README sections 4.4, 6 and 8):
//!
//! - `level_k_loss` = sum over levels k of `imitation_loss_k` + 0.1 * sum over k >= 1 of
//!   `interaction_loss(level k, level k-1)`;
//! - imitation: neighbour trajectories (all 4 channels) multiplied by the GT x-validity per step
//!   (the ego row never); one joint best mode m* per sample (argmin over modes of the sum over
//!   agents of the mean distance at steps 4, 9, .., 49; first index on ties), GMM NLL of m* with
//!   log-sigma clamped to [-2, 2] (mean over (B, N, T) plus the ego's mean over (B, T)), and a
//!   label-smoothed (0.2) cross-entropy of every agent's scores toward m*, mean over (B, N);
//! - interaction: on the raw means of both levels (neither detached), for each step the distance
//!   to the nearest mode of another valid agent's previous-level means (invalid pairs and i = j at
//!   1000), weighted 1/(d+1) below 3 m; the ego term sums over modes and steps, the neighbour term
//!   sums over steps and averages over the 60 (agent, mode) rows; both average over B. A
//!   neighbour is valid when its GT x at the first future step is not 0;
//! - `motion_metrics`: planner ADE/FDE of the ego's m* means, predictor ADE/FDE over the valid
//!   neighbours of their m* means multiplied element-wise by the GT's (x != 0, y != 0).
//!
//! The best modes can be forced (README 6: at level 4 the gap is about one f32 ulp, and the
//! gradients depend on m* through the cross-entropy target).

use ptr_core::prelude::*;

use super::decoder::Level;

/// One level's terms.
#[derive(Clone, Debug)]
pub struct LevelLoss<B: Backend> {
    /// `imitation_loss`, a 1-element tensor.
    pub il: Tensor<B, 1>,
    /// `interaction_loss(level k, level k-1)` for k >= 1.
    pub inter: Option<Tensor<B, 1>>,
    /// The joint best mode m* per sample.
    pub best_mode: Vec<usize>,
    /// Second-best minus best summed distance per sample (m).
    pub best_mode_gap: Vec<f64>,
    /// The masked means of m*, `[B, N, T, 2]`.
    pub best_mu: Tensor<B, 4>,
}

#[derive(Clone, Debug)]
pub struct LevelKLoss<B: Backend> {
    pub total: Tensor<B, 1>,
    pub levels: Vec<LevelLoss<B>>,
}

impl<B: Backend> LevelKLoss<B> {
    /// The loss's second return value: the last level's m* means `[B, N, T, 2]` (neighbour rows
    /// multiplied by the GT x-validity).
    pub fn results(&self) -> &Tensor<B, 4> {
        &self.levels.last().expect("at least level 0").best_mu
    }
}

/// `gt [B, N, T, >= 2]` (ego row 0) -> the neighbours' x-validity `[B, N-1, T]` as 1.0 / 0.0.
fn x_valid<B: Backend>(gt: &Tensor<B, 4>) -> Tensor<B, 3> {
    let [b, n, t, _] = gt.dims();
    let x: Tensor<B, 3> = gt
        .narrow(1, 1, n - 1)
        .narrow(3, 0, 1)
        .reshape([b, n - 1, t]);
    x.equal_elem(0.0).not().float()
}

/// The mean of every element, summed one dim at a time (each over at most ~100 terms): a flat f32
/// sum over the 38,500 NLL terms of up to ~1e4 each would drift by ~1e-6 relative, more than the
/// official loss's own f32 noise (README 7: <= 4.7e-7 absolute on values of ~12).
fn mean_all<B: Backend, const D: usize>(x: &Tensor<B, D>) -> Tensor<B, 1> {
    let n = x.numel();
    let mut s = x.clone();
    for d in (0..D).rev() {
        s = s.sum_dim(d);
    }
    s.reshape([1]).div_scalar(n as f64)
}

/// `||a - b||` over a last dim of 2.
fn norm2<B: Backend, const D: usize>(d: &Tensor<B, D>) -> Tensor<B, D> {
    d.square().sum_dim(D - 1).sqrt()
}

/// The index of the best value of `row` (the lowest with `lowest`, else the highest; the first
/// index on ties, as `torch.argmin` / `argmax`) and its margin over the runner-up (infinite for a
/// single value): how near a tie the choice was.
pub fn best_and_gap(row: &[f64], lowest: bool) -> (usize, f64) {
    // Negation is exact, so the lowest is the highest of the negated values.
    let sign = if lowest { -1.0 } else { 1.0 };
    let mut k = 0;
    for (j, v) in row.iter().enumerate() {
        if sign * v > sign * row[k] {
            k = j;
        }
    }
    let second = row
        .iter()
        .enumerate()
        .filter(|(j, _)| *j != k)
        .map(|(_, v)| sign * v)
        .fold(f64::NEG_INFINITY, f64::max);
    (k, sign * row[k] - second)
}

/// Joint best mode per sample from `traj [B, N, M, T, >= 2]` and `gt [B, N, T, >= 2]`, with the
/// gap to the second best.
pub fn best_modes<B: Backend>(traj: &Tensor<B, 5>, gt: &Tensor<B, 4>) -> (Vec<usize>, Vec<f64>) {
    let [b, n, m, t, _] = traj.dims();
    let device = traj.device();
    let steps: Vec<i64> = (4..t as i64).step_by(5).collect();
    let s = steps.len();
    let idx = IntTensor::from_vec(steps, [s], &device);
    let mu = traj.narrow(4, 0, 2).index_select(3, &idx);
    let g: Tensor<B, 5> = gt
        .narrow(3, 0, 2)
        .index_select(2, &idx)
        .reshape([b, n, 1, s, 2]);
    let dist: Tensor<B, 5> = norm2(&mu.sub(&g));
    let per: Vec<f64> = dist
        .reshape([b, n, m, s])
        .mean_dim(3)
        .sum_dim(1)
        .reshape([b, m])
        .to_vec_f64();
    let mut best = Vec::with_capacity(b);
    let mut gap = Vec::with_capacity(b);
    for row in per.chunks_exact(m) {
        let (k, g) = best_and_gap(row, true);
        best.push(k);
        gap.push(g);
    }
    (best, gap)
}

/// `imitation_loss` of `traj [B, N, M, T, 4]` (already masked), `scores [B, N, M]`,
/// `gt [B, N, T, >= 2]` with m* = `best` per sample. Returns (loss, m* means `[B, N, T, 2]`).
pub fn imitation_loss<B: Backend>(
    traj: &Tensor<B, 5>,
    scores: &Tensor<B, 3>,
    gt: &Tensor<B, 4>,
    best: &[usize],
    label_smoothing: f64,
) -> (Tensor<B, 1>, Tensor<B, 4>) {
    let [b, n, m, t, c] = traj.dims();
    let device = traj.device();
    let idx = IntTensor::from_vec(
        best.iter()
            .flat_map(|&k| std::iter::repeat_n(k as i64, n * t * c))
            .collect(),
        [b, n, 1, t, c],
        &device,
    );
    let sel: Tensor<B, 4> = traj.gather(2, &idx).reshape([b, n, t, c]);
    let mu = sel.narrow(3, 0, 2);
    let d = gt.narrow(3, 0, 2).sub(&mu);
    let log_std = sel.narrow(3, 2, 2).clamp(-2.0, 2.0);
    let z = d.div(&log_std.exp());
    let nll: Tensor<B, 3> = log_std
        .sum_dim(3)
        .add(&z.square().sum_dim(3).mul_scalar(0.5))
        .reshape([b, n, t]);
    let ego = nll.narrow(1, 0, 1);
    let mut loss = mean_all(&nll).add(&mean_all(&ego));
    // Label-smoothed cross-entropy toward m* for every agent row, mean over (B, N).
    let logp = scores.log_softmax(2);
    let eps = label_smoothing;
    let target: Vec<f32> = best
        .iter()
        .flat_map(|&k| {
            (0..n).flat_map(move |_| {
                (0..m).map(move |j| (eps / m as f64 + if j == k { 1.0 - eps } else { 0.0 }) as f32)
            })
        })
        .collect();
    let q = Tensor::from_vec(target, [b, n, m], &device);
    let ce = mean_all(&logp.mul(&q).sum_dim(2).neg());
    loss = loss.add(&ce);
    (loss, mu)
}

/// `1/(d+1)` where `d < 3` m, else 0 (the official "safety threshold").
fn potential<B: Backend, const D: usize>(d: &Tensor<B, D>) -> Tensor<B, D> {
    let close = d.lower_elem(3.0).float();
    d.add_scalar(1.0).recip().mul(&close)
}

/// `interaction_loss` of the means of level k (`traj`) against level k-1 (`last`), both
/// `[B, N, M, T, >= 2]`; `valid [B * (N-1)]`: each neighbour's validity.
pub fn interaction_loss<B: Backend>(
    traj: &Tensor<B, 5>,
    last: &Tensor<B, 5>,
    valid: &[bool],
) -> Tensor<B, 1> {
    let [b, n, m, t, _] = traj.dims();
    let device = traj.device();
    let r = (n - 1) * m;
    let p = traj.narrow(4, 0, 2);
    let lp: Tensor<B, 5> = last
        .narrow(1, 1, n - 1)
        .narrow(4, 0, 2)
        .reshape([b, 1, r, t, 2]);
    let far =
        |mask: Vec<bool>, shape: [usize; 4]| BoolTensor::<B, 4>::from_vec(mask, shape, &device);
    // Ego modes against every valid neighbour's previous modes.
    let ego: Tensor<B, 5> = p.narrow(1, 0, 1).reshape([b, m, 1, t, 2]);
    let d_ego: Tensor<B, 4> = norm2(&ego.sub(&lp)).reshape([b, m, r, t]);
    let ego_mask: Vec<bool> = (0..b)
        .flat_map(|bi| {
            (0..m).flat_map(move |_| {
                (0..r).flat_map(move |col| std::iter::repeat_n(!valid[bi * (n - 1) + col / m], t))
            })
        })
        .collect();
    let d_ego = d_ego.mask_fill(&far(ego_mask, [b, m, r, t]), 1000.0);
    let min_ego: Tensor<B, 3> = d_ego.min_dim(2).reshape([b, m, t]);
    let pf_ego = mean_all(&potential(&min_ego).sum_dim(2).sum_dim(1));
    // Each neighbour mode against the other valid neighbours' previous modes.
    let nbr: Tensor<B, 5> = p.narrow(1, 1, n - 1).reshape([b, r, 1, t, 2]);
    let d_nb: Tensor<B, 4> = norm2(&nbr.sub(&lp)).reshape([b, r, r, t]);
    let nb_mask: Vec<bool> = (0..b)
        .flat_map(|bi| {
            (0..r).flat_map(move |row| {
                (0..r).flat_map(move |col| {
                    let (i, j) = (row / m, col / m);
                    let off = !valid[bi * (n - 1) + i] || !valid[bi * (n - 1) + j] || i == j;
                    std::iter::repeat_n(off, t)
                })
            })
        })
        .collect();
    let d_nb = d_nb.mask_fill(&far(nb_mask, [b, r, r, t]), 1000.0);
    let min_nb: Tensor<B, 3> = d_nb.min_dim(2).reshape([b, r, t]);
    let pf_nb = mean_all(&potential(&min_nb).sum_dim(2).mean_dim(1));
    pf_ego.add(&pf_nb)
}

/// `level_k_loss` over every decoded level, with `gt [B, N, T, >= 2]` (row 0 the ego).
/// `forced[k]`, when given, replaces level k's m* (README 6).
pub fn level_k_loss<B: Backend>(
    levels: &[Level<B>],
    gt: &Tensor<B, 4>,
    forced: Option<&[Vec<usize>]>,
) -> LevelKLoss<B> {
    let trajs: Vec<Tensor<B, 5>> = levels.iter().map(|l| l.interactions.clone()).collect();
    let scores: Vec<Tensor<B, 3>> = levels.iter().map(|l| l.scores.clone()).collect();
    level_k_loss_of(&trajs, &scores, gt, forced)
}

/// [`level_k_loss`] from each level's trajectories `[B, N, M, T, 4]` and scores `[B, N, M]`.
pub fn level_k_loss_of<B: Backend>(
    trajs: &[Tensor<B, 5>],
    scores: &[Tensor<B, 3>],
    gt: &Tensor<B, 4>,
    forced: Option<&[Vec<usize>]>,
) -> LevelKLoss<B> {
    let [b, n, t, _] = gt.dims();
    let valid_x = x_valid(gt);
    let first: Vec<f64> = valid_x.narrow(2, 0, 1).reshape([b * (n - 1)]).to_vec_f64();
    let valid: Vec<bool> = first.iter().map(|&v| v > 0.5).collect();
    let vmask: Tensor<B, 5> = valid_x.reshape([b, n - 1, 1, t, 1]);
    let mut out = Vec::with_capacity(trajs.len());
    let mut total: Option<Tensor<B, 1>> = None;
    for (k, (traj, score)) in trajs.iter().zip(scores).enumerate() {
        let masked = Tensor::cat(
            &[traj.narrow(1, 0, 1), traj.narrow(1, 1, n - 1).mul(&vmask)],
            1,
        );
        let (mut best, gap) = best_modes(&masked, gt);
        if let Some(f) = forced.and_then(|f| f.get(k)) {
            best = f.clone();
        }
        let (il, best_mu) = imitation_loss(&masked, score, gt, &best, 0.2);
        let inter = (k >= 1).then(|| interaction_loss(traj, &trajs[k - 1], &valid));
        let term = match &inter {
            Some(i) => il.add(&i.mul_scalar(0.1)),
            None => il.clone(),
        };
        total = Some(match total {
            Some(s) => s.add(&term),
            None => term,
        });
        out.push(LevelLoss {
            il,
            inter,
            best_mode: best,
            best_mode_gap: gap,
            best_mu,
        });
    }
    LevelKLoss {
        total: total.unwrap_or_else(|| Tensor::zeros([1], &gt.device())),
        levels: out,
    }
}

/// `motion_metrics` (training-loop ADE/FDE), in f64 from host values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionMetrics {
    pub planner_ade: f64,
    pub planner_fde: f64,
    pub predictor_ade: f64,
    pub predictor_fde: f64,
}

/// From `results [B, N, T, 2]` (the loss's m* means, row 0 the plan) and `gt [B, N, T, c]`
/// (`c >= 2`), flat row-major.
pub fn motion_metrics(
    results: &[f64],
    gt: &[f64],
    b: usize,
    n: usize,
    t: usize,
    c: usize,
) -> MotionMetrics {
    let r = |bi: usize, i: usize, s: usize, k: usize| results[((bi * n + i) * t + s) * 2 + k];
    let g = |bi: usize, i: usize, s: usize, k: usize| gt[((bi * n + i) * t + s) * c + k];
    let (mut ade, mut fde) = (0.0, 0.0);
    for bi in 0..b {
        for s in 0..t {
            let d = (r(bi, 0, s, 0) - g(bi, 0, s, 0)).hypot(r(bi, 0, s, 1) - g(bi, 0, s, 1));
            ade += d;
            if s + 1 == t {
                fde += d;
            }
        }
    }
    let (mut pade, mut pfde, mut count) = (0.0, 0.0, 0usize);
    for bi in 0..b {
        for i in 1..n {
            if g(bi, i, 0, 0) == 0.0 {
                continue;
            }
            let mut sum = 0.0;
            let mut last = 0.0;
            for s in 0..t {
                let (gx, gy) = (g(bi, i, s, 0), g(bi, i, s, 1));
                let px = if gx != 0.0 { r(bi, i, s, 0) } else { 0.0 };
                let py = if gy != 0.0 { r(bi, i, s, 1) } else { 0.0 };
                last = (px - gx).hypot(py - gy);
                sum += last;
            }
            pade += sum / t as f64;
            pfde += last;
            count += 1;
        }
    }
    let cnt = count.max(1) as f64;
    MotionMetrics {
        planner_ade: ade / (b * t) as f64,
        planner_fde: fde / b as f64,
        predictor_ade: pade / cnt,
        predictor_fde: pfde / cnt,
    }
}

#[cfg(test)]
mod tests {
    use super::best_and_gap;

    #[test]
    fn best_and_gap_picks_the_first_extreme_and_its_margin() {
        let row = [3.0, 1.0, 4.0, 1.0, 0.5 + 0.5];
        assert_eq!(
            best_and_gap(&row, true),
            (1, 0.0),
            "first of the tied lowest"
        );
        assert_eq!(best_and_gap(&row, false), (2, 1.0));
        assert_eq!(best_and_gap(&[2.0, 2.5], true), (0, 0.5));
        assert_eq!(best_and_gap(&[7.0], false), (0, f64::INFINITY));
        assert_eq!(best_and_gap(&[7.0], true), (0, f64::INFINITY));
    }
}
