//! Finite-difference gradcheck (f64, tolerances in ptr_core::testing::gradcheck) of every backward
//! rule of `Autodiff<CpuBackend<f64>>`, and a coverage test that fails when a rule in
//! `ptr_core::autodiff::rules::backward_ops()` is not exercised by any check here.

use ptr_backend_cpu::{CpuBackend, CpuDevice};
use ptr_core::autodiff::rules::backward_ops;
use ptr_core::prelude::*;
use ptr_core::testing::gradcheck::{check, Flat, Input};
use std::collections::HashSet;

type C = CpuBackend<f64>;
type A = Autodiff<C>;
type Rules = HashSet<&'static str>;

const DEV: CpuDevice = CpuDevice;

fn r(shape: &[usize], seed: u64) -> Input {
    Input::random(shape, seed, -1.5, 1.5)
}

fn pos(shape: &[usize], seed: u64) -> Input {
    Input::random(shape, seed, 0.3, 2.0)
}

fn t2(x: &Flat<C>, s: [usize; 2]) -> Tensor<A, 2> {
    x.reshape(s)
}
fn t3(x: &Flat<C>, s: [usize; 3]) -> Tensor<A, 3> {
    x.reshape(s)
}
fn t4(x: &Flat<C>, s: [usize; 4]) -> Tensor<A, 4> {
    x.reshape(s)
}
fn flat<const D: usize>(y: Tensor<A, D>) -> Flat<C> {
    let n = y.numel();
    y.reshape([n])
}

fn unary() -> Rules {
    let mut all = Rules::new();
    for op in UnaryOp::ALL {
        let inp = match op {
            UnaryOp::Log | UnaryOp::Sqrt | UnaryOp::Recip | UnaryOp::Log1p => pos(&[2, 3], 1),
            // Away from integers (and .5 for round) so the zero derivative holds under +-h.
            UnaryOp::Floor | UnaryOp::Ceil | UnaryOp::Round => {
                Input::values(&[4], vec![0.2, 1.3, -0.7, 2.1])
            }
            UnaryOp::Abs | UnaryOp::Sign => Input::values(&[4], vec![0.4, -1.3, 0.7, -0.2]),
            _ => r(&[2, 3], 2),
        };
        all.extend(check::<C>(op.name(), &[inp], &DEV, |x| x[0].unary(op)));
    }
    all
}

fn binary() -> Rules {
    let mut all = Rules::new();
    for op in BinaryOp::ALL {
        let (a, b) = match op {
            BinaryOp::Pow => (pos(&[2, 3], 3), r(&[1, 3], 4)),
            BinaryOp::Div => (r(&[2, 3], 3), pos(&[1, 3], 4)),
            _ => (r(&[2, 3], 3), r(&[1, 3], 4)),
        };
        all.extend(check::<C>(op.name(), &[a.clone(), b.clone()], &DEV, |x| {
            flat(t2(&x[0], [2, 3]).binary(&t2(&x[1], [1, 3]), op))
        }));
        // Broadcast on the other side too.
        if op != BinaryOp::Pow && op != BinaryOp::Div {
            all.extend(check::<C>(op.name(), &[b, a], &DEV, |x| {
                flat(t2(&x[0], [1, 3]).binary(&t2(&x[1], [2, 3]), op))
            }));
        }
    }
    all
}

fn scalar() -> Rules {
    let mut all = Rules::new();
    for op in ScalarOp::ALL {
        let inp = if matches!(op, ScalarOp::RDiv | ScalarOp::Pow) {
            pos(&[5], 5)
        } else {
            r(&[5], 5)
        };
        all.extend(check::<C>(op.name(), &[inp], &DEV, |x| {
            x[0].scalar_op(1.7, op)
        }));
    }
    all
}

