//! Shape arithmetic shared by every backend: element counts, row-major strides, broadcasting.
//! Shape errors are programming errors; the tensor layer checks them once per op and panics with
//! `#[track_caller]` messages naming the op and both shapes (DESIGN.md section 3).

/// Number of elements of a shape (1 for rank 0).
#[inline]
pub fn numel(shape: &[usize]) -> usize {
    shape.iter().product()
}

/// Row-major (C order) strides of a shape, in elements.
pub fn strides(shape: &[usize]) -> Vec<usize> {
    let mut s = vec![1usize; shape.len()];
    for i in (0..shape.len().saturating_sub(1)).rev() {
        s[i] = s[i + 1] * shape[i + 1];
    }
    s
}

/// NumPy-style broadcast of two shapes of the same rank; `None` when they are incompatible.
/// Ranks must agree: the tensor API never broadcasts across ranks silently.
pub fn broadcast_shapes(a: &[usize], b: &[usize]) -> Option<Vec<usize>> {
    if a.len() != b.len() {
        return None;
    }
    a.iter()
        .zip(b)
        .map(|(&x, &y)| match (x, y) {
            _ if x == y => Some(x),
            (1, _) => Some(y),
            (_, 1) => Some(x),
            _ => None,
        })
        .collect()
}

/// Broadcast shape of two shapes or a panic naming the op and both shapes.
#[track_caller]
pub fn broadcast_or_panic(op: &str, a: &[usize], b: &[usize]) -> Vec<usize> {
    match broadcast_shapes(a, b) {
        Some(s) => s,
        None => panic!("{op}: shapes {a:?} and {b:?} cannot be broadcast (ranks must match; each dim equal or 1)"),
    }
}

/// The dims along which `from` was broadcast to reach `to` (size 1 in `from`, larger in `to`).
pub fn broadcast_dims(from: &[usize], to: &[usize]) -> Vec<usize> {
    from.iter()
        .zip(to)
        .enumerate()
        .filter(|(_, (&f, &t))| f == 1 && t != 1)
        .map(|(i, _)| i)
        .collect()
}

/// Splits a shape around `dim` into (outer, size, inner) element counts for row-major loops.
#[inline]
pub fn split_at_dim(shape: &[usize], dim: usize) -> (usize, usize, usize) {
    let outer = shape[..dim].iter().product();
    let inner = shape[dim + 1..].iter().product();
    (outer, shape[dim], inner)
}

/// Shape of the result of a batched matmul `a @ b` (rank >= 2, batch dims broadcast), or `None`.
pub fn matmul_shape(a: &[usize], b: &[usize]) -> Option<Vec<usize>> {
    let r = a.len();
    if r < 2 || b.len() != r || a[r - 1] != b[r - 2] {
        return None;
    }
    let mut out = broadcast_shapes(&a[..r - 2], &b[..r - 2])?;
    out.push(a[r - 2]);
    out.push(b[r - 1]);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strides_and_broadcast() {
        assert_eq!(strides(&[2, 3, 4]), vec![12, 4, 1]);
        assert_eq!(strides(&[]), Vec::<usize>::new());
        assert_eq!(
            broadcast_shapes(&[2, 1, 4], &[1, 3, 4]),
            Some(vec![2, 3, 4])
        );
        assert_eq!(broadcast_shapes(&[2, 3], &[3, 2]), None);
        assert_eq!(broadcast_shapes(&[0, 1], &[1, 5]), Some(vec![0, 5]));
        assert_eq!(broadcast_dims(&[2, 1, 1], &[2, 3, 1]), vec![1]);
        assert_eq!(matmul_shape(&[1, 2, 3], &[4, 3, 5]), Some(vec![4, 2, 5]));
        assert_eq!(matmul_shape(&[2, 3], &[4, 5]), None);
    }
}
