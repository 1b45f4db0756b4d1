//! Kernel checks against host references computed here in f64 and against the core's composite
//! implementations run on the same backend (which exercise other kernels). Skips without an adapter
//! unless `PTR_REQUIRE_WGPU=1`.
//!
//! Tolerances: f32 results of O(1) values summed over at most ~300 terms: 1e-4 absolute + 1e-4
//! relative covers accumulation-order differences (~k * 6e-8 * |terms|) with margin.

use ptr_backend_wgpu::{available_or_skip, WgpuBackend as W, WgpuDevice};
use ptr_core::backend::Backend;
use ptr_core::composite;
use ptr_core::ops::{BinaryOp, CmpOp, IntBinaryOp, UnaryOp};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

const D: WgpuDevice = WgpuDevice;

fn rand_vec(n: usize, seed: u64) -> Vec<f32> {
    let mut r = StdRng::seed_from_u64(seed);
    (0..n).map(|_| r.random_range(-1.0f32..1.0)).collect()
}

#[track_caller]
fn close(what: &str, got: &[f32], want: &[f64], atol: f64, rtol: f64) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        let ok = g as f64 == w
            || (g as f64 - w).abs() <= atol + rtol * w.abs()
            || (g.is_nan() && w.is_nan());
        assert!(ok, "{what}[{i}]: got {g}, want {w}");
    }
}

fn to64(x: &[f32]) -> Vec<f64> {
    x.iter().map(|&v| v as f64).collect()
}

/// Naive `op(a) @ op(b)` on the host for `[batch.., m, k]`-style shapes with broadcast batch.
fn host_matmul(
    a: &[f32],
    ash: &[usize],
    b: &[f32],
    bsh: &[usize],
    ta: bool,
    tb: bool,
) -> (Vec<f64>, Vec<usize>) {
    let r = ash.len();
    let (m, k) = if ta {
        (ash[r - 1], ash[r - 2])
    } else {
        (ash[r - 2], ash[r - 1])
    };
    let n = if tb { bsh[r - 2] } else { bsh[r - 1] };
    let bat: Vec<usize> = (0..r - 2).map(|d| ash[d].max(bsh[d])).collect();
    let nb: usize = bat.iter().product();
    let mut out = vec![0.0; nb * m * n];
    for z in 0..nb {
        let mut rem = z;
        let (mut ao, mut bo) = (0, 0);
        let (mut sa, mut sb) = (1, 1);
        for d in (0..r - 2).rev() {
            let c = rem % bat[d];
            rem /= bat[d];
            if ash[d] != 1 {
                ao += c * sa;
            }
            if bsh[d] != 1 {
                bo += c * sb;
            }
            sa *= ash[d];
            sb *= bsh[d];
        }
        for i in 0..m {
            for j in 0..n {
                let mut s = 0.0;
                for p in 0..k {
                    let av = if ta {
                        a[ao * m * k + p * m + i]
                    } else {
                        a[ao * m * k + i * k + p]
                    };
                    let bv = if tb {
                        b[bo * k * n + j * k + p]
                    } else {
                        b[bo * k * n + p * n + j]
                    };
                    s += av as f64 * bv as f64;
                }
                out[z * m * n + i * n + j] = s;
            }
        }
    }
    let mut shape = bat;
    shape.extend([m, n]);
    (out, shape)
}

