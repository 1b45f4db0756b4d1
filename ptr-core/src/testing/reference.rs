//! Plain f64 host implementations the conformance suite compares backends against: a dense
//! row-major array with NumPy broadcasting and the handful of ops whose reference is not a
//! one-liner.

/// A dense row-major f64 array.
#[derive(Clone, Debug, PartialEq)]
pub struct Host {
    pub data: Vec<f64>,
    pub shape: Vec<usize>,
}

impl Host {
    pub fn new(data: Vec<f64>, shape: &[usize]) -> Self {
        assert_eq!(data.len(), shape.iter().product::<usize>());
        Host {
            data,
            shape: shape.to_vec(),
        }
    }

    pub fn strides(&self) -> Vec<usize> {
        crate::shape::strides(&self.shape)
    }

    /// Value at a multi-index broadcast from `out_shape` (size-1 dims repeat).
    pub fn at_broadcast(&self, idx: &[usize]) -> f64 {
        let st = self.strides();
        let off: usize = idx
            .iter()
            .zip(&self.shape)
            .zip(&st)
            .map(|((&i, &s), &t)| if s == 1 { 0 } else { i * t })
            .sum();
        self.data[off]
    }
}

/// All multi-indices of `shape` in row-major order.
pub fn indices(shape: &[usize]) -> Vec<Vec<usize>> {
    let n: usize = shape.iter().product();
    let mut out = Vec::with_capacity(n);
    for mut lin in 0..n {
        let mut idx = vec![0; shape.len()];
        for d in (0..shape.len()).rev() {
            idx[d] = lin % shape[d];
            lin /= shape[d];
        }
        out.push(idx);
    }
    out
}

/// Broadcasting `f(a, b)`.
pub fn zip(a: &Host, b: &Host, f: impl Fn(f64, f64) -> f64) -> Host {
    let shape = crate::shape::broadcast_shapes(&a.shape, &b.shape).expect("broadcast");
    let data = indices(&shape)
        .iter()
        .map(|i| f(a.at_broadcast(i), b.at_broadcast(i)))
        .collect();
    Host::new(data, &shape)
}

/// Reduction along `dim` with keepdim.
pub fn reduce(x: &Host, dim: usize, f: impl Fn(&[f64]) -> f64) -> Host {
    let mut shape = x.shape.clone();
    shape[dim] = 1;
    let st = x.strides();
    let data = indices(&shape)
        .iter()
        .map(|i| {
            let lane: Vec<f64> = (0..x.shape[dim])
                .map(|k| {
                    let off: usize = i
                        .iter()
                        .zip(&st)
                        .enumerate()
                        .map(|(d, (&v, &s))| if d == dim { k * s } else { v * s })
                        .sum();
                    x.data[off]
                })
                .collect();
            f(&lane)
        })
        .collect();
    Host::new(data, &shape)
}

/// Lane-wise transform along `dim` (same shape out).
pub fn lanewise(x: &Host, dim: usize, f: impl Fn(&[f64]) -> Vec<f64>) -> Host {
    let mut kshape = x.shape.clone();
    kshape[dim] = 1;
    let st = x.strides();
    let mut out = vec![0.0; x.data.len()];
    for i in indices(&kshape) {
        let offs: Vec<usize> = (0..x.shape[dim])
            .map(|k| {
                i.iter()
                    .zip(&st)
                    .enumerate()
                    .map(|(d, (&v, &s))| if d == dim { k * s } else { v * s })
                    .sum()
            })
            .collect();
        let lane: Vec<f64> = offs.iter().map(|&o| x.data[o]).collect();
        for (o, v) in offs.iter().zip(f(&lane)) {
            out[*o] = v;
        }
    }
    Host::new(out, &x.shape)
}

/// Batched matmul with broadcast batch dims.
pub fn matmul(a: &Host, b: &Host) -> Host {
    let r = a.shape.len();
    let (m, k, n) = (a.shape[r - 2], a.shape[r - 1], b.shape[r - 1]);
    let batch = crate::shape::broadcast_shapes(&a.shape[..r - 2], &b.shape[..r - 2]).unwrap();
    let mut shape = batch.clone();
    shape.push(m);
    shape.push(n);
    let mut data = Vec::new();
    for bi in indices(&shape) {
        let (i, j) = (bi[r - 2], bi[r - 1]);
        let mut s = 0.0;
        for t in 0..k {
            let mut ia = bi[..r - 2].to_vec();
            ia.push(i);
            ia.push(t);
            let mut ib = bi[..r - 2].to_vec();
            ib.push(t);
            ib.push(j);
            s += a.at_broadcast(&ia) * b.at_broadcast(&ib);
        }
        data.push(s);
    }
    Host::new(data, &shape)
}

pub fn softmax_lane(x: &[f64]) -> Vec<f64> {
    let m = x.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let e: Vec<f64> = x.iter().map(|v| (v - m).exp()).collect();
    let s: f64 = e.iter().sum();
    e.iter().map(|v| v / s).collect()
}

pub fn gelu(x: f64) -> f64 {
    0.5 * x * (1.0 + crate::ops::erf_f64(x / std::f64::consts::SQRT_2))
}

pub fn softplus(x: f64) -> f64 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}
