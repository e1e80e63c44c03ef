//! A small SVG chart: axes with nice ticks (linear or log y), lines with gaps, bands, error
//! bars, markers, histograms, colour maps with contours and a colour bar, arrows, a legend and
//! notes. Marks are kept in data coordinates and placed when the chart is written, so ranges
//! can follow the data. Text is SVG text; [`crate::png`] rasterises it with an embedded font.

use std::fmt::Write;

/// Colour-blind-safe palette (Okabe & Ito), for methods and seeds.
pub const PALETTE: [&str; 8] = ["#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#999999", "#000000"];
/// Names of the [`PALETTE`] colours, for captions.
pub const PALETTE_NAMES: [&str; 8] = ["blue", "vermilion", "green", "pink", "orange", "sky blue", "grey", "black"];
/// Exploration designs and arrows.
pub const EXPLORE: &str = "#D55E00";
/// Exploitation designs and arrows.
pub const EXPLOIT: &str = "#0072B2";
/// Preset designs.
pub const PRESET: &str = "#555555";
/// Divergence markers.
pub const ALERT: &str = "#C00000";

/// The font stack of every chart; `png` loads an embedded Ubuntu as the generic sans-serif.
pub const FONT: &str = "Ubuntu, 'DejaVu Sans', Arial, sans-serif";

/// How a line is stroked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dash {
    /// Solid (exploitation designs, main curves).
    Solid,
    /// Dotted (exploration designs).
    Dotted,
    /// Dashed (second series of a pair, references).
    Dashed,
}

impl Dash {
    fn attr(self) -> &'static str {
        match self {
            Self::Solid => "",
            Self::Dotted => r#" stroke-dasharray="1.5,3" stroke-linecap="round""#,
            Self::Dashed => r#" stroke-dasharray="6,4""#,
        }
    }
}

/// Marker shapes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    /// A filled circle.
    Circle,
    /// A filled square.
    Square,
    /// An upward triangle (values beyond the top of the axis: divergences).
    Triangle,
    /// A cross.
    Cross,
}

/// A linear colour scale from `lo` to `hi` over viridis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ColorScale {
    /// Value at the dark end.
    pub lo: f64,
    /// Value at the bright end.
    pub hi: f64,
}

impl ColorScale {
    /// Colour of `value` (the middle of the map when the scale is flat).
    pub fn color(&self, value: f64) -> String {
        let t = if self.hi > self.lo { ((value - self.lo) / (self.hi - self.lo)).clamp(0.0, 1.0) } else { 0.5 };
        viridis(t)
    }
}

/// Viridis through five of its stops, linearly between them.
fn viridis(t: f64) -> String {
    const STOPS: [[f64; 3]; 5] = [[68.0, 1.0, 84.0], [59.0, 82.0, 139.0], [33.0, 145.0, 140.0], [94.0, 201.0, 98.0], [253.0, 231.0, 37.0]];
    let pos = t * 4.0;
    let i = (pos.floor() as usize).min(3);
    let f = pos - i as f64;
    let c: Vec<u8> = (0..3).map(|k| (STOPS[i][k] + f * (STOPS[i + 1][k] - STOPS[i][k])).round() as u8).collect();
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

/// One cell of a colour map, in data coordinates; `None` is drawn as a hatched grey cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cell {
    /// Left, right, bottom, top.
    pub rect: [f64; 4],
    /// Value, or `None` where there is none (outside the design bounds).
    pub value: Option<f64>,
}

#[derive(Clone, Debug)]
enum Mark {
    Line { pts: Vec<[f64; 2]>, color: String, width: f64, dash: Dash },
    Band { pts: Vec<[f64; 3]>, color: String },
    ErrorBars { pts: Vec<[f64; 3]>, color: String },
    Points { pts: Vec<[f64; 2]>, color: String, shape: Shape, size: f64 },
    Bars { bins: Vec<[f64; 3]>, color: String, opacity: f64 },
    Cells { cells: Vec<Cell>, scale: ColorScale },
    Segments { segs: Vec<[[f64; 2]; 2]>, color: String, width: f64 },
    Arrow { from: [f64; 2], to: [f64; 2], color: String },
    VLine { x: f64, color: String, dash: Dash },
    HLine { y: f64, color: String, dash: Dash },
    Label { at: [f64; 2], text: String, color: String },
}

