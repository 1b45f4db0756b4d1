//! GameFormer's open-loop test metrics of one sample (`open_loop_planning/open_loop_test.py`,
//! `utils/open_loop_test_utils.py`; `reference/gameformer_dipp.md` section 2.1; fixture README
//! 4.5), on the last level's outputs, in f64 on the host:
//!
//! - each agent's mode is its own argmax score (first index on ties), its means are its prediction;
//!   the plan is the ego's, with the heading `atan2(dy, max(dx, 1e-3))` of the step differences
//!   from the current (0, 0);
//! - collision: at any step, the plan's circles against those of a neighbour's **logged** GT state
//!   (x != 0), closer than `(W_ego + W_i) / sqrt(3.8)`; circles along the heading axis at offsets
//!   `(L - W) / 2` (2 for L < 4, 3 below 8, else 5), sizes from the current states;
//! - miss: some plan point farther than 4.5 m from every GT ego point (no time alignment);
//! - planning error per step; prediction ADE/FDE over the neighbours valid (x != 0) at the first
//!   step, errors multiplied by the step's x-validity (`check_agent_prediction`).

/// One sample's metrics.
#[derive(Clone, Debug, PartialEq)]
pub struct OpenLoopMetrics {
    /// Argmax mode per agent.
    pub best_mode: Vec<usize>,
    /// Top-1 minus top-2 score per agent.
    pub best_mode_gap: Vec<f64>,
    /// `[T]` of (x, y, heading).
    pub plan: Vec<[f64; 3]>,
    /// `[N-1][T]` of (x, y), the selected means (not masked).
    pub predictions: Vec<Vec<[f64; 2]>>,
    pub collision: bool,
    pub miss: bool,
    /// `[T]`: `||plan_t - gt_ego_t||`.
    pub plan_error: Vec<f64>,
    /// `NaN` when no neighbour is valid (as the official `np.mean([])`).
    pub pred_ade: f64,
    pub pred_fde: f64,
}

/// Shapes of one sample's tensors.
#[derive(Clone, Copy, Debug)]
pub struct Dims {
    /// Agents (ego + neighbours).
    pub n: usize,
    pub modes: usize,
    pub t: usize,
    /// History steps.
    pub hist: usize,
}

/// Circle centres of a box at (x, y, yaw) with length `l` and width `w`.
fn circles(x: f64, y: f64, l: f64, w: f64, yaw: f64) -> Vec<[f64; 2]> {
    let (c, s) = (yaw.cos(), yaw.sin());
    let d = (l - w) / 2.0;
    let at = |k: f64| [x + k * d * c, y + k * d * s];
    if l < 4.0 {
        vec![at(-1.0), at(1.0)]
    } else if l < 8.0 {
        vec![[x, y], at(-1.0), at(1.0)]
    } else {
        vec![[x, y], at(-1.0), at(1.0), at(-0.5), at(0.5)]
    }
}

/// The metrics of one sample: `traj [N, M, T, 4]`, `scores [N, M]` (last level), `ego [hist, 9]`,
/// `neighbors [N-1, hist, 9]`, `gt [N, T, 5]` (row 0 the ego), all flat row-major.
pub fn open_loop_metrics(
    traj: &[f64],
    scores: &[f64],
    ego: &[f64],
    neighbors: &[f64],
    gt: &[f64],
    dims: Dims,
) -> OpenLoopMetrics {
    let Dims { n, modes, t, hist } = dims;
    let mut best_mode = Vec::with_capacity(n);
    let mut best_mode_gap = Vec::with_capacity(n);
    for row in scores.chunks_exact(modes) {
        let (k, gap) = super::loss::best_and_gap(row, false);
        best_mode.push(k);
        best_mode_gap.push(gap);
    }
    let mean = |i: usize, s: usize| {
        let at = ((i * modes + best_mode[i]) * t + s) * 4;
        [traj[at], traj[at + 1]]
    };
    let g = |i: usize, s: usize, c: usize| gt[(i * t + s) * 5 + c];

    let mut plan = Vec::with_capacity(t);
    let mut prev = [0.0, 0.0];
    for s in 0..t {
        let p = mean(0, s);
        let (dx, dy) = (p[0] - prev[0], p[1] - prev[1]);
        plan.push([p[0], p[1], dy.atan2(dx.max(1e-3))]);
        prev = p;
    }
    let predictions: Vec<Vec<[f64; 2]>> = (1..n)
        .map(|i| (0..t).map(|s| mean(i, s)).collect())
        .collect();

    // Sizes (L, W) from the current states.
    let ego_lw = [ego[(hist - 1) * 9 + 5], ego[(hist - 1) * 9 + 6]];
    let nb_lw = |i: usize| {
        let at = (i * hist + hist - 1) * 9;
        [neighbors[at + 5], neighbors[at + 6]]
    };
    let mut collision = false;
    for (s, p) in plan.iter().enumerate() {
        let ego_c = circles(p[0], p[1], ego_lw[0], ego_lw[1], p[2]);
        for i in 0..n - 1 {
            if g(i + 1, s, 0) == 0.0 {
                continue;
            }
            let [l, w] = nb_lw(i);
            let other = circles(g(i + 1, s, 0), g(i + 1, s, 1), l, w, g(i + 1, s, 2));
            let tau = (ego_lw[1] + w) / 3.8f64.sqrt();
            let hit = ego_c
                .iter()
                .any(|a| other.iter().any(|b| (a[0] - b[0]).hypot(a[1] - b[1]) < tau));
            collision |= hit;
        }
    }
    let miss = plan.iter().any(|p| {
        (0..t)
            .map(|s| (p[0] - g(0, s, 0)).hypot(p[1] - g(0, s, 1)))
            .fold(f64::INFINITY, f64::min)
            > 4.5
    });
    let plan_error = plan
        .iter()
        .enumerate()
        .map(|(s, p)| (p[0] - g(0, s, 0)).hypot(p[1] - g(0, s, 1)))
        .collect();
    let (mut ade, mut fde) = (Vec::new(), Vec::new());
    for (i, pred) in predictions.iter().enumerate() {
        if g(i + 1, 0, 0) == 0.0 {
            continue;
        }
        let err: Vec<f64> = pred
            .iter()
            .enumerate()
            .map(|(s, q)| {
                let e = (q[0] - g(i + 1, s, 0)).hypot(q[1] - g(i + 1, s, 1));
                if g(i + 1, s, 0) != 0.0 {
                    e
                } else {
                    0.0
                }
            })
            .collect();
        ade.push(err.iter().sum::<f64>() / t as f64);
        fde.push(err[t - 1]);
    }
    let avg = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    OpenLoopMetrics {
        best_mode,
        best_mode_gap,
        plan,
        predictions,
        collision,
        miss,
        plan_error,
        pred_ade: avg(&ade),
        pred_fde: avg(&fde),
    }
}
