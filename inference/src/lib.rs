//! The inference process: the fully convolutional Q-network over rotated heightmaps and the learner.

pub mod backbone;
mod batch_norm;
pub mod checkpoint;
pub mod checkpoint_average;
pub mod conv;
pub mod densenet;
pub mod depth_to_space;
mod im2col;
pub mod learner;
pub mod light;
pub mod mirror;
pub mod model;
pub mod node;
pub mod ops;
pub mod optim;
pub mod pool;
pub mod push_head;
pub mod refine;
pub mod rotation;
pub mod stage;
pub mod unet;

pub use backbone::QNetwork;
pub use model::{HeightmapData, HeightmapRef, QMaps, QModel};
pub use node::InferenceNode;
pub use stage::{run, serve};

/// The `densenet121` backbone behind the pinned interface.
pub(crate) fn densenet_backbone(
    vb: candle_nn::VarBuilder,
    use_depth: bool,
) -> anyhow::Result<Box<dyn QNetwork>> {
    Ok(Box::new(densenet::DenseNet121QNet::new(vb, use_depth)?))
}
