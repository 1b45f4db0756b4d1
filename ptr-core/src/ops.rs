//! Op codes of the elementwise primitives. One enum value per op keeps the Backend trait small, lets
//! a GPU backend build one kernel template per family, and gives autodiff one backward rule per
//! value (DESIGN.md section 3).

/// Elementwise float -> float ops.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum UnaryOp {
    Neg,
    Exp,
    Log,
    Log1p,
    Sqrt,
    Sin,
    Cos,
    Abs,
    /// Error function (for the erf-form GELU, as PyTorch's default).
    Erf,
    /// 1 / x.
    Recip,
    /// -1, 0 or 1 (gradient zero).
    Sign,
    /// Gradient zero.
    Floor,
    /// Gradient zero.
    Ceil,
    /// Round half away from zero (gradient zero).
    Round,
}

impl UnaryOp {
    /// Every unary op (for conformance tests and rule registries).
    pub const ALL: [UnaryOp; 14] = [
        UnaryOp::Neg,
        UnaryOp::Exp,
        UnaryOp::Log,
        UnaryOp::Log1p,
        UnaryOp::Sqrt,
        UnaryOp::Sin,
        UnaryOp::Cos,
        UnaryOp::Abs,
        UnaryOp::Erf,
        UnaryOp::Recip,
        UnaryOp::Sign,
        UnaryOp::Floor,
        UnaryOp::Ceil,
        UnaryOp::Round,
    ];

    /// Lower-case op name.
    pub fn name(self) -> &'static str {
        match self {
            UnaryOp::Neg => "neg",
            UnaryOp::Exp => "exp",
            UnaryOp::Log => "log",
            UnaryOp::Log1p => "log1p",
            UnaryOp::Sqrt => "sqrt",
            UnaryOp::Sin => "sin",
            UnaryOp::Cos => "cos",
            UnaryOp::Abs => "abs",
            UnaryOp::Erf => "erf",
            UnaryOp::Recip => "recip",
            UnaryOp::Sign => "sign",
            UnaryOp::Floor => "floor",
            UnaryOp::Ceil => "ceil",
            UnaryOp::Round => "round",
        }
    }

    /// Reference scalar implementation in f64 (backends may use it; tests compare against it).
    pub fn apply_f64(self, x: f64) -> f64 {
        match self {
            UnaryOp::Neg => -x,
            UnaryOp::Exp => x.exp(),
            UnaryOp::Log => x.ln(),
            UnaryOp::Log1p => x.ln_1p(),
            UnaryOp::Sqrt => x.sqrt(),
            UnaryOp::Sin => x.sin(),
            UnaryOp::Cos => x.cos(),
            UnaryOp::Abs => x.abs(),
            UnaryOp::Erf => erf_f64(x),
            UnaryOp::Recip => 1.0 / x,
            UnaryOp::Sign => {
                if x > 0.0 {
                    1.0
                } else if x < 0.0 {
                    -1.0
                } else {
                    0.0
                }
            }
            UnaryOp::Floor => x.floor(),
            UnaryOp::Ceil => x.ceil(),
            UnaryOp::Round => x.round(),
        }
    }
}

/// Elementwise float (x) float -> float ops with broadcasting.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BinaryOp {
    Add,
    Sub,
    Mul,
    Div,
    /// a ^ b.
    Pow,
    /// atan2(a, b) = angle of the point (x = b, y = a), as `torch.atan2(a, b)`.
    Atan2,
    /// Elementwise maximum (gradient to `a` on ties).
    Max,
    /// Elementwise minimum (gradient to `a` on ties).
    Min,
}

impl BinaryOp {
    pub const ALL: [BinaryOp; 8] = [
        BinaryOp::Add,
        BinaryOp::Sub,
        BinaryOp::Mul,
        BinaryOp::Div,
        BinaryOp::Pow,
        BinaryOp::Atan2,
        BinaryOp::Max,
        BinaryOp::Min,
    ];

