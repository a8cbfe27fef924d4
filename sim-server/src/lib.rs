pub mod fk;
pub mod objects;
pub mod render;
pub mod scene;
pub mod world;
