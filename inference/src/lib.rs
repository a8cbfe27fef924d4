//! The inference process: the fully convolutional Q-network over rotated heightmaps and the learner.

pub mod backbone;
pub mod densenet;

pub use backbone::QNetwork;