impl Mark {
    /// Every (x, y) the mark covers, for automatic ranges (NaN ignored by the caller).
    fn extent(&self) -> Vec<[f64; 2]> {
        match self {
            Mark::Line { pts, .. } | Mark::Points { pts, .. } => pts.clone(),
            Mark::Band { pts, .. } | Mark::ErrorBars { pts, .. } => pts.iter().flat_map(|p| [[p[0], p[1]], [p[0], p[2]]]).collect(),
            Mark::Bars { bins, .. } => bins.iter().flat_map(|b| [[b[0], 0.0], [b[1], b[2]]]).collect(),
            Mark::Cells { cells, .. } => cells.iter().flat_map(|c| [[c.rect[0], c.rect[2]], [c.rect[1], c.rect[3]]]).collect(),
            Mark::Segments { segs, .. } => segs.iter().flat_map(|s| [s[0], s[1]]).collect(),
            Mark::Arrow { from, to, .. } => vec![*from, *to],
            Mark::VLine { x, .. } => vec![[*x, f64::NAN]],
            Mark::HLine { y, .. } => vec![[f64::NAN, *y]],
            Mark::Label { at, .. } => vec![*at],
        }
    }
}

struct LegendEntry {
    label: String,
    color: String,
    dash: Dash,
    shape: Option<Shape>,
}

/// A chart under construction; [`Chart::to_svg`] writes it.
pub struct Chart {
    title: String,
    width: f64,
    height: f64,
    x_label: String,
    y_label: String,
    x_range: Option<(f64, f64)>,
    y_range: Option<(f64, f64)>,
    y_log: bool,
    integer_x: bool,
    marks: Vec<Mark>,
    legend: Vec<LegendEntry>,
    notes: Vec<String>,
    colorbar: Option<(ColorScale, String)>,
}

const LEFT: f64 = 68.0;
const TOP: f64 = 34.0;
const BOTTOM: f64 = 46.0;
const RIGHT: f64 = 18.0;
const LEGEND_WIDTH: f64 = 170.0;
const COLORBAR_WIDTH: f64 = 74.0;

/// Pixel placement of the plot area.
struct Frame {
    x0: f64,
    y0: f64,
    w: f64,
    h: f64,
    x: (f64, f64),
    y: (f64, f64),
    log: bool,
}

impl Frame {
    fn px(&self, p: [f64; 2]) -> Option<[f64; 2]> {
        let y = if self.log { (p[1] > 0.0).then(|| p[1].log10())? } else { p[1] };
        if !p[0].is_finite() || !y.is_finite() {
            return None;
        }
        Some([self.sx(p[0]), self.y0 + self.h - (y - self.y.0) / (self.y.1 - self.y.0) * self.h])
    }

    fn sx(&self, x: f64) -> f64 {
        self.x0 + (x - self.x.0) / (self.x.1 - self.x.0) * self.w
    }

    /// Pixel y of a value already on the axis scale (log10 for log axes).
    fn sy_axis(&self, y: f64) -> f64 {
        self.y0 + self.h - (y - self.y.0) / (self.y.1 - self.y.0) * self.h
    }
}

impl Chart {
    /// An empty `width` × `height` chart titled `title`.
    pub fn new(title: impl Into<String>, width: f64, height: f64) -> Self {
        Self {
            title: title.into(),
            width,
            height,
            x_label: String::new(),
            y_label: String::new(),
            x_range: None,
            y_range: None,
            y_log: false,
            integer_x: false,
            marks: Vec::new(),
            legend: Vec::new(),
            notes: Vec::new(),
            colorbar: None,
        }
    }

    /// Names the axes.
    pub fn labels(mut self, x: impl Into<String>, y: impl Into<String>) -> Self {
        self.x_label = x.into();
        self.y_label = y.into();
        self
    }

    /// Fixes the x range (else it follows the data).
    pub fn x_range(mut self, lo: f64, hi: f64) -> Self {
        self.x_range = Some((lo, hi));
        self
    }

    /// Fixes the y range (else it follows the data); values beyond it are clipped.
    pub fn y_range(mut self, lo: f64, hi: f64) -> Self {
        self.y_range = Some((lo, hi));
        self
    }

    /// Logarithmic y axis (non-positive values are not drawn).
    pub fn y_log(mut self) -> Self {
        self.y_log = true;
        self
    }

