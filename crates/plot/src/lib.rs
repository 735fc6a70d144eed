//! Figures for the reports the project writes: one list of shapes (filled rectangles,
//! polylines, text) drawn twice, as SVG and into an RGB raster written as PNG, so that the
//! two files show the same figure. Pure: shapes in, text and bytes out.
//!
//! - [`Figure`]: the shapes and their two renderings;
//! - [`font`]: the 5 × 7 bitmap font of the raster's text (drawn at twice its size);
//! - `raster`: the RGB raster encoded as PNG by the `png` crate ([`encode_rgb`],
//!   [`encode_rgb_animation`] for an animated PNG, [`PngError`]).
//!
//! A text is drawn with its top-left corner at the point given, 14 px high: in SVG with
//! the viewer's sans-serif font at 14 px, in the raster with [`font::glyph`] at 12 px per
//! character.

pub mod font;
mod raster;

pub use raster::{PngError, encode_rgb, encode_rgb_animation};

/// An RGB colour.
pub type Rgb = [u8; 3];

/// The colour of axes, tick labels and titles in the project's figures.
pub const AXIS_RGB: Rgb = [0x22, 0x22, 0x22];
/// The colour of grid lines.
pub const GRID_RGB: Rgb = [0xdd, 0xdd, 0xdd];

/// One shape of a figure, in pixels from the top-left corner.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A filled rectangle.
    Rect {
        /// Left, px.
        x: f64,
        /// Top, px.
        y: f64,
        /// Width, px.
        w: f64,
        /// Height, px.
        h: f64,
        /// Fill.
        rgb: Rgb,
    },
    /// A polyline.
    Line {
        /// Its points, px.
        points: Vec<(f64, f64)>,
        /// Stroke.
        rgb: Rgb,
        /// Stroke width, px.
        width_px: f64,
        /// Dashes: (on, off) lengths, px.
        dash: Option<(f64, f64)>,
    },
    /// A line of text.
    Text {
        /// Left, px.
        x: f64,
        /// Top, px.
        y: f64,
        /// The text.
        text: String,
        /// Colour.
        rgb: Rgb,
    },
}

/// A figure: a white canvas and the shapes drawn on it in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// The shapes, drawn in order.
    pub shapes: Vec<Shape>,
}

fn hex(c: Rgb) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

impl Figure {
    /// An empty figure.
    pub fn new(width: u32, height: u32) -> Figure {
        Figure { width, height, shapes: Vec::new() }
    }

    /// Adds a filled rectangle.
    pub fn rect(&mut self, x: f64, y: f64, w: f64, h: f64, rgb: Rgb) {
        self.shapes.push(Shape::Rect { x, y, w, h, rgb });
    }

    /// Adds a polyline (points that are not finite are left out).
    pub fn line(&mut self, points: Vec<(f64, f64)>, rgb: Rgb, width_px: f64, dash: Option<(f64, f64)>) {
        let points = points.into_iter().filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
        self.shapes.push(Shape::Line { points, rgb, width_px, dash });
    }

    /// Adds a line of text with its top-left corner at (x, y).
    pub fn text(&mut self, x: f64, y: f64, text: impl Into<String>, rgb: Rgb) {
        self.shapes.push(Shape::Text { x, y, text: text.into(), rgb });
    }

    /// The figure as SVG.
    pub fn svg(&self) -> String {
        let (w, h) = (self.width, self.height);
        let mut s = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\" font-size=\"14\">\n<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n"
        );
        for shape in &self.shapes {
            match shape {
                Shape::Rect { x, y, w, h, rgb } => s.push_str(&format!(
                    "<rect x=\"{x:.1}\" y=\"{y:.1}\" width=\"{w:.1}\" height=\"{h:.1}\" fill=\"{}\"/>\n",
                    hex(*rgb)
                )),
                Shape::Line { points, rgb, width_px, dash } => {
                    if points.is_empty() {
                        continue;
                    }
                    let pts: Vec<String> = points.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
                    let dash = dash.map_or_else(String::new, |(on, off)| format!(" stroke-dasharray=\"{on} {off}\""));
                    s.push_str(&format!(
                        "<polyline points=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"{width_px}\"{dash}/>\n",
                        pts.join(" "),
                        hex(*rgb)
                    ));
                }
                Shape::Text { x, y, text, rgb } => {
                    let esc = text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;");
                    s.push_str(&format!(
                        "<text x=\"{x:.1}\" y=\"{:.1}\" fill=\"{}\">{esc}</text>\n",
                        y + 12.0,
                        hex(*rgb)
                    ));
                }
            }
        }
        s.push_str("</svg>\n");
        s
    }

    /// The figure as an RGB raster, rows top to bottom.
    pub fn raster(&self) -> Vec<u8> {
        let (w, h) = (self.width as usize, self.height as usize);
        self.raster_over(vec![255u8; w * h * 3])
    }

    /// The figure's shapes drawn over `background`, an RGB raster of the figure's size
    /// (rows top to bottom); one of another size is replaced by the white canvas.
    pub fn raster_over(&self, background: Vec<u8>) -> Vec<u8> {
        let (w, h) = (self.width as usize, self.height as usize);
        let mut px = if background.len() == w * h * 3 { background } else { vec![255u8; w * h * 3] };
        let mut fill = |x0: f64, y0: f64, x1: f64, y1: f64, c: Rgb| {
            let (xa, xb) = (x0.round().max(0.0) as usize, (x1.round().max(0.0) as usize).min(w));
            let (ya, yb) = (y0.round().max(0.0) as usize, (y1.round().max(0.0) as usize).min(h));
            for y in ya..yb {
                for x in xa..xb {
                    px[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&c);
                }
            }
        };
        for shape in &self.shapes {
            match shape {
                Shape::Rect { x, y, w, h, rgb } => fill(*x, *y, x + w, y + h, *rgb),
                Shape::Line { points, rgb, width_px, dash } => {
                    let r = (width_px / 2.0).max(0.5);
                    // Distance along the line, for the dashes.
                    let mut along = 0.0;
                    for pair in points.windows(2) {
                        let ((xa, ya), (xb, yb)) = (pair[0], pair[1]);
                        let len = (xb - xa).hypot(yb - ya);
                        let n = (len * 2.0).ceil().max(1.0) as usize;
                        for k in 0..=n {
                            let f = k as f64 / n as f64;
                            let on = dash.is_none_or(|(on, off)| (along + f * len) % (on + off) < on);
                            if on {
                                let (x, y) = (xa + f * (xb - xa), ya + f * (yb - ya));
                                fill(x - r, y - r, x + r, y + r, *rgb);
                            }
                        }
                        along += len;
                    }
                }
                Shape::Text { x, y, text, rgb } => {
                    let mut cx = *x;
                    for ch in text.chars() {
                        for (row, bits) in font::glyph(ch).iter().enumerate() {
                            for col in 0..5 {
                                if bits & (0x10 >> col) != 0 {
                                    let (gx, gy) = (cx + f64::from(col) * 2.0, y + row as f64 * 2.0);
                                    fill(gx, gy, gx + 2.0, gy + 2.0, *rgb);
                                }
                            }
                        }
                        cx += 12.0;
                    }
                }
            }
        }
        px
    }

    /// The figure as PNG.
    pub fn png(&self) -> Result<Vec<u8>, PngError> {
        encode_rgb(self.width, self.height, &self.raster())
    }
}

