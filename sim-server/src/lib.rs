pub mod fk;
pub mod render;
