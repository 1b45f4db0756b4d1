//! f64 central-difference gradchecks of every layer and loss, with respect to parameters and
//! inputs, including masked batch norm (padded rows) and local attention with padded neighbours.
//! Tolerance and step: see `nn_common::gradcheck`.

mod nn_common;

use nn_common::*;
use ptr_core::nn::conditional_attention::{ConditionalCrossAttentionConfig, CrossKeys};
use ptr_core::nn::loss::{cross_entropy, gaussian_nll_clamped, l1_loss, smooth_l1_loss, Reduction};
use ptr_core::nn::transformer::{Attend, EncoderLayerConfig};
use ptr_core::nn::{
    knn_neighbours, sine_embed, BatchNormConfig, Dropout, EmbeddingConfig, LayerNormConfig,
    LinearConfig, MhaConfig, MlpConfig, Module, PolylineEncoderConfig,
};
use ptr_core::tensor::{BoolTensor, IntTensor, Tensor};
use rand::rngs::StdRng;
use rand::SeedableRng;

type T1 = Tensor<Ad64, 1>;

fn rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

/// `sum(y * w)` for fixed pseudo-random weights `w`: a scalar whose gradient is generic.
fn wsum<const D: usize>(y: &Tensor<Ad64, D>, seed: u64) -> T1 {
    let w = Tensor::<Ad64, D>::from_vec(rand_vec(y.numel(), -1.0, 1.0, seed), y.dims(), &dev());
    y.mul(&w).sum()
}

/// A bool tensor from a pattern.
fn mask<const D: usize>(v: Vec<bool>, s: [usize; D]) -> BoolTensor<Ad64, D> {
    BoolTensor::from_vec(v, s, &dev())
}

#[test]
fn linear() {
    let m = LinearConfig::new(4, 3).init::<Ad64>(&dev(), &mut rng(1));
    gradcheck(
        "linear",
        m,
        &[rand_vec(2 * 5 * 4, -1.0, 1.0, 2)],
        true,
        |m, x| wsum(&m.forward(&x[0].reshape([2, 5, 4])), 3),
    );
}

#[test]
fn layer_norm() {
    let mut m = LayerNormConfig::new(5).init::<Ad64>(&dev());
    m.weight = ptr_core::nn::Param::new(Tensor::from_vec(rand_vec(5, 0.5, 1.5, 9), [5], &dev()));
    gradcheck(
        "layer_norm",
        m,
        &[rand_vec(3 * 5, -2.0, 2.0, 4)],
        true,
        |m, x| wsum(&m.forward(&x[0].reshape([3, 5])), 5),
    );
}

#[test]
fn batch_norm_masked_training() {
    let m = BatchNormConfig::new(3).init::<Ad64>(&dev());
    let valid = vec![true, false, true, true, false, true, true];
    gradcheck(
        "batch_norm masked",
        m,
        &[rand_vec(7 * 3, -2.0, 2.0, 6)],
        true,
        move |m, x| {
            let v = mask(valid.clone(), [7, 1]);
            let y = m.forward_masked(&x[0].reshape([7, 3]), Some(&v));
            wsum(&y.mask_fill(&v.not(), 0.0), 7)
        },
    );
}

#[test]
fn batch_norm_eval() {
    let m = BatchNormConfig::new(3).init::<Ad64>(&dev());
    let _ = m.forward(&Tensor::<Ad64, 2>::from_vec(
        rand_vec(12, -1.0, 3.0, 1),
        [4, 3],
        &dev(),
    ));
    let m = m.eval();
    gradcheck(
        "batch_norm eval",
        m,
        &[rand_vec(4 * 3, -2.0, 2.0, 8)],
        true,
        |m, x| wsum(&m.forward(&x[0].reshape([4, 3])), 9),
    );
}

#[test]
fn mlp_masked_with_norm() {
    let m = MlpConfig::new(3, &[4, 2]).init::<Ad64>(&dev(), &mut rng(2));
    let valid = vec![true, true, false, true, true, false];
    gradcheck(
        "mlp",
        m,
        &[rand_vec(6 * 3, -2.0, 2.0, 10)],
        true,
        move |m, x| {
            let v = mask(valid.clone(), [2, 3, 1]);
            wsum(&m.forward_masked(&x[0].reshape([2, 3, 3]), Some(&v)), 11)
        },
    );
}