fn elementwise_misc() -> Rules {
    let mut all = Rules::new();
    let x = Input::values(&[6], vec![-1.2, -0.3, 0.2, 0.7, 1.1, 0.45]);
    all.extend(check::<C>("clamp", std::slice::from_ref(&x), &DEV, |x| {
        x[0].clamp(-0.5, 0.5)
    }));
    all.extend(check::<C>(
        "where",
        &[r(&[2, 3], 6), r(&[1, 3], 7)],
        &DEV,
        |x| {
            let c = BoolTensor::<A, 2>::from_vec(
                vec![true, false, true, false, false, true],
                [2, 3],
                &DEV,
            );
            flat(Tensor::where_cond(
                &c,
                &t2(&x[0], [2, 3]),
                &t2(&x[1], [1, 3]).expand([2, 3]),
            ))
        },
    ));
    all.extend(check::<C>(
        "where broadcast",
        &[r(&[2, 3], 6), r(&[1, 3], 7)],
        &DEV,
        |x| {
            let c = BoolTensor::<A, 2>::from_vec(vec![true, false], [2, 1], &DEV);
            flat(Tensor::where_cond(
                &c,
                &t2(&x[0], [2, 3]),
                &t2(&x[1], [1, 3]),
            ))
        },
    ));
    all.extend(check::<C>("mask_fill", &[r(&[2, 3], 8)], &DEV, |x| {
        let m = BoolTensor::<A, 2>::from_vec(vec![false, true, false], [1, 3], &DEV);
        flat(t2(&x[0], [2, 3]).mask_fill(&m, 3.0))
    }));
    all
}

fn matmul() -> Rules {
    let mut all = Rules::new();
    all.extend(check::<C>(
        "matmul batched broadcast",
        &[r(&[2, 1, 3, 4], 9), r(&[1, 2, 4, 2], 10)],
        &DEV,
        |x| flat(t4(&x[0], [2, 1, 3, 4]).matmul(&t4(&x[1], [1, 2, 4, 2]))),
    ));
    all.extend(check::<C>(
        "matmul linear",
        &[r(&[2, 3, 4], 11), r(&[1, 4, 5], 12)],
        &DEV,
        |x| flat(t3(&x[0], [2, 3, 4]).matmul(&t3(&x[1], [1, 4, 5]))),
    ));
    for (ta, tb) in [(false, true), (true, false), (true, true)] {
        let sa = if ta { [2, 4, 3] } else { [2, 3, 4] };
        let sb = if tb { [2, 5, 4] } else { [2, 4, 5] };
        all.extend(check::<C>(
            "matmul_t",
            &[r(&sa, 13), r(&sb, 14)],
            &DEV,
            move |x| flat(t3(&x[0], sa).matmul_t(&t3(&x[1], sb), ta, tb)),
        ));
    }
    all
}

fn layout() -> Rules {
    let mut all = Rules::new();
    all.extend(check::<C>(
        "reshape+permute",
        &[r(&[2, 3, 4], 15)],
        &DEV,
        |x| flat(t3(&x[0], [2, 3, 4]).permute([2, 0, 1])),
    ));
    all.extend(check::<C>("slice", &[r(&[3, 4], 16)], &DEV, |x| {
        flat(t2(&x[0], [3, 4]).slice(&[1..3, 0..3]))
    }));
    all.extend(check::<C>(
        "slice_assign",
        &[r(&[3, 4], 17), r(&[2, 2], 18)],
        &DEV,
        |x| flat(t2(&x[0], [3, 4]).slice_assign(&[1..3, 2..4], &t2(&x[1], [2, 2]))),
    ));
    all.extend(check::<C>(
        "cat",
        &[r(&[2, 3], 19), r(&[2, 1], 20)],
        &DEV,
        |x| flat(Tensor::cat(&[t2(&x[0], [2, 3]), t2(&x[1], [2, 1])], 1)),
    ));
    all.extend(check::<C>("expand", &[r(&[2, 1], 21)], &DEV, |x| {
        flat(t2(&x[0], [2, 1]).expand([2, 4]))
    }));
    all
}

