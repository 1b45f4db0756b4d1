// Helpers shared by the generated kernels. Buffers hold raw 32-bit words: f32 bits, i32 bits, or
// bool as 0/1.

fn f(x: u32) -> f32 { return bitcast<f32>(x); }
fn i(x: u32) -> i32 { return bitcast<i32>(x); }
fn fu(x: f32) -> u32 { return bitcast<u32>(x); }
fn iu(x: i32) -> u32 { return bitcast<u32>(x); }
fn bu(x: bool) -> u32 { return select(0u, 1u, x); }

// log(1 + x) accurate near 0 (Goldberg's trick: the rounding error of 1 + x cancels).
fn log1p_(x: f32) -> f32 {
    let u = 1.0 + x;
    if (u == 1.0) { return x; }
    if (abs(x) > 0.5) { return log(u); }
    return log(u) * x / (u - 1.0);
}

// erf: Maclaurin series below 1 (relative accuracy near 0), Abramowitz & Stegun 7.1.26 above
// (absolute error 1.5e-7, i.e. relative ~2e-7 where erf >= 0.84).
fn erf_(x: f32) -> f32 {
    let ax = abs(x);
    var r: f32;
    if (ax < 1.0) {
        let x2 = ax * ax;
        var term = ax;
        var sum = ax;
        for (var n = 1; n < 14; n++) {
            term = term * (-x2) / f32(n);
            sum = sum + term / f32(2 * n + 1);
        }
        r = sum * 1.1283791670955126;
    } else {
        let t = 1.0 / (1.0 + 0.3275911 * ax);
        let poly = t * (0.254829592 + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))));
        r = 1.0 - poly * exp(-ax * ax);
    }
    return select(r, -r, x < 0.0);
}

// Round half away from zero (Rust's f32::round).
fn round_(x: f32) -> f32 {
    let t = trunc(x);
    if (abs(x - t) >= 0.5) { return t + sign(x); }
    return t;
}

// a^b with Rust's powf semantics for negative bases and zeros. Non-finite constants are built
// from runtime bits so that no shader compiler folds them (WGSL constants must be finite).
fn pow_(a: f32, b: f32) -> f32 {
    let zero_bits = bitcast<u32>(a) & 0u;
    let nan = bitcast<f32>(0x7fc00000u | zero_bits);
    if (b == 0.0) { return 1.0; }
    let odd = (floor(b) == b) && (abs(b % 2.0) == 1.0);
    if (a == 0.0) {
        if (b > 0.0) { return select(0.0, a, odd); }
        let inf = bitcast<f32>(0x7f800000u | zero_bits);
        return select(inf, select(inf, -inf, bitcast<u32>(a) != 0u), odd);
    }
    if (a < 0.0) {
        if (floor(b) != b) { return nan; }
        let m = exp2(b * log2(-a));
        return select(m, -m, odd);
    }
    return exp2(b * log2(a));
}

fn lin_gid(wid: vec3<u32>, nwg: vec3<u32>, lid: u32, wg: u32) -> u32 {
    return (wid.x + wid.y * nwg.x) * wg + lid;
}

// tanh without overflow for large |x|.
fn tanh_(x: f32) -> f32 {
    let t = exp(-2.0 * abs(x));
    return sign(x) * (1.0 - t) / (1.0 + t);
}

// Logistic sigmoid, stable for both signs.
fn sigmoid_(x: f32) -> f32 {
    if (x >= 0.0) { return 1.0 / (1.0 + exp(-x)); }
    let e = exp(x);
    return e / (1.0 + e);
}

// Erf-form GELU (PyTorch's approximate='none').
fn gelu_(x: f32) -> f32 {
    return 0.5 * x * (1.0 + erf_(x * 0.7071067811865476));
}