#[test]
fn mlp_without_norm() {
    let m = MlpConfig::new(3, &[4, 2])
        .with_norm(false)
        .init::<Ad64>(&dev(), &mut rng(3));
    gradcheck(
        "mlp no norm",
        m,
        &[rand_vec(5 * 3, -2.0, 2.0, 12)],
        true,
        |m, x| wsum(&m.forward(&x[0].reshape([5, 3])), 13),
    );
}

#[test]
fn embedding() {
    let m = EmbeddingConfig::new(5, 3)
        .with_padding_idx(0)
        .init::<Ad64>(&dev(), &mut rng(4));
    gradcheck("embedding", m, &[], true, |m, _| {
        let ids = IntTensor::<Ad64, 2>::from_vec(vec![1, 0, 4, 4, 2, 1], [2, 3], &dev());
        wsum(&m.forward::<2, 3>(&ids), 14)
    });
}

#[test]
fn dropout_training() {
    // Dropout is linear in x given its mask; the checker replays the same seeded masks.
    #[derive(Clone, Debug)]
    struct D<B: ptr_core::backend::Backend> {
        d: Dropout,
        _b: std::marker::PhantomData<B>,
    }
    ptr_core::impl_module!(D { d });
    let m = D::<Ad64> {
        d: Dropout::new(0.4, &mut rng(5)),
        _b: std::marker::PhantomData,
    };
    gradcheck(
        "dropout",
        m,
        &[rand_vec(20, -1.0, 1.0, 15)],
        false,
        |m, x| wsum(&m.d.forward(&x[0]), 16),
    );
}

#[test]
fn mha_global_with_padding_and_weights() {
    let m = MhaConfig::new(4, 2).init::<Ad64>(&dev(), &mut rng(6));
    let inputs = [
        rand_vec(2 * 3 * 4, -1.0, 1.0, 17),
        rand_vec(2 * 5 * 4, -1.0, 1.0, 18),
        rand_vec(2 * 5 * 4, -1.0, 1.0, 19),
    ];
    gradcheck("mha", m, &inputs, true, |m, x| {
        let kpm = mask(
            vec![
                false, false, true, false, true, false, false, false, false, true,
            ],
            [2, 5],
        );
        let (y, w) = m.forward(
            &x[0].reshape([2, 3, 4]),
            &x[1].reshape([2, 5, 4]),
            &x[2].reshape([2, 5, 4]),
            Some(&kpm),
            true,
        );
        wsum(&y, 20) + wsum(&w.unwrap(), 21)
    });
}

/// Positions of 2 samples x 6 tokens, the last tokens of each sample padded.
fn local_setup() -> (Tensor<Ad64, 3>, BoolTensor<Ad64, 2>) {
    let pos = Tensor::from_vec(rand_vec(2 * 6 * 3, -5.0, 5.0, 22), [2, 6, 3], &dev());
    let valid = mask(
        vec![
            true, true, true, true, false, false, true, false, true, true, true, false,
        ],
        [2, 6],
    );
    (pos, valid)
}

#[test]
fn local_attention_with_padded_neighbours() {
    let m = MhaConfig::new(4, 2).init::<Ad64>(&dev(), &mut rng(7));
    let (pos, valid) = local_setup();
    // k = 5 > 4 valid tokens per sample: every list ends in padded (-1) neighbours.
    let nb = knn_neighbours(&pos, &valid, 5);
    assert!(nb.to_vec().contains(&-1));
    let inputs = [
        rand_vec(2 * 6 * 4, -1.0, 1.0, 23),
        rand_vec(2 * 6 * 4, -1.0, 1.0, 24),
    ];
    gradcheck("local attention", m, &inputs, true, move |m, x| {
        let qk = x[0].reshape([2, 6, 4]);
        let v = x[1].reshape([2, 6, 4]);
        wsum(&m.forward_local(&qk, &qk, &v, &nb), 25)
    });
}