    pub fn name(self) -> &'static str {
        match self {
            BinaryOp::Add => "add",
            BinaryOp::Sub => "sub",
            BinaryOp::Mul => "mul",
            BinaryOp::Div => "div",
            BinaryOp::Pow => "pow",
            BinaryOp::Atan2 => "atan2",
            BinaryOp::Max => "maximum",
            BinaryOp::Min => "minimum",
        }
    }

    pub fn apply_f64(self, a: f64, b: f64) -> f64 {
        match self {
            BinaryOp::Add => a + b,
            BinaryOp::Sub => a - b,
            BinaryOp::Mul => a * b,
            BinaryOp::Div => a / b,
            BinaryOp::Pow => a.powf(b),
            BinaryOp::Atan2 => a.atan2(b),
            BinaryOp::Max => {
                if a >= b {
                    a
                } else {
                    b
                }
            }
            BinaryOp::Min => {
                if a <= b {
                    a
                } else {
                    b
                }
            }
        }
    }
}

/// Elementwise ops of a float tensor `x` with a scalar `s`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ScalarOp {
    /// x + s
    Add,
    /// x - s
    Sub,
    /// s - x
    RSub,
    /// x * s
    Mul,
    /// x / s
    Div,
    /// s / x
    RDiv,
    /// x ^ s
    Pow,
}

impl ScalarOp {
    pub const ALL: [ScalarOp; 7] = [
        ScalarOp::Add,
        ScalarOp::Sub,
        ScalarOp::RSub,
        ScalarOp::Mul,
        ScalarOp::Div,
        ScalarOp::RDiv,
        ScalarOp::Pow,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ScalarOp::Add => "add_scalar",
            ScalarOp::Sub => "sub_scalar",
            ScalarOp::RSub => "rsub_scalar",
            ScalarOp::Mul => "mul_scalar",
            ScalarOp::Div => "div_scalar",
            ScalarOp::RDiv => "rdiv_scalar",
            ScalarOp::Pow => "powf_scalar",
        }
    }

    pub fn apply_f64(self, x: f64, s: f64) -> f64 {
        match self {
            ScalarOp::Add => x + s,
            ScalarOp::Sub => x - s,
            ScalarOp::RSub => s - x,
            ScalarOp::Mul => x * s,
            ScalarOp::Div => x / s,
            ScalarOp::RDiv => s / x,
            ScalarOp::Pow => x.powf(s),
        }
    }
}

/// Comparisons (float or int) giving a bool tensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CmpOp {
    Eq,
    Ne,
    Lt,
    Le,
    Gt,
    Ge,
}

impl CmpOp {
    pub const ALL: [CmpOp; 6] = [
        CmpOp::Eq,
        CmpOp::Ne,
        CmpOp::Lt,
        CmpOp::Le,
        CmpOp::Gt,
        CmpOp::Ge,
    ];

    #[inline]
    pub fn apply<T: PartialOrd>(self, a: T, b: T) -> bool {
        match self {
            CmpOp::Eq => a == b,
            CmpOp::Ne => a != b,
            CmpOp::Lt => a < b,
            CmpOp::Le => a <= b,
            CmpOp::Gt => a > b,
            CmpOp::Ge => a >= b,
        }
    }
}

/// Elementwise int (x) int -> int ops with broadcasting (`Div` and `Rem` as Rust's truncating ones).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum IntBinaryOp {
    Add,
    Sub,
    Mul,
    Div,
    Rem,
    Max,
    Min,
}

impl IntBinaryOp {
    pub const ALL: [IntBinaryOp; 7] = [
        IntBinaryOp::Add,
        IntBinaryOp::Sub,
        IntBinaryOp::Mul,
        IntBinaryOp::Div,
        IntBinaryOp::Rem,
        IntBinaryOp::Max,
        IntBinaryOp::Min,
    ];

