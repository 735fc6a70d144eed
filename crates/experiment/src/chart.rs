//! The Fig. 4 chart of the paper: one bar per participant and mode (red one-way, blue
//! bidirectional), a horizontal line at each mode's mean. One layout, drawn twice: as SVG
//! and into an RGB raster written as PNG.

use hrc_plot::font::glyph;
use hrc_plot::{PngError, encode_rgb};

/// Job times per participant in both modes, s.
#[derive(Debug, Clone, PartialEq)]
pub struct Chart {
    /// Title above the plot.
    pub title: String,
    /// One-way job times (penalty included), by participant.
    pub one_way_s: Vec<f64>,
    /// Bidirectional job times, by participant.
    pub bidirectional_s: Vec<f64>,
}

/// Red of the one-way bars (as in the paper).
pub const ONE_WAY_RGB: [u8; 3] = [0xd6, 0x27, 0x28];
/// Blue of the bidirectional bars.
pub const BIDIRECTIONAL_RGB: [u8; 3] = [0x1f, 0x77, 0xb4];
const AXIS_RGB: [u8; 3] = [0x22, 0x22, 0x22];
const GRID_RGB: [u8; 3] = [0xdd, 0xdd, 0xdd];

/// Chart size, px.
pub const WIDTH: u32 = 960;
/// Chart size, px.
pub const HEIGHT: u32 = 520;
const LEFT: f64 = 80.0;
const RIGHT: f64 = 40.0;
const TOP: f64 = 70.0;
const BOTTOM: f64 = 70.0;

/// A filled rectangle in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// Left, px.
    pub x: f64,
    /// Top, px.
    pub y: f64,
    /// Width, px.
    pub w: f64,
    /// Height, px.
    pub h: f64,
    /// Fill.
    pub rgb: [u8; 3],
}

struct Layout {
    y_max: f64,
    y_step: f64,
    n: usize,
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 }
}

