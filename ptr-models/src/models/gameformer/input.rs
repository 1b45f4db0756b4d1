//! GameFormer's model inputs (the official input dict, fixture README 4.1): `input.ego`
//! `[B, T, 9]`, `input.neighbors` `[B, N-1, T, 9]`, `input.map_lanes` `[B, N, lanes, points, 16]`,
//! `input.map_crosswalks` `[B, N, crosswalks, points, 3]`, read from a tensor file (the fixture or
//! `features::gameformer_inputs`) with errors naming the file and the tensor. The categorical
//! columns are checked to index their embeddings: the official code would crash (or read out of
//! range) on a WOMD type 4 or a boundary type above 10 (README section 8).

use std::path::Path;

use ptr_core::prelude::*;
use ptr_core::record::{HostTensor, TensorFile};

use super::encoder::LANE_ATTR_ROWS;

#[derive(Debug, thiserror::Error)]
pub enum GameFormerInputError {
    #[error("{path}: tensor `{key}` is missing")]
    Missing { path: String, key: String },
    #[error("{path}: tensor `{key}` has shape {got:?}, expected {want}")]
    Shape {
        path: String,
        key: String,
        got: Vec<usize>,
        want: String,
    },
    #[error("{path}: tensor `{key}`: {msg}")]
    Value {
        path: String,
        key: String,
        msg: String,
    },
}

/// The four tensors the model reads (`input.ref_line` is ignored by the official model), and the
/// ego's reachable lanes for PTR's lane component (`[B, Nl, P, 9]`, mask `[B, Nl, P]`, centers
/// `[B, Nl, 3]`, ego frame; None without it).
#[derive(Clone, Debug)]
pub struct GameFormerInput<B: Backend> {
    pub ego: Tensor<B, 3>,
    pub neighbors: Tensor<B, 4>,
    pub map_lanes: Tensor<B, 5>,
    pub map_crosswalks: Tensor<B, 5>,
    pub reachable_lanes: Option<(Tensor<B, 4>, BoolTensor<B, 3>, Tensor<B, 3>)>,
}

struct Reader<'a> {
    file: &'a TensorFile,
    path: String,
}

impl Reader<'_> {
    fn get(&self, key: &str, want: &[Option<usize>]) -> Result<&HostTensor, GameFormerInputError> {
        let t = self
            .file
            .get(key)
            .ok_or_else(|| GameFormerInputError::Missing {
                path: self.path.clone(),
                key: key.into(),
            })?;
        if let Some(want) = crate::models::shape_mismatch(&t.shape, want) {
            return Err(GameFormerInputError::Shape {
                path: self.path.clone(),
                key: key.into(),
                got: t.shape.clone(),
                want,
            });
        }
        if let Some((i, v)) = t.first_non_finite() {
            return Err(self.value(key, format!("value {v} at flat index {i}")));
        }
        Ok(t)
    }

    fn value(&self, key: &str, msg: String) -> GameFormerInputError {
        GameFormerInputError::Value {
            path: self.path.clone(),
            key: key.into(),
            msg,
        }
    }

    /// Column `col` of the last dim (`cols` wide) holds embedding ids below `rows`.
    fn check_ids(
        &self,
        key: &str,
        t: &HostTensor,
        cols: usize,
        col: usize,
        rows: usize,
    ) -> Result<(), GameFormerInputError> {
        for (i, row) in t.to_f64().chunks_exact(cols).enumerate() {
            let id = row[col].trunc();
            if !(0.0..rows as f64).contains(&id) {
                return Err(self.value(
                    key,
                    format!(
                        "row {i} column {col} = {} is not an id below {rows}",
                        row[col]
                    ),
                ));
            }
        }
        Ok(())
    }
}

impl<B: Backend> GameFormerInput<B> {
    /// Reads and checks `input.{ego, neighbors, map_lanes, map_crosswalks}` of `file`
    /// (`source` names it in errors). `neighbors` rows must equal the map's agents minus one.
    pub fn from_tensors(
        file: &TensorFile,
        source: &Path,
        device: &B::Device,
    ) -> Result<Self, GameFormerInputError> {
        let r = Reader {
            file,
            path: source.display().to_string(),
        };
        let ego = r.get("input.ego", &[None, None, Some(9)])?;
        let (b, t) = (ego.shape[0], ego.shape[1]);
        if t == 0 {
            return Err(r.value("input.ego", "no history step".into()));
        }
        let nb = r.get("input.neighbors", &[Some(b), None, Some(t), Some(9)])?;
        let n = nb.shape[1] + 1;
        let lanes = r.get("input.map_lanes", &[Some(b), Some(n), None, None, Some(16)])?;
        let cws = r.get(
            "input.map_crosswalks",
            &[Some(b), Some(n), None, None, Some(3)],
        )?;
        r.check_ids("input.ego", ego, 9, 8, 4)?;
        r.check_ids("input.neighbors", nb, 9, 8, 4)?;
        for (col, rows) in LANE_ATTR_ROWS {
            r.check_ids("input.map_lanes", lanes, 16, col, rows)?;
        }
        Ok(GameFormerInput {
            ego: ego.to_tensor(device),
            neighbors: nb.to_tensor(device),
            map_lanes: lanes.to_tensor(device),
            map_crosswalks: cws.to_tensor(device),
            reachable_lanes: None,
        })
    }

    pub fn batch(&self) -> usize {
        self.ego.dims()[0]
    }
}
