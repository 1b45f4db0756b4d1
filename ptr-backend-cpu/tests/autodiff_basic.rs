//! Autodiff behaviour on the CPU backend: gradients of simple expressions against hand-derived
//! values, graph freeing, detach and no_grad.

use ptr_backend_cpu::{CpuAutodiff, CpuBackend, CpuDevice};
use ptr_core::prelude::*;

type A = CpuAutodiff<f64>;

fn close(a: &[f64], b: &[f64], tol: f64) {
    assert_eq!(a.len(), b.len(), "lengths differ: {a:?} vs {b:?}");
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() <= tol * (1.0 + y.abs()), "{a:?} vs {b:?}");
    }
}

#[test]
fn grad_of_product_and_broadcast() {
    let d = CpuDevice;
    let x = Tensor::<A, 2>::from_vec(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [2, 3], &d).require_grad();
    let w = Tensor::<A, 2>::from_vec(vec![0.5, -1.0, 2.0], [1, 3], &d).require_grad();
    // L = sum(x * w + x^2)
    let y = &x * &w + x.square();
    let grads = y.sum().backward();
    let gx = x.grad(&grads).unwrap().to_vec();
    let gw = w.grad(&grads).unwrap().to_vec();
    close(&gx, &[2.5, 3.0, 8.0, 8.5, 9.0, 14.0], 1e-12);
    close(&gw, &[5.0, 7.0, 9.0], 1e-12);
}

#[test]
fn matmul_grads() {
    let d = CpuDevice;
    let a = Tensor::<A, 2>::from_vec(vec![1.0, 2.0, 3.0, 4.0], [2, 2], &d).require_grad();
    let b = Tensor::<A, 2>::from_vec(vec![5.0, 6.0, 7.0, 8.0], [2, 2], &d).require_grad();
    let g = a.matmul(&b).sum().backward();
    // dL/da = ones @ b^T; dL/db = a^T @ ones.
    close(
        &a.grad(&g).unwrap().to_vec(),
        &[11.0, 15.0, 11.0, 15.0],
        1e-12,
    );
    close(&b.grad(&g).unwrap().to_vec(), &[4.0, 4.0, 6.0, 6.0], 1e-12);
}

#[test]
fn forward_without_backward_frees_graph() {
    let d = CpuDevice;
    let x = Tensor::<A, 2>::from_vec(vec![1.0; 6], [2, 3], &d).require_grad();
    let h = x.exp().mul_scalar(2.0);
    let weak = h.primitive().node_weak().expect("tracked");
    let y = h.softmax(1).sum();
    assert!(weak.upgrade().is_some());
    drop(h);
    assert!(weak.upgrade().is_some(), "y's graph still holds h's node");
    drop(y);
    assert!(
        weak.upgrade().is_none(),
        "dropping the outputs must free the graph"
    );
}

#[test]
fn backward_frees_saved_state_and_detach_no_grad_work() {
    let d = CpuDevice;
    let x = Tensor::<A, 1>::from_vec(vec![1.0, 2.0], [2], &d).require_grad();
    let y = x.exp().sum();
    let g = y.backward();
    close(
        &x.grad(&g).unwrap().to_vec(),
        &[1f64.exp(), 2f64.exp()],
        1e-12,
    );
    let z = x.detach().exp();
    assert!(!z.is_tracked());
    let w = no_grad(|| x.exp());
    assert!(!w.is_tracked());
    assert!(x.exp().is_tracked());
}

/// Ops on the inner backend record nothing: a value computed from a tracked leaf through `inner()`
/// and wrapped back with `from_inner` is untracked, so backward treats it as a constant.
#[test]
fn inner_backend_has_no_graph() {
    let d = CpuDevice;
    let xs = [0.5, -1.0, 2.0];
    let x = Tensor::<A, 1>::from_vec(xs.to_vec(), [3], &d).require_grad();
    let y = Tensor::<A, 1>::from_inner(x.inner().exp());
    assert!(!y.is_tracked());
    let g = (&x * &y).sum().backward();
    // d/dx sum(x * y) with y constant is y = exp(x); had the inner exp been recorded it would be
    // exp(x) (1 + x): 1.5, 0 and 3 times as large here.
    let want: Vec<f64> = xs.iter().map(|v: &f64| v.exp()).collect();
    close(&x.grad(&g).unwrap().to_vec(), &want, 1e-12);
    // The plain backend on its own: softmax rows of p p against the hand computation.
    let p = Tensor::<CpuBackend<f32>, 2>::from_vec(vec![1.0f32, 2.0, 3.0, 4.0], [2, 2], &d);
    let v = p.matmul(&p).softmax(1).to_vec();
    // p p = [[7, 10], [15, 22]]: softmax row 0 = [1, e^3] / (1 + e^3).
    let r0 = 1.0 / (1.0 + 3f64.exp());
    assert!(
        (v[0] as f64 - r0).abs() < 1e-6 && (v[1] as f64 - (1.0 - r0)).abs() < 1e-6,
        "{v:?}"
    );
}

#[test]
#[should_panic(expected = "matmul: shapes [2, 3] and [4, 5] are not compatible")]
fn shape_errors_name_op_and_shapes() {
    let d = CpuDevice;
    let a = Tensor::<A, 2>::zeros([2, 3], &d);
    let b = Tensor::<A, 2>::zeros([4, 5], &d);
    let _ = a.matmul(&b);
}

#[test]
#[should_panic(expected = "add: shapes [2, 3] and [3, 2] cannot be broadcast")]
fn broadcast_errors_name_op_and_shapes() {
    let d = CpuDevice;
    let _ = Tensor::<A, 2>::zeros([2, 3], &d) + Tensor::<A, 2>::zeros([3, 2], &d);
}

#[test]
fn deep_chain_drops_without_stack_overflow() {
    let d = CpuDevice;
    let mut x = Tensor::<A, 1>::from_vec(vec![1.0], [1], &d).require_grad();
    for _ in 0..100_000 {
        x = x.add_scalar(1e-6);
    }
    drop(x);
}
