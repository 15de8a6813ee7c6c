//! Reading and writing images, maps, clouds and meshes (captures: [`crate::capture`]).
//!
//! - [`read_frame`], [`read_frames`]: grey camera frames from PNG/BMP/TIFF/JPEG;
//!   [`read_colour`]: the colour of a colour frame;
//!   [`write_png_u8`], [`write_png_u16`], [`write_rgb_png`].
//! - [`write_tiff_f32_described`] (unit and NaN's meaning in the TIFF), [`write_tiff_f32`],
//!   [`write_tiff_f32_pages`] (focal stacks), [`read_tiff_f32`], [`read_tiff_f32_pages`],
//!   [`write_pfm`], [`read_pfm`]: float maps.
//! - [`ply`], [`obj`]: point clouds and meshes; [`e57`], [`las`]: point clouds for
//!   scanner and GIS software.
//! - [`preview`]: colour-mapped previews with a scale bar, label images.
//!
//! Every writer goes through [`write_atomic`]: a temporary file beside the
//! target, renamed when complete. Every error is an [`IoError`] naming the file.

pub mod atomic;
pub mod e57;
mod error;
pub mod float_map;
mod font;
pub mod image_io;
pub mod las;
pub mod obj;
pub mod ply;
pub mod preview;
pub mod text;

pub use atomic::write_atomic;
pub use error::IoError;
pub use float_map::{
    pfm_from_bytes, read_pfm, read_pfm_channels, read_tiff_description, read_tiff_f32, read_tiff_f32_pages, write_pfm,
    write_tiff_f32, write_tiff_f32_described, write_tiff_f32_pages, TiffMeta,
};
pub use image_io::{
    read_colour, read_frame, read_frame_with, read_frames, write_frame_png, write_png_u16, write_png_u8,
    write_rgb_image, write_rgb_png, ColorPolicy, RgbImage,
};