fn reductions() -> Rules {
    let mut all = Rules::new();
    for dim in 0..3 {
        all.extend(check::<C>(
            "sum_dim",
            &[r(&[2, 3, 4], 22)],
            &DEV,
            move |x| flat(t3(&x[0], [2, 3, 4]).sum_dim(dim)),
        ));
        all.extend(check::<C>(
            "max_dim",
            &[r(&[2, 3, 4], 23)],
            &DEV,
            move |x| flat(t3(&x[0], [2, 3, 4]).max_dim(dim)),
        ));
        all.extend(check::<C>("cumsum", &[r(&[2, 3, 4], 24)], &DEV, move |x| {
            flat(t3(&x[0], [2, 3, 4]).cumsum(dim))
        }));
        all.extend(check::<C>(
            "mean_dim+var_dim",
            &[r(&[2, 3, 4], 25)],
            &DEV,
            move |x| {
                let t = t3(&x[0], [2, 3, 4]);
                flat(t.mean_dim(dim) + t.var_dim(dim))
            },
        ));
    }
    all.extend(check::<C>("min_dim", &[r(&[3, 4], 26)], &DEV, |x| {
        flat(t2(&x[0], [3, 4]).min_dim(1))
    }));
    all
}

fn indexing() -> Rules {
    let mut all = Rules::new();
    all.extend(check::<C>("gather", &[r(&[2, 4, 3], 27)], &DEV, |x| {
        let idx =
            IntTensor::<A, 3>::from_vec(vec![3, 0, 1, 1, 1, 2, 0, 3, 3, 2, 2, 0], [2, 2, 3], &DEV);
        flat(t3(&x[0], [2, 4, 3]).gather(1, &idx))
    }));
    all.extend(check::<C>(
        "scatter_add",
        &[r(&[2, 4], 28), r(&[2, 3], 29)],
        &DEV,
        |x| {
            let idx = IntTensor::<A, 2>::from_vec(vec![0, 3, 0, 2, 2, 1], [2, 3], &DEV);
            flat(t2(&x[0], [2, 4]).scatter_add(1, &idx, &t2(&x[1], [2, 3])))
        },
    ));
    all.extend(check::<C>("index_select", &[r(&[3, 4], 30)], &DEV, |x| {
        let idx = IntTensor::<A, 1>::from_vec(vec![2, 0, 2], [3], &DEV);
        let a = flat(t2(&x[0], [3, 4]).index_select(0, &idx));
        let b =
            flat(t2(&x[0], [3, 4]).index_select(1, &IntTensor::from_vec(vec![1, 1, 3], [3], &DEV)));
        Tensor::cat(&[a, b], 0)
    }));
    all.extend(check::<C>("sort", &[r(&[3, 5], 31)], &DEV, |x| {
        flat(t2(&x[0], [3, 5]).sort(1, true).0)
    }));
    all.extend(check::<C>("topk", &[r(&[3, 5], 32)], &DEV, |x| {
        flat(t2(&x[0], [3, 5]).topk(2, 1, false).0)
    }));
    all
}

fn activations() -> Rules {
    let mut all = Rules::new();
    // Values away from 0 (the kink of relu and elu).
    let x = Input::values(&[8], vec![-2.1, -1.2, -0.4, -0.1, 0.15, 0.6, 1.3, 2.4]);
    all.extend(check::<C>("tanh", std::slice::from_ref(&x), &DEV, |x| {
        x[0].tanh()
    }));
    all.extend(check::<C>("sigmoid", std::slice::from_ref(&x), &DEV, |x| {
        x[0].sigmoid()
    }));
    all.extend(check::<C>("relu", std::slice::from_ref(&x), &DEV, |x| {
        x[0].relu()
    }));
    all.extend(check::<C>("gelu", std::slice::from_ref(&x), &DEV, |x| {
        x[0].gelu()
    }));
    all.extend(check::<C>("elu", std::slice::from_ref(&x), &DEV, |x| {
        x[0].elu(0.7)
    }));
    all.extend(check::<C>("softplus", &[x], &DEV, |x| x[0].softplus()));
    all
}

