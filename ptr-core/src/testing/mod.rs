//! Test support shared by backends: the conformance suite (`backend_conformance_tests!`), host
//! reference computations, and the finite-difference gradcheck (DESIGN.md sections 3 and 10).

pub mod conformance;
pub mod gradcheck;
pub mod reference;

/// Deterministic pseudo-random values in `[lo, hi)` (a 64-bit LCG; no RNG dependency in tests).
pub fn lcg_values(n: usize, seed: u64, lo: f64, hi: f64) -> Vec<f64> {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = (s >> 11) as f64 / (1u64 << 53) as f64;
            lo + (hi - lo) * u
        })
        .collect()
}

/// Relative/absolute tolerance pair for element type `E`: f32-friendly (1e-5 rel, 1e-6 abs) when
/// `E` is single precision, 1e-10 / 1e-12 for f64.
pub fn tolerance<E: crate::element::FloatElement>() -> (f64, f64) {
    if E::EPS > 1e-10 {
        (1e-5, 1e-6)
    } else {
        (1e-10, 1e-12)
    }
}

/// Panics with the first mismatch when `got` and `want` differ beyond `atol + rtol * |want|`
/// (NaNs must match NaNs; infinities must be equal).
#[track_caller]
pub fn assert_close(what: &str, got: &[f64], want: &[f64], rtol: f64, atol: f64) {
    assert_eq!(
        got.len(),
        want.len(),
        "{what}: {} values, expected {}",
        got.len(),
        want.len()
    );
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        let ok = if w.is_nan() {
            g.is_nan()
        } else if w.is_infinite() {
            g == w
        } else {
            (g - w).abs() <= atol + rtol * w.abs()
        };
        if !ok {
            panic!("{what}: element {i}: got {g}, expected {w} (rtol {rtol}, atol {atol})\n got: {got:?}\nwant: {want:?}");
        }
    }
}
