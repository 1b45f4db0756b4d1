//! Motion models built on `crate::layers` (DESIGN.md section 6): `mtr` (the baseline), `ptr`
//! (MTR plus every planning component) and `gameformer` (the level-k planner, official config).

pub mod gameformer;
pub mod mtr;
pub mod ptr;

/// `None` when `got` fits `want` (same rank; `None` entries match any size), else `want` written
/// as a pattern (`[7, _, 9]`) for the error message. Shared by the official tensor-file readers.
pub(crate) fn shape_mismatch(got: &[usize], want: &[Option<usize>]) -> Option<String> {
    let fits =
        got.len() == want.len() && got.iter().zip(want).all(|(&g, w)| w.is_none_or(|w| w == g));
    (!fits).then(|| {
        let w: Vec<String> = want
            .iter()
            .map(|w| w.map_or("_".into(), |v| v.to_string()))
            .collect();
        format!("[{}]", w.join(", "))
    })
}
