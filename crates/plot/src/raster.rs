//! A figure's raster as a PNG file, through the `png` crate (deflate-compressed: the flat
//! colours of a chart shrink it from 1.5 MB of stored blocks to kilobytes).
//!
//! Rows are written unfiltered (filter type 0): the flat colours compress as well without
//! a filter, and an independent reader needs only zlib to check the pixels.

/// Why a raster could not be written as PNG.
#[derive(Debug, thiserror::Error)]
#[error("the figure could not be written as PNG: {0}")]
pub struct PngError(#[from] png::EncodingError);

/// Encodes `rgb` (`width * height * 3` bytes, rows top to bottom) as a PNG file.
pub fn encode_rgb(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>, PngError> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    // The compression preset chooses a filter too; the filter is set after it.
    encoder.set_compression(png::Compression::High);
    encoder.set_filter(png::Filter::NoFilter);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    Ok(out)
}

/// Encodes `frames` (each `width * height * 3` bytes, rows top to bottom) as an animated
/// PNG that loops, each frame shown `frame_ms`; a viewer without APNG shows the first.
pub fn encode_rgb_animation(width: u32, height: u32, frames: &[&[u8]], frame_ms: u16) -> Result<Vec<u8>, PngError> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::High);
    encoder.set_animated(frames.len().max(1) as u32, 0)?;
    encoder.set_frame_delay(frame_ms, 1000)?;
    let mut writer = encoder.write_header()?;
    for f in frames {
        writer.write_image_data(f)?;
    }
    writer.finish()?;
    Ok(out)
}