#[test]
fn matmul_tiled_batched_broadcast_transposed() {
    if !available_or_skip("matmul test") {
        return;
    }
    let cases: &[(&[usize], &[usize], bool, bool)] = &[
        (&[1, 1], &[1, 1], false, false),
        (&[3, 5], &[5, 7], false, false),
        (&[70, 33], &[33, 65], false, false),
        (&[2, 3, 17, 9], &[1, 3, 9, 130], false, false),
        (&[4, 1, 40, 19], &[1, 2, 19, 8], false, false),
        (&[2, 19, 40], &[2, 19, 8], true, false),
        (&[2, 40, 19], &[2, 8, 19], false, true),
        (&[3, 19, 66], &[1, 70, 19], true, true),
    ];
    for (i, &(ash, bsh, ta, tb)) in cases.iter().enumerate() {
        let a = rand_vec(ash.iter().product(), 10 + i as u64);
        let b = rand_vec(bsh.iter().product(), 100 + i as u64);
        let (want, shape) = host_matmul(&a, ash, &b, bsh, ta, tb);
        let ga = W::float_from_vec(a, ash, &D);
        let gb = W::float_from_vec(b, bsh, &D);
        let out = W::float_matmul_t(ga, gb, ta, tb);
        assert_eq!(W::float_shape(&out), shape, "case {i}");
        close(
            &format!("matmul case {i}"),
            &W::float_to_vec(&out),
            &want,
            1e-4,
            1e-4,
        );
    }
}

#[test]
fn fused_ops_match_composites() {
    if !available_or_skip("fused ops test") {
        return;
    }
    let shape = [3, 37, 300];
    let x = W::float_from_vec(rand_vec(3 * 37 * 300, 1), &shape, &D);
    let g = W::float_from_vec(rand_vec(3 * 37 * 300, 2), &shape, &D);
    for dim in 0..3 {
        let f = W::float_to_vec(&W::float_softmax(x.clone(), dim));
        let c = W::float_to_vec(&composite::softmax::<W>(x.clone(), dim));
        close(&format!("softmax dim {dim}"), &f, &to64(&c), 1e-6, 1e-4);
        let f = W::float_to_vec(&W::float_log_softmax(x.clone(), dim));
        let c = W::float_to_vec(&composite::log_softmax::<W>(x.clone(), dim));
        close(&format!("log_softmax dim {dim}"), &f, &to64(&c), 1e-5, 1e-5);
        let y = W::float_softmax(x.clone(), dim);
        let f = W::float_to_vec(&W::float_softmax_backward(y.clone(), g.clone(), dim));
        let c = W::float_to_vec(&composite::softmax_backward::<W>(y, g.clone(), dim));
        close(
            &format!("softmax_backward dim {dim}"),
            &f,
            &to64(&c),
            1e-6,
            1e-4,
        );
    }
    // Masked softmax with a broadcast mask and one fully masked row.
    let mut m = vec![false; 37 * 300];
    for (i, v) in m.iter_mut().enumerate() {
        *v = i % 3 == 0 || i / 300 == 5;
    }
    let mask = W::bool_from_vec(m, &[1, 37, 300], &D);
    let f = W::float_to_vec(&W::float_masked_softmax(x.clone(), mask.clone(), 2));
    let c = W::float_to_vec(&composite::masked_softmax::<W>(x.clone(), mask, 2));
    close("masked_softmax", &f, &to64(&c), 1e-6, 1e-4);
    assert!(
        f[5 * 300..6 * 300].iter().all(|&v| v == 0.0),
        "fully masked row is zero"
    );

    let gamma = W::float_from_vec(rand_vec(300, 3), &[300], &D);
    let beta = W::float_from_vec(rand_vec(300, 4), &[300], &D);
    for (gm, bt) in [(None, None), (Some(gamma.clone()), Some(beta.clone()))] {
        let f = W::float_to_vec(&W::float_layer_norm(
            x.clone(),
            gm.clone(),
            bt.clone(),
            1e-5,
        ));
        let c = W::float_to_vec(&composite::layer_norm::<W>(x.clone(), gm.clone(), bt, 1e-5));
        close("layer_norm", &f, &to64(&c), 1e-5, 1e-4);
        let (dx, dgm, dbt) = W::float_layer_norm_backward(x.clone(), gm.clone(), g.clone(), 1e-5);
        let (cx, cgm, cbt) = composite::layer_norm_backward::<W>(x.clone(), gm, g.clone(), 1e-5);
        close(
            "layer_norm dx",
            &W::float_to_vec(&dx),
            &to64(&W::float_to_vec(&cx)),
            1e-4,
            1e-3,
        );
        assert_eq!(dgm.is_some(), cgm.is_some());
        if let (Some(a), Some(b)) = (dgm, cgm) {
            assert_eq!(W::float_shape(&a), vec![300]);
            close(
                "dgamma",
                &W::float_to_vec(&a),
                &to64(&W::float_to_vec(&b)),
                1e-3,
                1e-4,
            );
        }
        if let (Some(a), Some(b)) = (dbt, cbt) {
            close(
                "dbeta",
                &W::float_to_vec(&a),
                &to64(&W::float_to_vec(&b)),
                1e-3,
                1e-4,
            );
        }
    }
}