fn softmax_family() -> Rules {
    let mut all = Rules::new();
    for dim in [0, 2] {
        all.extend(check::<C>(
            "softmax",
            &[r(&[2, 3, 4], 33)],
            &DEV,
            move |x| flat(t3(&x[0], [2, 3, 4]).softmax(dim)),
        ));
        all.extend(check::<C>(
            "log_softmax",
            &[r(&[2, 3, 4], 34)],
            &DEV,
            move |x| flat(t3(&x[0], [2, 3, 4]).log_softmax(dim)),
        ));
    }
    all.extend(check::<C>("masked_softmax", &[r(&[2, 4], 35)], &DEV, |x| {
        let m = BoolTensor::<A, 2>::from_vec(
            vec![false, true, false, false, true, true, true, true],
            [2, 4],
            &DEV,
        );
        flat(t2(&x[0], [2, 4]).masked_softmax(&m, 1))
    }));
    all
}

fn layer_norm_rule() -> Rules {
    let mut all = Rules::new();
    all.extend(check::<C>(
        "layer_norm affine",
        &[r(&[3, 5], 36), pos(&[5], 37), r(&[5], 38)],
        &DEV,
        |x| {
            flat(layer_norm(
                &t2(&x[0], [3, 5]),
                Some(&x[1]),
                Some(&x[2]),
                1e-5,
            ))
        },
    ));
    all.extend(check::<C>(
        "layer_norm plain",
        &[r(&[3, 5], 39)],
        &DEV,
        |x| flat(layer_norm(&t2(&x[0], [3, 5]), None, None, 1e-5)),
    ));
    all.extend(check::<C>(
        "layer_norm beta only",
        &[r(&[3, 5], 40), r(&[5], 41)],
        &DEV,
        |x| flat(layer_norm(&t2(&x[0], [3, 5]), None, Some(&x[1]), 1e-5)),
    ));
    all
}