#[test]
fn conditional_cross_attention_dense_and_indexed() {
    let m = ConditionalCrossAttentionConfig::new(4, 2, true).init::<Ad64>(&dev(), &mut rng(8));
    let inputs = [
        rand_vec(2 * 3 * 4, -1.0, 1.0, 26), // tgt
        rand_vec(2 * 3 * 4, -1.0, 1.0, 27), // query pos
        rand_vec(2 * 3 * 4, -1.0, 1.0, 28), // query sine embed
        rand_vec(2 * 5 * 4, -1.0, 1.0, 29), // memory
        rand_vec(2 * 5 * 4, -1.0, 1.0, 30), // memory pos
    ];
    gradcheck("conditional cross attention", m, &inputs, true, |m, x| {
        let q3 = |i: usize| x[i].reshape([2, 3, 4]);
        let k3 = |i: usize| x[i].reshape([2, 5, 4]);
        let kpm = mask(
            vec![
                false, true, false, false, false, false, false, false, true, true,
            ],
            [2, 5],
        );
        let idx = IntTensor::<Ad64, 3>::from_vec(
            vec![0, 2, -1, 4, 4, 1, -1, -1, -1, 3, 0, 1, 2, 2, -1, 1, 0, -1],
            [2, 3, 3],
            &dev(),
        );
        let a = m.forward(
            &q3(0),
            Some(&q3(1)),
            &q3(2),
            &k3(3),
            &k3(4),
            CrossKeys::All(Some(&kpm)),
        );
        let b = m.forward(
            &q3(0),
            Some(&q3(1)),
            &q3(2),
            &k3(3),
            &k3(4),
            CrossKeys::Indexed(&idx),
        );
        wsum(&a, 31) + wsum(&b, 32)
    });
}

#[test]
fn sine_embedding() {
    #[derive(Clone, Debug)]
    struct Nothing<B: ptr_core::backend::Backend>(std::marker::PhantomData<B>);
    impl<B: ptr_core::backend::Backend> Module<B> for Nothing<B> {
        fn visit<V: ptr_core::nn::ParamVisitor<B>>(&self, _: &str, _: &mut V) {}
        fn visit_mut<V: ptr_core::nn::ParamVisitorMut<B>>(&mut self, _: &str, _: &mut V) {}
    }
    gradcheck(
        "sine_embed",
        Nothing::<Ad64>(std::marker::PhantomData),
        &[rand_vec(3 * 2, -3.0, 3.0, 33)],
        false,
        |_, x| wsum(&sine_embed(&x[0].reshape([3, 2]), 8), 34),
    );
}

#[test]
fn polyline_encoder_masked() {
    let m = PolylineEncoderConfig::new(3, 4, 3, 1)
        .with_d_out(2)
        .init::<Ad64>(&dev(), &mut rng(9));
    // 2 samples x 2 polylines x 3 points; one polyline has no valid point.
    let valid = vec![
        true, true, false, true, false, false, false, false, false, true, true, true,
    ];
    gradcheck(
        "polyline encoder",
        m,
        &[rand_vec(12 * 3, -1.0, 1.0, 35)],
        true,
        move |m, x| {
            let v = mask(valid.clone(), [2, 2, 3]);
            wsum(&m.forward(&x[0].reshape([2, 2, 3, 3]), &v), 36)
        },
    );
}

#[test]
fn encoder_layer_global() {
    let m = EncoderLayerConfig::new(4, 2, 6).init::<Ad64>(&dev(), &mut rng(10));
    let inputs = [
        rand_vec(2 * 4 * 4, -1.0, 1.0, 37),
        rand_vec(2 * 4 * 4, -1.0, 1.0, 38),
    ];
    gradcheck("encoder layer", m, &inputs, true, |m, x| {
        let kpm = mask(
            vec![false, false, false, true, false, true, false, false],
            [2, 4],
        );
        let y = m.forward(
            &x[0].reshape([2, 4, 4]),
            Some(&x[1].reshape([2, 4, 4])),
            &Attend::Global(Some(&kpm)),
        );
        wsum(&y, 39)
    });
}