#[test]
fn reductions_and_scans() {
    if !available_or_skip("reduction test") {
        return;
    }
    for (shape, seed) in [(vec![4, 5, 6], 7u64), (vec![3, 1000, 2], 8), (vec![700], 9)] {
        let n: usize = shape.iter().product();
        let data = rand_vec(n, seed);
        let x = W::float_from_vec(data.clone(), &shape, &D);
        for dim in 0..shape.len() {
            let outer: usize = shape[..dim].iter().product();
            let len = shape[dim];
            let inner: usize = shape[dim + 1..].iter().product();
            let (mut sum, mut max, mut arg) = (vec![], vec![], vec![]);
            let mut cum = vec![0.0; n];
            for o in 0..outer {
                for i in 0..inner {
                    let (mut s, mut m, mut a) = (0.0f64, f64::NEG_INFINITY, 0);
                    for j in 0..len {
                        let p = (o * len + j) * inner + i;
                        let v = data[p] as f64;
                        s += v;
                        cum[p] = s;
                        if v > m {
                            m = v;
                            a = j as i64;
                        }
                    }
                    sum.push(s);
                    max.push(m);
                    arg.push(a);
                }
            }
            let got = W::float_to_vec(&W::float_sum_dim(x.clone(), dim));
            close(&format!("sum {shape:?} dim {dim}"), &got, &sum, 1e-4, 1e-4);
            let (mv, mi) = W::float_max_dim(x.clone(), dim);
            close("max", &W::float_to_vec(&mv), &max, 0.0, 0.0);
            assert_eq!(W::int_to_vec(&mi), arg, "argmax {shape:?} dim {dim}");
            let got = W::float_to_vec(&W::float_cumsum(x.clone(), dim));
            close("cumsum", &got, &cum, 1e-4, 1e-4);
        }
    }
    // First index of ties; int sums and scans.
    let t = W::float_from_vec(vec![1.0, 3.0, 3.0, -1.0, 3.0], &[5], &D);
    assert_eq!(W::int_to_vec(&W::float_max_dim(t, 0).1), vec![1]);
    let i = W::int_from_vec(vec![1, -2, 3, 4, 5, -6], &[2, 3], &D);
    assert_eq!(W::int_to_vec(&W::int_sum_dim(i.clone(), 1)), vec![2, 3]);
    assert_eq!(
        W::int_to_vec(&W::int_cumsum(i, 0)),
        vec![1, -2, 3, 5, 3, -3]
    );
}