fn composites() -> Rules {
    let mut all = Rules::new();
    all.extend(check::<C>(
        "attention key padding",
        &[
            r(&[1, 2, 3, 4], 42),
            r(&[1, 2, 5, 4], 43),
            r(&[1, 2, 5, 3], 44),
        ],
        &DEV,
        |x| {
            let kp =
                BoolTensor::<A, 2>::from_vec(vec![false, true, false, false, true], [1, 5], &DEV);
            flat(attention(
                &t4(&x[0], [1, 2, 3, 4]),
                &t4(&x[1], [1, 2, 5, 4]),
                &t4(&x[2], [1, 2, 5, 3]),
                Mask::KeyPadding(&kp),
                None,
            ))
        },
    ));
    all.extend(check::<C>(
        "attention additive",
        &[
            r(&[1, 1, 3, 4], 45),
            r(&[1, 1, 3, 4], 46),
            r(&[1, 1, 3, 2], 47),
            r(&[1, 1, 3, 3], 48),
        ],
        &DEV,
        |x| {
            flat(attention(
                &t4(&x[0], [1, 1, 3, 4]),
                &t4(&x[1], [1, 1, 3, 4]),
                &t4(&x[2], [1, 1, 3, 2]),
                Mask::Additive(&t4(&x[3], [1, 1, 3, 3])),
                Some(0.5),
            ))
        },
    ));
    all.extend(check::<C>(
        "attention no mask",
        &[
            r(&[2, 1, 3, 2], 60),
            r(&[2, 1, 4, 2], 61),
            r(&[2, 1, 4, 3], 62),
        ],
        &DEV,
        |x| {
            flat(attention(
                &t4(&x[0], [2, 1, 3, 2]),
                &t4(&x[1], [2, 1, 4, 2]),
                &t4(&x[2], [2, 1, 4, 3]),
                Mask::None,
                Some(0.8),
            ))
        },
    ));
    // A constant additive mask (with an excluded entry) and key padding: the fused rule.
    all.extend(check::<C>(
        "attention both masks, constant additive",
        &[
            r(&[2, 2, 3, 2], 63),
            r(&[2, 2, 4, 2], 64),
            r(&[2, 2, 4, 2], 65),
        ],
        &DEV,
        |x| {
            let kp = BoolTensor::<A, 2>::from_vec(
                vec![false, true, false, false, true, true, true, true],
                [2, 4],
                &DEV,
            );
            let mut add: Vec<f64> = (0..12).map(|i| (i as f64 * 0.37).sin()).collect();
            add[5] = f64::NEG_INFINITY;
            let add = Tensor::<A, 4>::from_vec(add, [1, 1, 3, 4], &DEV);
            flat(attention(
                &t4(&x[0], [2, 2, 3, 2]),
                &t4(&x[1], [2, 2, 4, 2]),
                &t4(&x[2], [2, 2, 4, 2]),
                Mask::Both(&kp, &add),
                None,
            ))
        },
    ));
    all.extend(check::<C>("masked_max", &[r(&[2, 3, 2], 49)], &DEV, |x| {
        let v = BoolTensor::<A, 3>::from_vec(
            vec![true, false, true, false, true, true],
            [2, 3, 1],
            &DEV,
        );
        flat(t3(&x[0], [2, 3, 2]).masked_max(&v, 1))
    }));
    // Gather attention: a -1 entry, a repeated row (accumulation into dk/dv), a keyless query;
    // without and with a dropout multiplier on the weights (dropped and doubled entries).
    for (name, dropout, seed) in [
        ("gather_attention", false, 52),
        ("gather_attention with dropout", true, 55),
    ] {
        all.extend(check::<C>(
            name,
            &[
                r(&[2, 3, 2, 3], seed),
                r(&[2, 4, 2, 3], seed + 1),
                r(&[2, 4, 2, 2], seed + 2),
            ],
            &DEV,
            |x| {
                let idx = IntTensor::<A, 3>::from_vec(
                    vec![0, 2, -1, 1, 1, 3, -1, -1, -1, 3, 0, 1, 2, -1, 0, 1, 2, 3],
                    [2, 3, 3],
                    &DEV,
                );
                let p = |t: Tensor<A, 4>| t.into_primitive();
                let drop = dropout.then(|| {
                    let d: Vec<f64> = (0..36)
                        .map(|i| if i % 4 == 1 { 0.0 } else { 2.0 })
                        .collect();
                    p(Tensor::<A, 4>::from_vec(d, [2, 3, 3, 2], &DEV))
                });
                flat(Tensor::<A, 4>::from_primitive(A::float_gather_attention(
                    p(t4(&x[0], [2, 3, 2, 3])),
                    p(t4(&x[1], [2, 4, 2, 3])),
                    p(t4(&x[2], [2, 4, 2, 2])),
                    idx.into_primitive(),
                    0.7,
                    drop,
                )))
            },
        ));
    }
    all.extend(check::<C>(
        "knn distances",
        &[r(&[1, 2, 2], 50), r(&[1, 4, 2], 51)],
        &DEV,
        |x| flat(knn(&t3(&x[0], [1, 2, 2]), &t3(&x[1], [1, 4, 2]), None, 2).0),
    ));
    all
}

const CHECKS: &[(&str, fn() -> Rules)] = &[
    ("unary", unary),
    ("binary", binary),
    ("scalar", scalar),
    ("elementwise_misc", elementwise_misc),
    ("matmul", matmul),
    ("layout", layout),
    ("reductions", reductions),
    ("indexing", indexing),
    ("activations", activations),
    ("softmax_family", softmax_family),
    ("layer_norm", layer_norm_rule),
    ("composites", composites),
];

macro_rules! gradcheck_tests {
    ($($name:ident),*) => {$(
        #[test]
        fn $name() {
            super::$name();
        }
    )*};
}

mod each {
    gradcheck_tests!(
        unary,
        binary,
        scalar,
        elementwise_misc,
        matmul,
        layout,
        reductions,
        indexing,
        activations,
        softmax_family,
        layer_norm_rule,
        composites
    );
}

#[test]
fn every_backward_rule_is_gradchecked() {
    let mut covered = Rules::new();
    for (_, f) in CHECKS {
        covered.extend(f());
    }
    let registry: Rules = backward_ops().into_iter().collect();
    let missing: Vec<_> = registry.difference(&covered).collect();
    assert!(
        missing.is_empty(),
        "backward rules without a gradcheck: {missing:?}"
    );
    let unknown: Vec<_> = covered.difference(&registry).collect();
    assert!(
        unknown.is_empty(),
        "rules that ran but are not in the registry: {unknown:?}"
    );
}
