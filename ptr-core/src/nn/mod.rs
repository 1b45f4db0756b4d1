//! Everything a model author composes, generic over the backend (DESIGN.md section 3): the
//! [`Module`] trait and parameters, seeded PyTorch-default init, layers and losses. See
//! `ptr-core/NN.md` for a guide.

pub mod attention;
pub mod batch_norm;
pub mod conditional_attention;
pub mod dropout;
pub mod embedding;
pub mod init;
pub mod layer_norm;
pub mod linear;
pub mod local;
pub mod loss;
pub mod lstm;
pub mod mlp;
pub mod module;
pub mod param;
pub mod polyline;
pub mod position;
pub mod transformer;

pub use attention::{MhaConfig, MultiHeadAttention};
pub use batch_norm::{BatchNorm1d, BatchNormConfig};
pub use conditional_attention::{
    ConditionalCrossAttention, ConditionalCrossAttentionConfig, CrossKeys, ProjectedAttention,
};
pub use dropout::Dropout;
pub use embedding::{Embedding, EmbeddingConfig};
pub use layer_norm::{LayerNorm, LayerNormConfig};
pub use linear::{Linear, LinearConfig};
pub use local::{gather_attention, knn_grid, knn_neighbours};
pub use loss::Reduction;
pub use lstm::{Lstm, LstmConfig, LstmLayer, LstmOutput};
pub use mlp::{Mlp, MlpConfig};
pub use module::{join_path, reseed_dropouts, Mode, Module, ParamVisitor, ParamVisitorMut};
pub use param::{AutodiffModule, Buffer, Param};
pub use polyline::{PolylineEncoder, PolylineEncoderConfig};
pub use position::sine_embed;
pub use transformer::{
    Activation, Attend, Encoder, EncoderConfig, EncoderLayer, EncoderLayerConfig,
};
