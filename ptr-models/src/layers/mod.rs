//! Model building blocks shared by MTR, PTR and GameFormer-lite (DESIGN.md section 6), generic over
//! the backend. The generic primitives (Linear, Mlp, PointNet, local-attention encoder layers, the
//! sine embedding) live in `ptr_core::nn`; here are the motion-specific blocks built on them:
//!
//! - `decoder_layer`: MTR's DAB-DETR-style decoder layer (query self-attention, conditional
//!   cross-attention over all memory tokens or an index list per query, FFN; post-norm);
//! - `map_collection`: MTR's dynamic map collection (base + waypoint polylines per query), a plain
//!   host kernel since its output is an index list.

pub mod decoder_layer;
pub mod map_collection;

pub use decoder_layer::{DecoderKeys, DecoderLayer, DecoderLayerConfig};
pub use map_collection::{base_map_indices, collect_map_indices, merge_map_indices};