/// A step for axis ticks: 1, 2, 2.5 or 5 times a power of ten, about a sixth of `span`.
pub fn tick_step(span: f64) -> f64 {
    let raw = (span / 6.0).max(1e-12);
    let mag = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 2.5, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_figure_drawn_twice() {
        let mut f = Figure::new(100, 60);
        f.rect(10.0, 10.0, 20.0, 10.0, [255, 0, 0]);
        f.line(vec![(0.0, 50.0), (100.0, 50.0)], [0, 0, 255], 2.0, None);
        f.line(vec![(0.0, 40.0), (100.0, 40.0)], [0, 128, 0], 2.0, Some((8.0, 5.0)));
        f.text(40.0, 5.0, "a<b", [0, 0, 0]);
        let svg = f.svg();
        assert!(svg.contains("<rect x=\"10.0\" y=\"10.0\" width=\"20.0\" height=\"10.0\" fill=\"#ff0000\"/>"), "{svg}");
        assert!(svg.contains("stroke-dasharray=\"8 5\""), "{svg}");
        assert!(svg.contains(">a&lt;b</text>"), "{svg}");
        let px = f.raster();
        let at = |x: usize, y: usize| [px[(y * 100 + x) * 3], px[(y * 100 + x) * 3 + 1], px[(y * 100 + x) * 3 + 2]];
        assert_eq!(at(15, 15), [255, 0, 0]);
        assert_eq!(at(50, 50), [0, 0, 255]);
        assert_eq!(at(2, 40), [0, 128, 0], "a dash starts the dashed line");
        assert_eq!(at(10, 40), [255, 255, 255], "and a gap follows 8 px later");
        assert_eq!(at(99, 0), [255, 255, 255]);
        let png = f.png().expect("png");
        let decoder = png::Decoder::new(std::io::Cursor::new(png));
        let mut reader = decoder.read_info().expect("a PNG");
        let mut buf = vec![0; reader.output_buffer_size().expect("size")];
        let info = reader.next_frame(&mut buf).expect("a frame");
        assert_eq!((info.width, info.height), (100, 60));
        assert_eq!(&buf[..info.buffer_size()], &px[..]);
    }

    #[test]
    fn a_figure_drawn_over_a_picture_keeps_the_picture_where_it_draws_nothing() {
        let mut f = Figure::new(4, 2);
        f.rect(0.0, 0.0, 1.0, 1.0, [255, 0, 0]);
        let over = f.raster_over(vec![7; 4 * 2 * 3]);
        assert_eq!(&over[..3], &[255, 0, 0]);
        assert!(over[3..].iter().all(|v| *v == 7), "{over:?}");
        // A background of another size is not used: the white canvas is.
        assert_eq!(f.raster_over(vec![7; 5]), f.raster());
    }

    #[test]
    fn an_animation_has_its_frames_and_loops() {
        let (a, b) = (vec![0u8; 4 * 2 * 3], vec![200u8; 4 * 2 * 3]);
        let png = encode_rgb_animation(4, 2, &[&a, &b, &a], 100).expect("apng");
        let decoder = png::Decoder::new(std::io::Cursor::new(png));
        let mut reader = decoder.read_info().expect("a PNG");
        let actl = reader.info().animation_control.expect("animated");
        assert_eq!((actl.num_frames, actl.num_plays), (3, 0));
        let mut buf = vec![0; reader.output_buffer_size().expect("size")];
        let mut firsts = Vec::new();
        while let Ok(info) = reader.next_frame(&mut buf) {
            firsts.push(buf[..info.buffer_size()][0]);
        }
        assert_eq!(firsts, [0, 200, 0]);
    }

    #[test]
    fn tick_steps_are_round() {
        assert_eq!(tick_step(6.0), 1.0);
        assert_eq!(tick_step(0.5), 0.1);
        assert_eq!(tick_step(13.0), 2.5);
        assert_eq!(tick_step(0.02), 0.005);
    }
}
