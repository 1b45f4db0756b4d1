//! The registry of backward rules: every op name a node can carry. The gradcheck suite keeps its
//! own list of checked names and a test fails when a rule here has no gradcheck.

use crate::ops::{BinaryOp, ScalarOp, UnaryOp};

/// Names of the structural, reduction, indexing and fused-composite rules.
pub const OTHER_RULES: &[&str] = &[
    "clamp",
    "where",
    "mask_fill",
    "matmul",
    "reshape",
    "permute",
    "slice",
    "slice_assign",
    "cat",
    "expand",
    "sum_dim",
    "max_dim",
    "cumsum",
    "gather",
    "scatter_add",
    "index_select",
    // Scaled dot-product attention with its own backward (`Backend::float_attention_backward`).
    "attention",
    "sort",
    "topk",
    "tanh",
    "sigmoid",
    "relu",
    "gelu",
    "elu",
    "softplus",
    "softmax",
    "masked_softmax",
    "log_softmax",
    "layer_norm",
    "gather_attention",
];

/// Every backward rule name, sorted.
pub fn backward_ops() -> Vec<&'static str> {
    let mut v: Vec<&'static str> = UnaryOp::ALL.iter().map(|o| o.name()).collect();
    v.extend(BinaryOp::ALL.iter().map(|o| o.name()));
    v.extend(ScalarOp::ALL.iter().map(|o| o.name()));
    v.extend_from_slice(OTHER_RULES);
    v.sort_unstable();
    v
}
