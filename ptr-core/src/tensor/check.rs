//! Shape checks shared by the tensor types. Each panics with `#[track_caller]` naming the op, the
//! shapes and the offending dim; they run once per op before the backend sees the data.

use std::ops::Range;

#[track_caller]
pub fn dim(op: &str, shape: &[usize], dim: usize) {
    if dim >= shape.len() {
        panic!(
            "{op}: dim {dim} out of range for shape {shape:?} (rank {})",
            shape.len()
        );
    }
}

#[track_caller]
pub fn same_shape(op: &str, a: &[usize], b: &[usize]) {
    if a != b {
        panic!("{op}: shapes {a:?} and {b:?} must be equal");
    }
}

#[track_caller]
pub fn broadcast(op: &str, a: &[usize], b: &[usize]) -> Vec<usize> {
    crate::shape::broadcast_or_panic(op, a, b)
}

#[track_caller]
pub fn broadcast_to(op: &str, from: &[usize], to: &[usize]) {
    let ok = from.len() == to.len() && from.iter().zip(to).all(|(&f, &t)| f == t || f == 1);
    if !ok {
        panic!("{op}: shape {from:?} cannot be broadcast to {to:?} (each dim must equal the target or be 1)");
    }
}

#[track_caller]
pub fn reshape(op: &str, from: &[usize], to: &[usize]) {
    let a: usize = from.iter().product();
    let b: usize = to.iter().product();
    if a != b {
        panic!("{op}: cannot reshape {from:?} ({a} elements) to {to:?} ({b} elements)");
    }
}

#[track_caller]
pub fn permutation(op: &str, shape: &[usize], perm: &[usize]) {
    let mut seen = vec![false; shape.len()];
    let ok = perm.len() == shape.len()
        && perm
            .iter()
            .all(|&p| p < shape.len() && !std::mem::replace(&mut seen[p], true));
    if !ok {
        panic!("{op}: {perm:?} is not a permutation of the dims of shape {shape:?}");
    }
}

/// Completes `ranges` (given for the leading dims) to one range per dim and checks bounds.
#[track_caller]
pub fn ranges(op: &str, shape: &[usize], ranges: &[Range<usize>]) -> Vec<Range<usize>> {
    if ranges.len() > shape.len() {
        panic!("{op}: {} ranges given for shape {shape:?}", ranges.len());
    }
    let mut out = Vec::with_capacity(shape.len());
    for (d, &s) in shape.iter().enumerate() {
        let r = ranges.get(d).cloned().unwrap_or(0..s);
        if r.start > r.end || r.end > s {
            panic!("{op}: range {r:?} out of bounds for dim {d} of shape {shape:?}");
        }
        out.push(r);
    }
    out
}

#[track_caller]
pub fn cat(op: &str, shapes: &[Vec<usize>], dim: usize) {
    if shapes.is_empty() {
        panic!("{op}: no tensors given");
    }
    let first = &shapes[0];
    self::dim(op, first, dim);
    for s in shapes {
        let ok = s.len() == first.len()
            && s.iter()
                .zip(first)
                .enumerate()
                .all(|(d, (a, b))| d == dim || a == b);
        if !ok {
            panic!("{op}: shapes {first:?} and {s:?} differ outside dim {dim}");
        }
    }
}

#[track_caller]
pub fn matmul(op: &str, a: &[usize], b: &[usize]) -> Vec<usize> {
    match crate::shape::matmul_shape(a, b) {
        Some(s) => s,
        None => panic!("{op}: shapes {a:?} and {b:?} are not compatible (need rank >= 2, [.., m, k] @ [.., k, n], batch dims broadcastable)"),
    }
}

/// Gather-style index: same rank as `x`, every dim but `dim` no larger than `x`'s.
#[track_caller]
pub fn gather(op: &str, x: &[usize], dim: usize, idx: &[usize]) {
    self::dim(op, x, dim);
    let ok = idx.len() == x.len()
        && idx
            .iter()
            .zip(x)
            .enumerate()
            .all(|(d, (i, s))| d == dim || i <= s);
    if !ok {
        panic!("{op}: index shape {idx:?} does not fit tensor shape {x:?} along dim {dim}");
    }
}