    /// x ticks at whole numbers only (design indices).
    pub fn integer_x(mut self) -> Self {
        self.integer_x = true;
        self
    }

    /// A polyline; non-finite points break it.
    pub fn line(&mut self, pts: Vec<[f64; 2]>, color: &str, width: f64, dash: Dash) {
        self.marks.push(Mark::Line { pts, color: color.into(), width, dash });
    }

    /// A shaded band between `lo` and `hi` over x (`[x, lo, hi]` rows).
    pub fn band(&mut self, pts: Vec<[f64; 3]>, color: &str) {
        self.marks.push(Mark::Band { pts, color: color.into() });
    }

    /// Vertical error bars (`[x, lo, hi]` rows).
    pub fn error_bars(&mut self, pts: Vec<[f64; 3]>, color: &str) {
        self.marks.push(Mark::ErrorBars { pts, color: color.into() });
    }

    /// Markers.
    pub fn points(&mut self, pts: Vec<[f64; 2]>, color: &str, shape: Shape, size: f64) {
        self.marks.push(Mark::Points { pts, color: color.into(), shape, size });
    }

    /// Histogram bars (`[left, right, height]` rows).
    pub fn bars(&mut self, bins: Vec<[f64; 3]>, color: &str, opacity: f64) {
        self.marks.push(Mark::Bars { bins, color: color.into(), opacity });
    }

    /// A colour map of cells, and its colour bar titled `label`.
    pub fn cells(&mut self, cells: Vec<Cell>, scale: ColorScale, label: &str) {
        self.marks.push(Mark::Cells { cells, scale });
        self.colorbar = Some((scale, label.into()));
    }

    /// Line segments (contour lines).
    pub fn segments(&mut self, segs: Vec<[[f64; 2]; 2]>, color: &str, width: f64) {
        self.marks.push(Mark::Segments { segs, color: color.into(), width });
    }

    /// An arrow from `from` to `to`.
    pub fn arrow(&mut self, from: [f64; 2], to: [f64; 2], color: &str) {
        self.marks.push(Mark::Arrow { from, to, color: color.into() });
    }

    /// A vertical rule at `x`.
    pub fn vline(&mut self, x: f64, color: &str, dash: Dash) {
        self.marks.push(Mark::VLine { x, color: color.into(), dash });
    }

    /// A horizontal rule at `y`.
    pub fn hline(&mut self, y: f64, color: &str, dash: Dash) {
        self.marks.push(Mark::HLine { y, color: color.into(), dash });
    }

    /// A small text at a data point.
    pub fn label(&mut self, at: [f64; 2], text: impl Into<String>, color: &str) {
        self.marks.push(Mark::Label { at, text: text.into(), color: color.into() });
    }

    /// A legend entry for a line (and optional marker).
    pub fn legend(&mut self, label: impl Into<String>, color: &str, dash: Dash, shape: Option<Shape>) {
        self.legend.push(LegendEntry { label: label.into(), color: color.into(), dash, shape });
    }

    /// A boxed note in the middle of the plot ("σ = 0 everywhere", "no data"); the embedded font has
    /// Latin, Greek and common symbols, not every mathematical sign.
    pub fn note(&mut self, text: impl Into<String>) {
        self.notes.push(text.into());
    }

    /// The chart as a standalone SVG document.
    pub fn to_svg(&self) -> String {
        let mut out = svg_header(self.width, self.height);
        self.render(&mut out, 0.0, 0.0, "c");
        out.push_str("</svg>\n");
        out
    }