    #[inline]
    pub fn apply(self, a: i64, b: i64) -> i64 {
        match self {
            IntBinaryOp::Add => a.wrapping_add(b),
            IntBinaryOp::Sub => a.wrapping_sub(b),
            IntBinaryOp::Mul => a.wrapping_mul(b),
            IntBinaryOp::Div => {
                if b == 0 {
                    0
                } else {
                    a.wrapping_div(b)
                }
            }
            IntBinaryOp::Rem => {
                if b == 0 {
                    0
                } else {
                    a.wrapping_rem(b)
                }
            }
            IntBinaryOp::Max => a.max(b),
            IntBinaryOp::Min => a.min(b),
        }
    }
}

/// Elementwise bool (x) bool -> bool ops with broadcasting.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BoolBinaryOp {
    And,
    Or,
    Xor,
}

impl BoolBinaryOp {
    pub const ALL: [BoolBinaryOp; 3] = [BoolBinaryOp::And, BoolBinaryOp::Or, BoolBinaryOp::Xor];

    #[inline]
    pub fn apply(self, a: bool, b: bool) -> bool {
        match self {
            BoolBinaryOp::And => a && b,
            BoolBinaryOp::Or => a || b,
            BoolBinaryOp::Xor => a ^ b,
        }
    }
}

/// Error function, |error| < 1.2e-7 relative (W. J. Cody's rational approximations would be tighter;
/// this uses the complementary-error-function Chebyshev fit from Numerical Recipes, `erfc` eq. 6.2.16),
/// refined near zero by the Taylor series for full f64 accuracy where it matters for gradcheck.
pub fn erf_f64(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    let ax = x.abs();
    let r = if ax < 2.0 {
        // Maclaurin series: converges fast for |x| < 2 (about 40 terms at the edge).
        let x2 = ax * ax;
        let mut term = ax;
        let mut sum = ax;
        for n in 1..100 {
            let n = n as f64;
            term *= -x2 / n;
            let add = term / (2.0 * n + 1.0);
            sum += add;
            if add.abs() <= 1e-17 * sum.abs() {
                break;
            }
        }
        sum * std::f64::consts::FRAC_2_SQRT_PI
    } else {
        1.0 - erfc_cf(ax)
    };
    if x < 0.0 {
        -r
    } else {
        r
    }
}

/// erfc(x) for x >= 2 by Lentz's continued fraction (converges quickly there, full f64 accuracy).
fn erfc_cf(x: f64) -> f64 {
    // erfc(x) = exp(-x^2)/sqrt(pi) * 1/(x + 1/2/(x + 1/(x + 3/2/(x + 2/(x + ...)))))
    let tiny = 1e-300;
    let mut f = x;
    let mut c = x;
    let mut d = 0.0;
    for n in 1..200 {
        let a = n as f64 * 0.5;
        d = x + a * d;
        if d.abs() < tiny {
            d = tiny;
        }
        c = x + a / c;
        if c.abs() < tiny {
            c = tiny;
        }
        d = 1.0 / d;
        let delta = c * d;
        f *= delta;
        if (delta - 1.0).abs() < 1e-16 {
            break;
        }
    }
    (-x * x).exp() / (f * std::f64::consts::PI.sqrt())
}

#[cfg(test)]
mod tests {
    use super::erf_f64;

    #[test]
    fn erf_known_values() {
        // Values from Abramowitz & Stegun table 7.1.
        for (x, e) in [
            (0.0, 0.0),
            (0.5, 0.520_499_877_813_046_5),
            (1.0, 0.842_700_792_949_714_9),
            (2.0, 0.995_322_265_018_952_7),
            (3.0, 0.999_977_909_503_001_4),
            (-1.5, -0.966_105_146_475_310_7),
        ] {
            assert!(
                (erf_f64(x) - e).abs() < 1e-14,
                "erf({x}) = {} vs {e}",
                erf_f64(x)
            );
        }
    }
}
