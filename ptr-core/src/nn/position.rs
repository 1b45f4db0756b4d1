//! MTR's sine positional embedding of 2-D positions in raw metres (`reference/mtr.md` section
//! 2.4, from DAB-DETR): `half = hidden / 2`, frequencies `2 pi / 10000^(2 j / half)` for
//! `j < half / 2`, each coordinate embedded as `[sin f0 x, cos f0 x, sin f1 x, cos f1 x, ...]`, and
//! the output is `[embed(y), embed(x)]` (y first).

use crate::backend::Backend;
use crate::tensor::Tensor;

/// `pos [.., 2]` (x, y) -> `[.., hidden]`; `hidden` must be a multiple of 4.
#[track_caller]
pub fn sine_embed<B: Backend, const D: usize>(pos: &Tensor<B, D>, hidden: usize) -> Tensor<B, D> {
    let s = pos.dims();
    assert!(
        D >= 1 && s[D - 1] == 2,
        "sine_embed: positions {s:?} must end in 2 (x, y)"
    );
    assert!(
        hidden.is_multiple_of(4) && hidden > 0,
        "sine_embed: hidden {hidden} must be a positive multiple of 4"
    );
    let half = hidden / 2;
    let nf = half / 2;
    let n = s[..D - 1].iter().product::<usize>();
    let device = pos.device();
    let freqs: Vec<f64> = (0..nf)
        .map(|j| 2.0 * std::f64::consts::PI / 10000f64.powf((2 * j) as f64 / half as f64))
        .collect();
    let f = Tensor::<B, 3>::from_vec(freqs, [1, 1, nf], &device);
    let p: Tensor<B, 3> = pos.reshape([n, 2, 1]);
    // [n, 2, nf] -> per coordinate [n, 2, nf, 2] (sin, cos interleaved).
    let a = p.mul(&f);
    let sc: Tensor<B, 4> = Tensor::stack(&[a.sin(), a.cos()], 3);
    let per_coord: Tensor<B, 3> = sc.reshape([n, 2, half]);
    let x = per_coord.narrow(1, 0, 1);
    let y = per_coord.narrow(1, 1, 1);
    let out: Tensor<B, 3> = Tensor::cat(&[y, x], 2);
    let mut shape = s;
    shape[D - 1] = hidden;
    out.reshape(shape)
}
