//! WGSL expressions of the op enums for the elementwise kernel family (`kernels::elementwise`):
//! raw input words `a`, `b`, `c`, scalar words `s0`, `s1`; helpers from `kernels/prelude.wgsl`.

use ptr_core::ops::{BinaryOp, BoolBinaryOp, CmpOp, IntBinaryOp, ScalarOp, UnaryOp};

pub(crate) fn unary(op: UnaryOp) -> &'static str {
    match op {
        UnaryOp::Neg => "fu(-f(a))",
        UnaryOp::Exp => "fu(exp(f(a)))",
        UnaryOp::Log => "fu(log(f(a)))",
        UnaryOp::Log1p => "fu(log1p_(f(a)))",
        UnaryOp::Sqrt => "fu(sqrt(f(a)))",
        UnaryOp::Sin => "fu(sin(f(a)))",
        UnaryOp::Cos => "fu(cos(f(a)))",
        UnaryOp::Abs => "fu(abs(f(a)))",
        UnaryOp::Erf => "fu(erf_(f(a)))",
        UnaryOp::Recip => "fu(1.0 / f(a))",
        UnaryOp::Sign => "fu(sign(f(a)))",
        UnaryOp::Floor => "fu(floor(f(a)))",
        UnaryOp::Ceil => "fu(ceil(f(a)))",
        UnaryOp::Round => "fu(round_(f(a)))",
    }
}

pub(crate) fn binary(op: BinaryOp) -> &'static str {
    match op {
        BinaryOp::Add => "fu(f(a) + f(b))",
        BinaryOp::Sub => "fu(f(a) - f(b))",
        BinaryOp::Mul => "fu(f(a) * f(b))",
        BinaryOp::Div => "fu(f(a) / f(b))",
        BinaryOp::Pow => "fu(pow_(f(a), f(b)))",
        BinaryOp::Atan2 => "fu(atan2(f(a), f(b)))",
        BinaryOp::Max => "fu(select(f(b), f(a), f(a) >= f(b)))",
        BinaryOp::Min => "fu(select(f(b), f(a), f(a) <= f(b)))",
    }
}

pub(crate) fn scalar(op: ScalarOp) -> &'static str {
    match op {
        ScalarOp::Add => "fu(f(a) + f(s0))",
        ScalarOp::Sub => "fu(f(a) - f(s0))",
        ScalarOp::RSub => "fu(f(s0) - f(a))",
        ScalarOp::Mul => "fu(f(a) * f(s0))",
        ScalarOp::Div => "fu(f(a) / f(s0))",
        ScalarOp::RDiv => "fu(f(s0) / f(a))",
        ScalarOp::Pow => "fu(pow_(f(a), f(s0)))",
    }
}

fn cmp_sym(op: CmpOp) -> &'static str {
    match op {
        CmpOp::Eq => "==",
        CmpOp::Ne => unreachable!("Ne is written as a negated Eq"),
        CmpOp::Lt => "<",
        CmpOp::Le => "<=",
        CmpOp::Gt => ">",
        CmpOp::Ge => ">=",
    }
}

/// Comparison of `conv(a)` with `conv(rhs)` (`conv` is `f` or `i`, `rhs` is `b` or `s0`).
/// `Ne` is written `!(x == y)`: WGSL's float `!=` lowers to an ordered compare (false for NaN),
/// while Rust's `!=` is true for NaN.
pub(crate) fn cmp(op: CmpOp, conv: &str, rhs: &str) -> String {
    if op == CmpOp::Ne {
        return format!("bu(!({conv}(a) == {conv}({rhs})))");
    }
    format!("bu({conv}(a) {} {conv}({rhs}))", cmp_sym(op))
}

/// Int op of `a` with `rhs` (`b` or `s0`); division and remainder by zero give 0 as the core's
/// reference does.
pub(crate) fn int_binary(op: IntBinaryOp, rhs: &str) -> String {
    let (x, y) = ("i(a)".to_string(), format!("i({rhs})"));
    match op {
        IntBinaryOp::Add => format!("iu({x} + {y})"),
        IntBinaryOp::Sub => format!("iu({x} - {y})"),
        IntBinaryOp::Mul => format!("iu({x} * {y})"),
        IntBinaryOp::Div => format!("iu(select({x} / {y}, 0, {y} == 0))"),
        IntBinaryOp::Rem => format!("iu(select({x} % {y}, 0, {y} == 0))"),
        IntBinaryOp::Max => format!("iu(max({x}, {y}))"),
        IntBinaryOp::Min => format!("iu(min({x}, {y}))"),
    }
}

pub(crate) fn bool_binary(op: BoolBinaryOp) -> &'static str {
    match op {
        BoolBinaryOp::And => "(a & b)",
        BoolBinaryOp::Or => "(a | b)",
        BoolBinaryOp::Xor => "(a ^ b)",
    }
}
