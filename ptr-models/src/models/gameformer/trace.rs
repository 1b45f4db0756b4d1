//! A forward pass's tensors under the official fixture's names (`shared/data/gameformer/README.md`
//! sections 4.2-4.3): `enc.*` (with `enc.lane_points.b0a0` / `enc.crosswalk_points.b0a0` for
//! sample 0, agent 0, and `enc.masks` as 1.0 = padding) and `dec.level{k}.*`.

use std::collections::BTreeMap;

use ptr_core::prelude::*;
use ptr_core::record::HostTensor;

use super::GameFormerOutput;

fn host<B: Backend, const D: usize>(t: &Tensor<B, D>) -> HostTensor {
    HostTensor::from_tensor(t)
}

/// Sample 0, agent 0 of `[B, N, rest..]` as `[rest..]`.
fn b0a0<B: Backend>(t: &Tensor<B, 5>) -> HostTensor {
    let [_, _, l, p, d] = t.dims();
    let first: Tensor<B, 3> = t.narrow(0, 0, 1).narrow(1, 0, 1).reshape([l, p, d]);
    host(&first)
}

/// Every traced tensor, keyed by its official name.
pub fn official_outputs<B: Backend>(out: &GameFormerOutput<B>) -> BTreeMap<String, HostTensor> {
    let e = &out.encoded;
    let mut m = BTreeMap::new();
    m.insert("enc.ego_lstm_out".into(), host(&e.ego_lstm_out));
    m.insert("enc.actor_lstm_out".into(), host(&e.actor_lstm_out));
    m.insert("enc.encoded_actors".into(), host(&e.encoded_actors));
    m.insert("enc.lane_points.b0a0".into(), b0a0(&e.lane_points));
    m.insert(
        "enc.crosswalk_points.b0a0".into(),
        b0a0(&e.crosswalk_points),
    );
    m.insert("enc.lanes_segmented".into(), host(&e.lanes_segmented));
    m.insert(
        "enc.crosswalks_segmented".into(),
        host(&e.crosswalks_segmented),
    );
    m.insert("enc.fusion_layer0_out".into(), host(&e.fusion_layer0_out));
    m.insert("enc.encodings".into(), host(&e.encodings));
    m.insert("enc.masks".into(), host(&e.masks.float()));
    for (k, l) in out.levels.iter().enumerate() {
        let name = |s: &str| format!("dec.level{k}.{s}");
        m.insert(name("interactions"), host(&l.interactions));
        m.insert(name("scores"), host(&l.scores));
        m.insert(name("content"), host(&l.content));
        if let Some(q) = &l.query {
            m.insert(name("query"), host(q));
        }
        if let Some(f) = &l.future_encoding {
            m.insert(name("future_encoding"), host(f));
        }
        if let Some(f) = &l.futures_pooled {
            m.insert(name("futures_pooled"), host(f));
        }
        if let Some(f) = &l.interaction {
            m.insert(name("interaction"), host(f));
        }
    }
    m
}