    /// Writes the chart's elements with its top left at (`dx`, `dy`); `id` keeps clip ids
    /// unique when several charts share a document.
    fn render(&self, out: &mut String, dx: f64, dy: f64, id: &str) {
        let frame = self.frame(dx, dy);
        let _ = writeln!(out, r##"<rect x="{dx}" y="{dy}" width="{}" height="{}" fill="#ffffff"/>"##, self.width, self.height);
        let _ = writeln!(
            out,
            r#"<clipPath id="clip-{id}"><rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}"/></clipPath>"#,
            frame.x0, frame.y0, frame.w, frame.h
        );
        self.axes(out, &frame);
        let _ = writeln!(out, r#"<g clip-path="url(#clip-{id})">"#);
        for mark in &self.marks {
            draw(out, &frame, mark);
        }
        out.push_str("</g>\n");
        let _ = writeln!(
            out,
            r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="#444" stroke-width="1"/>"##,
            frame.x0, frame.y0, frame.w, frame.h
        );
        text(out, [dx + 10.0, dy + 20.0], &self.title, 14.0, "start", "#222", "bold");
        self.draw_legend(out, &frame);
        self.draw_colorbar(out, &frame);
        for (k, note) in self.notes.iter().enumerate() {
            let at = [frame.x0 + frame.w / 2.0, frame.y0 + frame.h / 2.0 + 22.0 * k as f64];
            let w = 7.0 * note.chars().count() as f64 + 16.0;
            let _ = writeln!(
                out,
                r##"<rect x="{:.1}" y="{:.1}" width="{w:.1}" height="20" rx="3" fill="#ffffff" fill-opacity="0.88" stroke="#888"/>"##,
                at[0] - w / 2.0,
                at[1] - 14.0
            );
            text(out, at, note, 12.0, "middle", "#222", "normal");
        }
    }

    fn frame(&self, dx: f64, dy: f64) -> Frame {
        let right =
            RIGHT + if self.legend.is_empty() { 0.0 } else { LEGEND_WIDTH } + if self.colorbar.is_some() { COLORBAR_WIDTH } else { 0.0 };
        let points: Vec<[f64; 2]> = self.marks.iter().flat_map(Mark::extent).collect();
        let x = self.x_range.unwrap_or_else(|| padded(points.iter().map(|p| p[0]), false));
        let y = match self.y_range {
            Some((lo, hi)) if self.y_log => (lo.max(f64::MIN_POSITIVE).log10(), hi.log10()),
            Some(r) => r,
            None if self.y_log => padded(points.iter().map(|p| p[1]).filter(|v| *v > 0.0).map(f64::log10), false),
            None => padded(points.iter().map(|p| p[1]), true),
        };
        Frame { x0: dx + LEFT, y0: dy + TOP, w: self.width - LEFT - right, h: self.height - TOP - BOTTOM, x, y, log: self.y_log }
    }

    fn axes(&self, out: &mut String, f: &Frame) {
        let grid = |out: &mut String, a: [f64; 2], b: [f64; 2]| {
            let _ = writeln!(
                out,
                r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#e4e4e4" stroke-width="1"/>"##,
                a[0], a[1], b[0], b[1]
            );
        };
        let x_ticks = if self.integer_x { integer_ticks(f.x) } else { nice_ticks(f.x) };
        for t in x_ticks {
            let x = f.sx(t);
            grid(out, [x, f.y0], [x, f.y0 + f.h]);
            text(out, [x, f.y0 + f.h + 16.0], &tick_label(t), 11.0, "middle", "#333", "normal");
        }
        let y_ticks: Vec<(f64, String)> = if f.log {
            log_ticks(f.y).into_iter().map(|t| (t, tick_label(10f64.powf(t)))).collect()
        } else {
            nice_ticks(f.y).into_iter().map(|t| (t, tick_label(t))).collect()
        };
        for (t, label) in y_ticks {
            let y = f.sy_axis(t);
            grid(out, [f.x0, y], [f.x0 + f.w, y]);
            text(out, [f.x0 - 6.0, y + 4.0], &label, 11.0, "end", "#333", "normal");
        }
        text(out, [f.x0 + f.w / 2.0, f.y0 + f.h + 36.0], &self.x_label, 12.5, "middle", "#222", "normal");
        let (lx, ly) = (f.x0 - 52.0, f.y0 + f.h / 2.0);
        let _ = writeln!(
            out,
            r##"<text x="{lx:.1}" y="{ly:.1}" font-size="12.5" text-anchor="middle" fill="#222" transform="rotate(-90 {lx:.1} {ly:.1})">{}</text>"##,
            escape(&self.y_label)
        );
    }

    fn draw_legend(&self, out: &mut String, f: &Frame) {
        let x = f.x0 + f.w + 12.0 + if self.colorbar.is_some() { COLORBAR_WIDTH } else { 0.0 };
        for (k, e) in self.legend.iter().enumerate() {
            let y = f.y0 + 8.0 + 18.0 * k as f64;
            let _ = writeln!(
                out,
                r#"<line x1="{x:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="{}" stroke-width="2"{}/>"#,
                x + 24.0,
                e.color,
                e.dash.attr()
            );
            if let Some(shape) = e.shape {
                marker(out, [x + 12.0, y], shape, 4.0, &e.color);
            }
            text(out, [x + 30.0, y + 4.0], &e.label, 11.0, "start", "#222", "normal");
        }
    }

    fn draw_colorbar(&self, out: &mut String, f: &Frame) {
        let Some((scale, label)) = &self.colorbar else { return };
        let (x, steps) = (f.x0 + f.w + 14.0, 48);
        let h = f.h / steps as f64;
        for i in 0..steps {
            let t = (i as f64 + 0.5) / steps as f64;
            let y = f.y0 + f.h - (i + 1) as f64 * h;
            let _ = writeln!(out, r#"<rect x="{x:.1}" y="{y:.2}" width="14" height="{:.2}" fill="{}"/>"#, h + 0.3, viridis(t));
        }
        let _ = writeln!(out, r##"<rect x="{x:.1}" y="{:.1}" width="14" height="{:.1}" fill="none" stroke="#444"/>"##, f.y0, f.h);
        for (t, value) in [(0.0, scale.lo), (0.5, (scale.lo + scale.hi) / 2.0), (1.0, scale.hi)] {
            text(out, [x + 18.0, f.y0 + f.h * (1.0 - t) + 4.0], &tick_label(value), 10.5, "start", "#333", "normal");
        }
        text(out, [x, f.y0 - 6.0], label, 11.0, "start", "#222", "normal");
    }
}

/// Several charts in one SVG, `cols` per row (small multiples).
pub fn grid(charts: &[Chart], cols: usize) -> String {
    let cols = cols.max(1);
    let (w, h) = charts.iter().fold((0.0f64, 0.0f64), |(w, h), c| (w.max(c.width), h.max(c.height)));
    let rows = charts.len().div_ceil(cols);
    let mut out = svg_header(w * cols.min(charts.len()).max(1) as f64, h * rows.max(1) as f64);
    for (i, chart) in charts.iter().enumerate() {
        chart.render(&mut out, (i % cols) as f64 * w, (i / cols) as f64 * h, &format!("c{i}"));
    }
    out.push_str("</svg>\n");
    out
}

fn svg_header(width: f64, height: f64) -> String {
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" viewBox=\"0 0 {width} {height}\" font-family=\"{FONT}\">\n"
    )
}

fn draw(out: &mut String, f: &Frame, mark: &Mark) {
    match mark {
        Mark::Line { pts, color, width, dash } => {
            for run in finite_runs(f, pts) {
                let _ = writeln!(
                    out,
                    r#"<polyline points="{}" fill="none" stroke="{color}" stroke-width="{width}" stroke-linejoin="round"{}/>"#,
                    coords(&run),
                    dash.attr()
                );
                if run.len() == 1 {
                    marker(out, run[0], Shape::Circle, width + 1.0, color);
                }
            }
        }
        Mark::Band { pts, color } => {
            let lo: Vec<[f64; 2]> = pts.iter().map(|p| [p[0], p[1]]).collect();
            let hi: Vec<[f64; 2]> = pts.iter().map(|p| [p[0], p[2]]).collect();
            for (a, b) in finite_runs(f, &lo).into_iter().zip(finite_runs(f, &hi)) {
                let ring: Vec<[f64; 2]> = a.iter().copied().chain(b.iter().rev().copied()).collect();
                let _ = writeln!(out, r#"<polygon points="{}" fill="{color}" fill-opacity="0.18" stroke="none"/>"#, coords(&ring));
            }
        }
        Mark::ErrorBars { pts, color } => {
            for p in pts {
                if let (Some(a), Some(b)) = (f.px([p[0], p[1]]), f.px([p[0], p[2]])) {
                    let _ = writeln!(
                        out,
                        r#"<path d="M{:.1},{:.1}V{:.1}M{:.1},{:.1}h6M{:.1},{:.1}h6" stroke="{color}" stroke-width="1.2" fill="none"/>"#,
                        a[0],
                        a[1],
                        b[1],
                        a[0] - 3.0,
                        a[1],
                        a[0] - 3.0,
                        b[1]
                    );
                }
            }
        }
        Mark::Points { pts, color, shape, size } => {
            for p in pts.iter().filter_map(|&p| f.px(p)) {
                marker(out, p, *shape, *size, color);
            }
        }
        Mark::Bars { bins, color, opacity } => {
            for b in bins {
                let base = if f.log { 10f64.powf(f.y.0) } else { 0.0 };
                if let (Some(a), Some(c)) = (f.px([b[0], base]), f.px([b[1], b[2]])) {
                    let _ = writeln!(
                        out,
                        r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="{color}" fill-opacity="{opacity}" stroke="#ffffff" stroke-width="0.5"/>"##,
                        a[0],
                        c[1],
                        (c[0] - a[0]).max(0.5),
                        (a[1] - c[1]).max(0.0)
                    );
                }
            }
        }
        Mark::Cells { cells, scale } => {
            for c in cells {
                if let (Some(a), Some(b)) = (f.px([c.rect[0], c.rect[2]]), f.px([c.rect[1], c.rect[3]])) {
                    let fill = c.value.map_or_else(|| "#d9d9d9".to_string(), |v| scale.color(v));
                    let _ = writeln!(
                        out,
                        r#"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}" fill="{fill}" shape-rendering="crispEdges"/>"#,
                        a[0],
                        b[1],
                        b[0] - a[0] + 0.4,
                        a[1] - b[1] + 0.4
                    );
                }
            }
        }
        Mark::Segments { segs, color, width } => {
            let mut d = String::new();
            for s in segs {
                if let (Some(a), Some(b)) = (f.px(s[0]), f.px(s[1])) {
                    let _ = write!(d, "M{:.1},{:.1}L{:.1},{:.1}", a[0], a[1], b[0], b[1]);
                }
            }
            if !d.is_empty() {
                let _ = writeln!(out, r#"<path d="{d}" stroke="{color}" stroke-width="{width}" fill="none" stroke-opacity="0.8"/>"#);
            }
        }
        Mark::Arrow { from, to, color } => {
            if let (Some(a), Some(b)) = (f.px(*from), f.px(*to)) {
                arrow(out, a, b, color);
            }
        }
        Mark::VLine { x, color, dash } => {
            let px = f.sx(*x);
            let _ = writeln!(
                out,
                r#"<line x1="{px:.1}" y1="{:.1}" x2="{px:.1}" y2="{:.1}" stroke="{color}" stroke-width="1"{}/>"#,
                f.y0,
                f.y0 + f.h,
                dash.attr()
            );
        }
        Mark::HLine { y, color, dash } => {
            if let Some(p) = f.px([f.x.0, *y]) {
                let _ = writeln!(
                    out,
                    r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{color}" stroke-width="1"{}/>"#,
                    f.x0,
                    p[1],
                    f.x0 + f.w,
                    p[1],
                    dash.attr()
                );
            }
        }
        Mark::Label { at, text: t, color } => {
            if let Some(p) = f.px(*at) {
                text(out, [p[0] + 5.0, p[1] - 5.0], t, 10.0, "start", color, "normal");
            }
        }
    }
}

/// Consecutive drawable points, in pixels.
fn finite_runs(f: &Frame, pts: &[[f64; 2]]) -> Vec<Vec<[f64; 2]>> {
    let mut runs = vec![Vec::new()];
    for p in pts {
        match f.px(*p) {
            Some(q) => runs.last_mut().expect("never empty").push(q),
            None if !runs.last().expect("never empty").is_empty() => runs.push(Vec::new()),
            None => {}
        }
    }
    runs.retain(|r| !r.is_empty());
    runs
}

fn coords(pts: &[[f64; 2]]) -> String {
    pts.iter().map(|p| format!("{:.1},{:.1}", p[0], p[1])).collect::<Vec<_>>().join(" ")
}

fn marker(out: &mut String, p: [f64; 2], shape: Shape, size: f64, color: &str) {
    let [x, y] = p;
    let _ = match shape {
        Shape::Circle => writeln!(out, r#"<circle cx="{x:.1}" cy="{y:.1}" r="{size}" fill="{color}"/>"#),
        Shape::Square => writeln!(
            out,
            r#"<rect x="{:.1}" y="{:.1}" width="{}" height="{}" fill="{color}"/>"#,
            x - size,
            y - size,
            2.0 * size,
            2.0 * size
        ),
        Shape::Triangle => writeln!(
            out,
            r#"<path d="M{x:.1},{:.1}L{:.1},{:.1}L{:.1},{:.1}Z" fill="{color}"/>"#,
            y - 1.2 * size,
            x + size,
            y + 0.8 * size,
            x - size,
            y + 0.8 * size
        ),
        Shape::Cross => writeln!(
            out,
            r#"<path d="M{:.1},{:.1}L{:.1},{:.1}M{:.1},{:.1}L{:.1},{:.1}" stroke="{color}" stroke-width="1.8"/>"#,
            x - size,
            y - size,
            x + size,
            y + size,
            x - size,
            y + size,
            x + size,
            y - size
        ),
    };
}

fn arrow(out: &mut String, a: [f64; 2], b: [f64; 2], color: &str) {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len = (dx * dx + dy * dy).sqrt();
    if len < 1.0 {
        return;
    }
    let (ux, uy) = (dx / len, dy / len);
    let head = 8.0f64.min(0.5 * len);
    let tip = [b[0] - 3.0 * ux, b[1] - 3.0 * uy];
    let base = [tip[0] - head * ux, tip[1] - head * uy];
    let (l, r) = ([base[0] - 0.45 * head * uy, base[1] + 0.45 * head * ux], [base[0] + 0.45 * head * uy, base[1] - 0.45 * head * ux]);
    let _ = writeln!(
        out,
        r#"<path d="M{:.1},{:.1}L{:.1},{:.1}" stroke="{color}" stroke-width="1.6"/><path d="M{:.1},{:.1}L{:.1},{:.1}L{:.1},{:.1}Z" fill="{color}"/>"#,
        a[0], a[1], base[0], base[1], tip[0], tip[1], l[0], l[1], r[0], r[1]
    );
}

fn text(out: &mut String, at: [f64; 2], s: &str, size: f64, anchor: &str, color: &str, weight: &str) {
    if s.is_empty() {
        return;
    }
    let _ = writeln!(
        out,
        r#"<text x="{:.1}" y="{:.1}" font-size="{size}" text-anchor="{anchor}" fill="{color}" font-weight="{weight}">{}</text>"#,
        at[0],
        at[1],
        escape(s)
    );
}

/// Text made safe for XML and HTML.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// The range of the finite values, widened by 4 % (and to include 0 for `with_zero` ranges that
/// come close to it); a unit range around a constant.
fn padded(values: impl Iterator<Item = f64>, with_zero: bool) -> (f64, f64) {
    let Some((mut lo, hi)) = crate::stats::finite_range(values) else { return (0.0, 1.0) };
    if with_zero && lo > 0.0 && lo < 0.25 * hi {
        lo = 0.0;
    }
    if hi - lo <= f64::EPSILON * hi.abs().max(1.0) {
        let half = 0.5 * lo.abs().max(1.0);
        return (lo - half, hi + half);
    }
    let pad = 0.04 * (hi - lo);
    (lo - pad, hi + pad)
}

/// Ticks at multiples of a 1, 2 or 5 × 10^k step inside the range, about five of them.
fn nice_ticks(range: (f64, f64)) -> Vec<f64> {
    ticks_every(range, nice_step((range.1 - range.0) / 5.0))
}

/// The smallest 1, 2 or 5 × 10^k step at least `raw` (NaN for an empty range).
fn nice_step(raw: f64) -> f64 {
    if !(raw > 0.0 && raw.is_finite()) {
        return f64::NAN;
    }
    let mag = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag)
}

fn ticks_every((lo, hi): (f64, f64), step: f64) -> Vec<f64> {
    if !step.is_finite() {
        return vec![lo];
    }
    ((lo / step).ceil() as i64..=(hi / step).floor() as i64).map(|k| k as f64 * step).collect()
}

/// Ticks of a log axis (range in log10 units): every decade, and 2× and 5× marks when the
/// range spans fewer than three decades.
fn log_ticks((lo, hi): (f64, f64)) -> Vec<f64> {
    let marks: &[f64] = if hi - lo < 3.0 { &[1.0, 2.0, 5.0] } else { &[1.0] };
    (lo.floor() as i32..=hi.ceil() as i32)
        .flat_map(|e| marks.iter().map(move |m| (m * 10f64.powi(e)).log10()))
        .filter(|t| *t >= lo && *t <= hi)
        .collect()
}

/// Whole-number ticks inside the range, about ten of them at most.
fn integer_ticks(range: (f64, f64)) -> Vec<f64> {
    ticks_every(range, nice_step((range.1 - range.0) / 12.0).max(1.0))
}

fn tick_label(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{v:.0e}")
    } else if a >= 100.0 || (v.fract() == 0.0) {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// Contour lines of a grid at `level` by marching squares: `values[j][i]` at `(xs[i], ys[j])`;
/// cells with a missing corner are skipped.
pub fn contour(xs: &[f64], ys: &[f64], values: &[Vec<Option<f64>>], level: f64) -> Vec<[[f64; 2]; 2]> {
    let mut segs = Vec::new();
    for j in 0..ys.len().saturating_sub(1) {
        for i in 0..xs.len().saturating_sub(1) {
            let corner = |di: usize, dj: usize| values[j + dj][i + di].map(|v| ([xs[i + di], ys[j + dj]], v));
            let (Some(a), Some(b), Some(c), Some(d)) = (corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)) else {
                continue;
            };
            // Crossings on the four edges, in order around the cell.
            let cross: Vec<[f64; 2]> = [(a, b), (b, c), (c, d), (d, a)]
                .iter()
                .filter(|((_, v0), (_, v1))| (*v0 < level) != (*v1 < level))
                .map(|((p0, v0), (p1, v1))| {
                    let t = (level - v0) / (v1 - v0);
                    [p0[0] + t * (p1[0] - p0[0]), p0[1] + t * (p1[1] - p0[1])]
                })
                .collect();
            match cross.len() {
                2 => segs.push([cross[0], cross[1]]),
                4 => segs.extend([[cross[0], cross[1]], [cross[2], cross[3]]]),
                _ => {}
            }
        }
    }
    segs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_inside_the_range() {
        assert_eq!(nice_ticks((0.0, 10.0)), [0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        assert_eq!(nice_ticks((-0.03, 0.26)), [0.0, 0.1, 0.2]);
        assert_eq!(integer_ticks((0.6, 3.4)), [1.0, 2.0, 3.0]);
        let decade = log_ticks((-3.2, -2.1)).iter().map(|t| 10f64.powf(*t)).collect::<Vec<_>>();
        assert_eq!(decade.len(), 3);
        assert!((decade[0] - 1e-3).abs() < 1e-12 && (decade[2] - 5e-3).abs() < 1e-12, "{decade:?}");
        assert_eq!(log_ticks((0.0, 6.0)).len(), 7, "decades only over a wide range");
        assert_eq!(integer_ticks((0.5, 12.5)).len(), 12, "every design of a short run");
        let ticks = integer_ticks((0.0, 50.0));
        assert!(ticks.iter().all(|t| t.fract() == 0.0) && ticks.len() <= 11, "{ticks:?}");
    }

    /// The contour of the cone r = |(x, y)| at level 1 is the unit circle.
    #[test]
    fn contour_of_a_cone_is_a_circle() {
        let xs: Vec<f64> = (0..41).map(|i| -2.0 + 0.1 * i as f64).collect();
        let values: Vec<Vec<Option<f64>>> = xs.iter().map(|&y| xs.iter().map(|&x| Some((x * x + y * y).sqrt())).collect()).collect();
        let segs = contour(&xs, &xs, &values, 1.0);
        assert!(segs.len() > 20);
        for p in segs.iter().flatten() {
            let r = (p[0] * p[0] + p[1] * p[1]).sqrt();
            assert!((r - 1.0).abs() < 0.01, "{p:?} at r = {r}");
        }
    }

    #[test]
    fn svg_is_well_formed_and_escaped() {
        let mut c = Chart::new("a < b & c", 400.0, 300.0).labels("x", "y");
        c.line(vec![[0.0, 1.0], [1.0, f64::NAN], [2.0, 3.0], [3.0, 2.0]], PALETTE[0], 2.0, Dash::Dotted);
        c.legend("series \"one\"", PALETTE[0], Dash::Dotted, Some(Shape::Circle));
        let svg = c.to_svg();
        assert!(svg.contains("a &lt; b &amp; c") && svg.contains("series &quot;one&quot;"));
        assert_eq!(svg.matches("<polyline").count(), 2, "the NaN splits the line");
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    }
}
