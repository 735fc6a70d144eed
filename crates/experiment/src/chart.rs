//! The Fig. 4 chart of the paper: one bar per participant and mode (red one-way, blue
//! bidirectional), a horizontal line at each mode's mean. One layout, an `hrc_plot::Figure`
//! drawn twice: as SVG and into an RGB raster written as PNG.

use hrc_plot::{AXIS_RGB, Figure, GRID_RGB, PngError};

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

    /// The chart as a figure: grid, bars, dashed mean lines, axes, legend and labels.
    pub fn figure(&self) -> Figure {
        let l = self.layout();
        let mut f = Figure::new(WIDTH, HEIGHT);
        let right = LEFT + Self::plot_w();
        let mut v = 0.0;
        while v <= l.y_max + 1e-9 {
            f.rect(LEFT, Self::y_px(&l, v), Self::plot_w(), 1.0, GRID_RGB);
            v += l.y_step;
        }
        for b in self.bars() {
            f.rect(b.x, b.y, b.w, b.h, b.rgb);
        }
        let (m1, m2) = self.mean_lines_px();
        for (y, c) in [(m1, ONE_WAY_RGB), (m2, BIDIRECTIONAL_RGB)] {
            f.line(vec![(LEFT, y), (right, y)], c, 2.0, Some((8.0, 5.0)));
        }
        let base = TOP + Self::plot_h();
        f.rect(LEFT - 1.0, TOP, 1.0, Self::plot_h(), AXIS_RGB);
        f.rect(LEFT - 1.0, base, Self::plot_w() + 1.0, 1.0, AXIS_RGB);
        let legend_x = LEFT + Self::plot_w() - 330.0;
        for (y, c) in [(18.0, ONE_WAY_RGB), (40.0, BIDIRECTIONAL_RGB)] {
            f.rect(legend_x, y, 14.0, 14.0, c);
        }
        for (x, y, text, c) in self.labels() {
            f.text(x, y, text, c);
        }
        f
    }

    /// The chart as SVG.
    pub fn svg(&self) -> String {
        self.figure().svg()
    }

    /// The chart as PNG.
    pub fn png(&self) -> Result<Vec<u8>, PngError> {
        self.figure().png()
    }
}
