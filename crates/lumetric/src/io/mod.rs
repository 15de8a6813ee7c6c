//! Reading and writing images, captures, maps, clouds and meshes.

pub mod manifest;
