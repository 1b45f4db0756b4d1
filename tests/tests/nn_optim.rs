//! Learning-rate schedules (MTR's step decay with its floor, a lambda schedule) and AdamW's
//! behaviour on a quadratic (it converges; frozen parameters without gradients are left alone).

mod nn_common;

use nn_common::*;
use ptr_core::backend::Backend;
use ptr_core::nn::{AutodiffModule, Param};
use ptr_core::optim::{AdamW, AdamWConfig, LambdaLr, LrSchedule, StepDecay};
use ptr_core::tensor::Tensor;

#[test]
fn step_decay_follows_mtr() {
    let s = StepDecay::mtr(1e-4);
    let want = [
        (0.0, 1e-4),
        (21.9, 1e-4),
        (22.0, 5e-5),
        (25.0, 2.5e-5),
        (28.0, 6.25e-6),
    ];
    for (e, lr) in want {
        assert!(
            (s.lr(e) - lr).abs() < 1e-12,
            "epoch {e}: {} vs {lr}",
            s.lr(e)
        );
    }
    let floor = StepDecay {
        base_lr: 1.0,
        milestones: (1..20).map(|i| i as f64).collect(),
        gamma: 0.5,
        min_factor: 0.01,
    };
    assert_eq!(floor.lr(19.0), 0.01);
    let l = LambdaLr {
        base_lr: 2.0,
        f: |e: f64| 1.0 / (1.0 + e),
    };
    assert_eq!(l.lr(3.0), 0.5);
}

#[test]
fn adamw_minimises_a_quadratic_and_skips_params_without_grads() {
    #[derive(Clone, Debug)]
    struct Q<B: Backend> {
        x: Param<B, 1>,
        frozen: Param<B, 1>,
    }
    ptr_core::impl_module!(Q { x, frozen });
    let mut m = Q::<Ad> {
        x: Param::new(Tensor::from_vec(vec![3.0, -2.0], [2], &dev())),
        frozen: Param::new(Tensor::from_vec(vec![1.0], [1], &dev())),
    }
    .require_grad();
    let mut opt = AdamW::<Ad>::new(AdamWConfig {
        weight_decay: 0.0,
        ..Default::default()
    });
    for _ in 0..500 {
        let target = Tensor::<Ad, 1>::from_vec(vec![1.0, 0.5], [2], &dev());
        let g = m.x.val().sub(&target).square().sum().backward();
        assert_eq!(opt.step(0.05, &mut m, &g), 1);
    }
    assert_close("x", &m.x.val().to_vec_f64(), &[1.0, 0.5], 0.0, 1e-2);
    assert_eq!(m.frozen.val().to_vec_f64(), vec![1.0]);
    assert!(!opt.state.contains_key("frozen"));
}