#[test]
fn encoder_layer_local() {
    let m = EncoderLayerConfig::new(4, 2, 6).init::<Ad64>(&dev(), &mut rng(11));
    let (pos, valid) = local_setup();
    let nb = knn_neighbours(&pos, &valid, 3);
    let inputs = [
        rand_vec(2 * 6 * 4, -1.0, 1.0, 40),
        rand_vec(2 * 6 * 4, -1.0, 1.0, 41),
    ];
    gradcheck("encoder layer local", m, &inputs, true, move |m, x| {
        let y = m.forward(
            &x[0].reshape([2, 6, 4]),
            Some(&x[1].reshape([2, 6, 4])),
            &Attend::Local(&nb, &valid),
        );
        wsum(&y, 42)
    });
}

#[derive(Clone, Debug)]
struct NoParams<B: ptr_core::backend::Backend>(std::marker::PhantomData<B>);
impl<B: ptr_core::backend::Backend> Module<B> for NoParams<B> {
    fn visit<V: ptr_core::nn::ParamVisitor<B>>(&self, _: &str, _: &mut V) {}
    fn visit_mut<V: ptr_core::nn::ParamVisitorMut<B>>(&mut self, _: &str, _: &mut V) {}
}
fn none() -> NoParams<Ad64> {
    NoParams(std::marker::PhantomData)
}

#[test]
fn losses() {
    gradcheck(
        "cross entropy ls",
        none(),
        &[rand_vec(4 * 5, -2.0, 2.0, 43)],
        false,
        |_, x| {
            let t = IntTensor::<Ad64, 1>::from_vec(vec![0, 3, 4, 1], [4], &dev());
            cross_entropy(&x[0].reshape([4, 5]), &t, 0.2, Reduction::Mean)
        },
    );
    // log_std and rho inside and outside their clamp ranges (zero gradient outside), none near
    // a clamp boundary.
    let ls: Vec<f64> = rand_vec(3 * 4 * 2, -1.5, 1.0, 44)
        .into_iter()
        .enumerate()
        .map(|(i, v)| if i % 7 == 0 { 6.0 + v } else { v })
        .collect();
    let rho: Vec<f64> = rand_vec(3 * 4, -0.45, 0.45, 45)
        .into_iter()
        .enumerate()
        .map(|(i, v)| if i % 5 == 0 { v.signum() * 0.8 } else { v })
        .collect();
    let inputs = [rand_vec(3 * 4 * 2, -1.0, 1.0, 46), ls, rho];
    gradcheck("gmm nll", none(), &inputs, false, |_, x| {
        let gt = Tensor::<Ad64, 3>::from_vec(rand_vec(24, -1.0, 1.0, 47), [3, 4, 2], &dev());
        let valid = mask((0..12).map(|i| i % 4 != 3).collect(), [3, 4]);
        wsum(
            &gaussian_nll_clamped(
                &x[0].reshape([3, 4, 2]),
                &x[1].reshape([3, 4, 2]),
                &x[2].reshape([3, 4]),
                &gt,
                &valid,
            ),
            48,
        )
    });
    gradcheck(
        "l1 and smooth l1",
        none(),
        &[rand_vec(10, -2.0, 2.0, 49)],
        false,
        |_, x| {
            let t = Tensor::<Ad64, 1>::from_vec(rand_vec(10, -2.0, 2.0, 50), [10], &dev());
            l1_loss(&x[0], &t, Reduction::Sum) + smooth_l1_loss(&x[0], &t, 0.7, Reduction::Mean)
        },
    );
}

#[test]
fn encoder_layer_gelu_with_dropout() {
    let m = EncoderLayerConfig::new(4, 2, 6)
        .with_activation(ptr_core::nn::Activation::Gelu)
        .with_dropout(0.2)
        .init::<Ad64>(&dev(), &mut rng(12));
    let inputs = [rand_vec(2 * 3 * 4, -1.0, 1.0, 51)];
    gradcheck("encoder layer gelu dropout", m, &inputs, true, |m, x| {
        wsum(
            &m.forward(&x[0].reshape([2, 3, 4]), None, &Attend::Global(None)),
            52,
        )
    });
}