impl Chart {
    fn layout(&self) -> Layout {
        let top = self.one_way_s.iter().chain(&self.bidirectional_s).copied().fold(0.0, f64::max).max(1.0);
        let raw = top * 1.15 / 6.0;
        let mag = 10f64.powf(raw.log10().floor());
        let y_step = [1.0, 2.0, 2.5, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
        let y_max = (top * 1.15 / y_step).ceil() * y_step;
        Layout { y_max, y_step, n: self.one_way_s.len().max(self.bidirectional_s.len()).max(1) }
    }

    fn plot_w() -> f64 {
        f64::from(WIDTH) - LEFT - RIGHT
    }

    fn plot_h() -> f64 {
        f64::from(HEIGHT) - TOP - BOTTOM
    }

    fn y_px(l: &Layout, v: f64) -> f64 {
        TOP + Self::plot_h() * (1.0 - (v / l.y_max).clamp(0.0, 1.0))
    }

    /// The bars, participant by participant (one-way first).
    pub fn bars(&self) -> Vec<Rect> {
        let l = self.layout();
        let gw = Self::plot_w() / l.n as f64;
        let mut out = Vec::new();
        for (series, offset, rgb) in
            [(&self.one_way_s, 0.12, ONE_WAY_RGB), (&self.bidirectional_s, 0.5, BIDIRECTIONAL_RGB)]
        {
            for (i, v) in series.iter().enumerate() {
                let y = Self::y_px(&l, *v);
                out.push(Rect {
                    x: LEFT + gw * (i as f64 + offset),
                    y,
                    w: gw * 0.38,
                    h: TOP + Self::plot_h() - y,
                    rgb,
                });
            }
        }
        out
    }

    /// The y pixel of each mode's mean line (one-way, bidirectional).
    pub fn mean_lines_px(&self) -> (f64, f64) {
        let l = self.layout();
        (Self::y_px(&l, mean(&self.one_way_s)), Self::y_px(&l, mean(&self.bidirectional_s)))
    }

    fn labels(&self) -> Vec<(f64, f64, String, [u8; 3])> {
        let l = self.layout();
        let gw = Self::plot_w() / l.n as f64;
        let mut t = Vec::new();
        t.push((LEFT, 10.0, self.title.clone(), AXIS_RGB));
        t.push((LEFT - 60.0, TOP - 22.0, "job time (s)".to_owned(), AXIS_RGB));
        t.push((LEFT + Self::plot_w() / 2.0 - 50.0, f64::from(HEIGHT) - 22.0, "participant".to_owned(), AXIS_RGB));
        let mut v = 0.0;
        while v <= l.y_max + 1e-9 {
            t.push((LEFT - 50.0, Self::y_px(&l, v) - 7.0, format!("{v:.0}"), AXIS_RGB));
            v += l.y_step;
        }
        for i in 0..l.n {
            t.push((LEFT + gw * (i as f64 + 0.35), TOP + Self::plot_h() + 10.0, format!("{}", i + 1), AXIS_RGB));
        }
        let legend_x = LEFT + Self::plot_w() - 330.0;
        t.push((legend_x + 22.0, 18.0, format!("one-way, mean {:.1}", mean(&self.one_way_s)), ONE_WAY_RGB));
        t.push((
            legend_x + 22.0,
            40.0,
            format!("bidirectional, mean {:.1}", mean(&self.bidirectional_s)),
            BIDIRECTIONAL_RGB,
        ));
        t
    }

    /// The chart as SVG.
    pub fn svg(&self) -> String {
        let l = self.layout();
        let hex = |c: [u8; 3]| format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2]);
        let mut s = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{WIDTH}\" height=\"{HEIGHT}\" viewBox=\"0 0 {WIDTH} {HEIGHT}\" font-family=\"sans-serif\" font-size=\"14\">\n<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n"
        );
        let mut v = 0.0;
        while v <= l.y_max + 1e-9 {
            let y = Self::y_px(&l, v);
            s.push_str(&format!(
                "<line x1=\"{LEFT}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"{}\"/>\n",
                LEFT + Self::plot_w(),
                hex(GRID_RGB)
            ));
            v += l.y_step;
        }
        for b in self.bars() {
            s.push_str(&format!(
                "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{}\"/>\n",
                b.x,
                b.y,
                b.w,
                b.h,
                hex(b.rgb)
            ));
        }
        let (m1, m2) = self.mean_lines_px();
        for (y, c) in [(m1, ONE_WAY_RGB), (m2, BIDIRECTIONAL_RGB)] {
            s.push_str(&format!(
                "<line x1=\"{LEFT}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"{}\" stroke-width=\"2\" stroke-dasharray=\"8 5\"/>\n",
                LEFT + Self::plot_w(),
                hex(c)
            ));
        }
        let base = TOP + Self::plot_h();
        s.push_str(&format!(
            "<line x1=\"{LEFT}\" y1=\"{TOP}\" x2=\"{LEFT}\" y2=\"{base}\" stroke=\"{0}\"/>\n<line x1=\"{LEFT}\" y1=\"{base}\" x2=\"{1:.1}\" y2=\"{base}\" stroke=\"{0}\"/>\n",
            hex(AXIS_RGB),
            LEFT + Self::plot_w()
        ));
        let legend_x = LEFT + Self::plot_w() - 330.0;
        for (y, c) in [(18.0, ONE_WAY_RGB), (40.0, BIDIRECTIONAL_RGB)] {
            s.push_str(&format!(
                "<rect x=\"{legend_x:.1}\" y=\"{y}\" width=\"14\" height=\"14\" fill=\"{}\"/>\n",
                hex(c)
            ));
        }
        for (x, y, text, c) in self.labels() {
            let esc = text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;");
            s.push_str(&format!("<text x=\"{x:.1}\" y=\"{:.1}\" fill=\"{}\">{esc}</text>\n", y + 12.0, hex(c)));
        }
        s.push_str("</svg>\n");
        s
    }

    /// The chart as PNG.
    pub fn png(&self) -> Result<Vec<u8>, PngError> {
        let (w, h) = (WIDTH as usize, HEIGHT as usize);
        let mut px = vec![255u8; w * h * 3];
        let mut fill = |x0: f64, y0: f64, x1: f64, y1: f64, c: [u8; 3]| {
            let (xa, xb) = (x0.round().max(0.0) as usize, (x1.round() as usize).min(w));
            let (ya, yb) = (y0.round().max(0.0) as usize, (y1.round() as usize).min(h));
            for y in ya..yb {
                for x in xa..xb {
                    px[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&c);
                }
            }
        };
        let l = self.layout();
        let right = LEFT + Self::plot_w();
        let mut v = 0.0;
        while v <= l.y_max + 1e-9 {
            let y = Self::y_px(&l, v);
            fill(LEFT, y, right, y + 1.0, GRID_RGB);
            v += l.y_step;
        }
        for b in self.bars() {
            fill(b.x, b.y, b.x + b.w, b.y + b.h, b.rgb);
        }
        let (m1, m2) = self.mean_lines_px();
        for (y, c) in [(m1, ONE_WAY_RGB), (m2, BIDIRECTIONAL_RGB)] {
            let mut x = LEFT;
            while x < right {
                fill(x, y - 1.0, (x + 8.0).min(right), y + 1.0, c);
                x += 13.0;
            }
        }
        let base = TOP + Self::plot_h();
        fill(LEFT - 1.0, TOP, LEFT, base, AXIS_RGB);
        fill(LEFT - 1.0, base, right, base + 1.0, AXIS_RGB);
        let legend_x = LEFT + Self::plot_w() - 330.0;
        for (y, c) in [(18.0, ONE_WAY_RGB), (40.0, BIDIRECTIONAL_RGB)] {
            fill(legend_x, y, legend_x + 14.0, y + 14.0, c);
        }
        for (x, y, text, c) in self.labels() {
            let mut cx = x;
            for ch in text.chars() {
                for (row, bits) in glyph(ch).iter().enumerate() {
                    for col in 0..5 {
                        if bits & (0x10 >> col) != 0 {
                            let (gx, gy) = (cx + f64::from(col) * 2.0, y + row as f64 * 2.0);
                            fill(gx, gy, gx + 2.0, gy + 2.0, c);
                        }
                    }
                }
                cx += 12.0;
            }
        }
        encode_rgb(WIDTH, HEIGHT, &px)
    }
}