#[test]
fn indexing_sort_and_layout() {
    if !available_or_skip("indexing test") {
        return;
    }
    let x = W::float_from_vec((0..12).map(|v| v as f32).collect(), &[3, 4], &D);
    let idx = W::int_from_vec(vec![3, 0, 1, 1, 2, 2], &[3, 2], &D);
    assert_eq!(
        W::float_to_vec(&W::float_gather(x.clone(), 1, idx.clone())),
        vec![3.0, 0.0, 5.0, 5.0, 10.0, 10.0]
    );
    let src = W::float_from_vec(vec![1.0; 6], &[3, 2], &D);
    assert_eq!(
        W::float_to_vec(&W::float_scatter_add(x.clone(), 1, idx, src)),
        vec![1.0, 1.0, 2.0, 4.0, 4.0, 7.0, 6.0, 7.0, 8.0, 9.0, 12.0, 11.0]
    );
    let sel = W::int_from_vec(vec![2, 0], &[2], &D);
    assert_eq!(
        W::float_to_vec(&W::float_index_select(x.clone(), 0, sel.clone())),
        vec![8.0, 9.0, 10.0, 11.0, 0.0, 1.0, 2.0, 3.0]
    );
    assert_eq!(
        W::float_to_vec(&W::float_index_select(x.clone(), 1, sel)),
        vec![2.0, 0.0, 6.0, 4.0, 10.0, 8.0]
    );
    let s = W::float_from_vec(vec![3.0, 1.0, 2.0, 1.0, 5.0, 0.0], &[2, 3], &D);
    let (v, i) = W::float_sort(s.clone(), 1, false);
    assert_eq!(W::float_to_vec(&v), vec![1.0, 2.0, 3.0, 0.0, 1.0, 5.0]);
    assert_eq!(W::int_to_vec(&i), vec![1, 2, 0, 2, 0, 1]);
    let (v, i) = W::float_sort(s.clone(), 0, true);
    assert_eq!(W::float_to_vec(&v), vec![3.0, 5.0, 2.0, 1.0, 1.0, 0.0]);
    assert_eq!(W::int_to_vec(&i), vec![0, 1, 0, 1, 0, 1]);
    // Stability on ties.
    let t = W::float_from_vec(vec![2.0, 1.0, 2.0, 1.0], &[4], &D);
    assert_eq!(
        W::int_to_vec(&W::float_sort(t, 0, true).1),
        vec![0, 2, 1, 3]
    );
    // Layout: permute, slice, slice_assign, cat, expand.
    let p = W::float_permute(x.clone(), &[1, 0]);
    assert_eq!(W::float_shape(&p), vec![4, 3]);
    assert_eq!(W::float_to_vec(&p)[..4], [0.0, 4.0, 8.0, 1.0]);
    let sl = W::float_slice(x.clone(), &[1..3, 1..3]);
    assert_eq!(W::float_to_vec(&sl), vec![5.0, 6.0, 9.0, 10.0]);
    let z = W::float_full(&[2, 2], -1.0, &D);
    let sa = W::float_slice_assign(x.clone(), &[0..2, 2..4], z);
    assert_eq!(
        W::float_to_vec(&sa),
        vec![0.0, 1.0, -1.0, -1.0, 4.0, 5.0, -1.0, -1.0, 8.0, 9.0, 10.0, 11.0]
    );
    let c = W::float_cat(vec![sl.clone(), x.clone().reshaped_for_test(&[2, 6])], 1);
    assert_eq!(W::float_shape(&c), vec![2, 8]);
    assert_eq!(
        W::float_to_vec(&c)[..8],
        [5.0, 6.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    );
    let e = W::float_expand(W::float_from_vec(vec![1.0, 2.0], &[2, 1], &D), &[2, 3]);
    assert_eq!(W::float_to_vec(&e), vec![1.0, 1.0, 1.0, 2.0, 2.0, 2.0]);
}

trait ReshapeForTest {
    fn reshaped_for_test(self, s: &[usize]) -> Self;
}
impl ReshapeForTest for <W as Backend>::FloatPrim {
    fn reshaped_for_test(self, s: &[usize]) -> Self {
        W::float_reshape(self, s)
    }
}

#[test]
fn elementwise_broadcast_casts_and_ints() {
    if !available_or_skip("elementwise test") {
        return;
    }
    let a = W::float_from_vec(vec![1.0, -2.0, 3.5], &[3, 1], &D);
    let b = W::float_from_vec(vec![2.0, 0.5], &[1, 2], &D);
    let want: Vec<f64> = [1.0, -2.0, 3.5]
        .iter()
        .flat_map(|&x: &f64| [2.0, 0.5].map(|y: f64| x.powf(y)))
        .collect();
    let got = W::float_to_vec(&W::float_binary(a.clone(), b.clone(), BinaryOp::Pow));
    close("pow", &got, &want, 1e-6, 1e-6);
    for op in UnaryOp::ALL {
        let xs = [-2.5f32, -0.7, -1e-4, 0.0, 0.3, 0.5, 1.5, 2.5];
        let x = W::float_from_vec(xs.to_vec(), &[8], &D);
        let got = W::float_to_vec(&W::float_unary(x, op));
        let want: Vec<f64> = xs.iter().map(|&v| op.apply_f64(v as f64)).collect();
        close(op.name(), &got, &want, 1e-6, 2e-6);
    }
    let m = W::float_cmp(a.clone(), b.clone(), CmpOp::Gt);
    assert_eq!(W::float_shape(&m), vec![3, 2]);
    assert_eq!(
        W::bool_to_vec(&m),
        vec![false, true, false, false, true, true]
    );
    let w = W::float_where(m.clone(), a.clone(), b.clone());
    assert_eq!(W::float_to_vec(&w), vec![2.0, 1.0, 2.0, 0.5, 3.5, 3.5]);
    assert_eq!(
        W::int_to_vec(&W::float_to_int(W::float_from_vec(
            vec![-2.7, 2.7],
            &[2],
            &D
        ))),
        vec![-2, 2]
    );
    let i = W::int_from_vec(vec![7, -7, 5], &[3], &D);
    let j = W::int_from_vec(vec![2, 2, 0], &[3], &D);
    for (op, want) in [
        (IntBinaryOp::Div, vec![3, -3, 0]),
        (IntBinaryOp::Rem, vec![1, -1, 0]),
        (IntBinaryOp::Mul, vec![14, -14, 0]),
    ] {
        assert_eq!(
            W::int_to_vec(&W::int_binary(i.clone(), j.clone(), op)),
            want
        );
    }
    assert_eq!(
        W::bool_to_vec(&W::int_cmp_scalar(i.clone(), 1 << 40, CmpOp::Lt)),
        vec![true; 3]
    );
    assert_eq!(
        W::int_to_vec(&W::bool_to_int(m.clone())),
        vec![0, 1, 0, 0, 1, 1]
    );
    assert_eq!(W::float_to_vec(&W::int_to_float(i)), vec![7.0, -7.0, 5.0]);
    assert_eq!(
        W::bool_to_vec(&W::bool_not(m)),
        vec![true, false, true, true, false, false]
    );
}

/// Ints are i32 on the GPU: a value outside that range panics with a message saying so. Without
/// an adapter the test skips like the others (it used to fake the expected panic, which passed
/// without running anything).
#[test]
fn ints_beyond_i32_are_rejected() {
    if !available_or_skip("i32 range test") {
        return;
    }
    let err = std::panic::catch_unwind(|| W::int_from_vec(vec![1 << 40], &[1], &D))
        .expect_err("an int beyond the i32 range was accepted");
    let msg = err
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| err.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_default();
    assert!(
        msg.contains("outside the i32 range"),
        "panic message: {msg:?}"
    );
    // In range: stored and read back exactly.
    let ok = W::int_from_vec(vec![i32::MAX as i64, i32::MIN as i64], &[2], &D);
    assert_eq!(W::int_to_vec(&ok), vec![i32::MAX as i64, i32::MIN as i64]);
}

#[test]
fn buffer_pool_reuses_freed_buffers() {
    if !available_or_skip("buffer pool test") {
        return;
    }
    // A size class no other test uses (~48 MB -> the 64 MiB class): the second allocation after
    // freeing the first must come from the pool, so the class's creation count stays at one.
    let n = 12_000_000;
    let bytes = (n * 4) as u64;
    let x = W::float_full(&[n], 1.0, &D);
    assert_eq!(ptr_backend_wgpu::pool_created(bytes), 1);
    drop(x);
    // Buffers return to the pool once the batch that used them is submitted.
    W::sync(&D);
    let y = W::float_full(&[n], 2.0, &D);
    assert_eq!(
        ptr_backend_wgpu::pool_created(bytes),
        1,
        "freed buffer was reused"
    );
    assert_eq!(W::float_to_vec(&y)[n - 1], 2.0);
}

#[test]
fn adapter_is_named() {
    if !available_or_skip("adapter name test") {
        return;
    }
    let name = ptr_backend_wgpu::adapter_name();
    eprintln!("wgpu adapter: {name}");
    assert!(!name.starts_with("unavailable"), "{name}");
}
