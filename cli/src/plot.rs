//! Figures, PNG and SVG: the learned model (demonstrations, GMM components as 2-sigma ellipses, GMR
//! mean +- 2 sigma per axis, like the seed's Figure 8) and setpoint traces.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Where the plot font is looked for (Debian's fonts-dejavu-core).
pub const FONT_PATHS: [&str; 2] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

static FONT: OnceLock<Result<(), String>> = OnceLock::new();

/// Register the font plotters draws text with (once).
pub fn ensure_font() -> Result<(), String> {
    FONT.get_or_init(|| {
        let path = FONT_PATHS.iter().find(|p| Path::new(p).exists()).ok_or_else(|| {
            format!(
                "plots need a TrueType font: none of {} exists (apt-get install fonts-dejavu-core)",
                FONT_PATHS.join(", ")
            )
        })?;
        let bytes = std::fs::read(path).map_err(|e| format!("{path}: {e}"))?;
        plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            Box::leak(bytes.into_boxed_slice()),
        )
        .map_err(|_| format!("{path}: not a usable font"))
    })
    .clone()
}

/// A series: (x, y) points.
pub type Series = Vec<(f64, f64)>;

/// One panel's content.
pub struct Panel {
    /// Title.
    pub title: String,
    /// Y label.
    pub y_label: String,
    /// Grey lines (e.g. demonstrations).
    pub background: Vec<Series>,
    /// Closed outlines (e.g. GMM ellipses).
    pub outlines: Vec<Series>,
    /// Main lines with a colour index and a legend label.
    pub lines: Vec<(usize, String, Series)>,
    /// A band (lower, upper) over x.
    pub band: Option<Vec<(f64, f64, f64)>>,
    /// The band's legend label.
    pub band_label: String,
    /// Horizontal shaded ranges outside [lo, hi] (e.g. the Table I range): drawn as limit lines.
    pub limits: Option<(f64, f64)>,
    /// Vertical event markers (x, label).
    pub events: Vec<(f64, String)>,
}

impl Panel {
    /// An empty panel.
    pub fn new(title: impl Into<String>, y_label: impl Into<String>) -> Self {
        Self {
            title: title.into(),
            y_label: y_label.into(),
            background: Vec::new(),
            outlines: Vec::new(),
            lines: Vec::new(),
            band: None,
            band_label: String::new(),
            limits: None,
            events: Vec::new(),
        }
    }
}

fn bounds(p: &Panel) -> (f64, f64, f64, f64) {
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for l in p
        .background
        .iter()
        .chain(&p.outlines)
        .chain(p.lines.iter().map(|(_, _, l)| l))
    {
        for (x, y) in l {
            xs.push(*x);
            ys.push(*y);
        }
    }
    if let Some(b) = &p.band {
        for (x, lo, hi) in b {
            xs.push(*x);
            ys.push(*lo);
            ys.push(*hi);
        }
    }
    let fin = |v: &Vec<f64>, f: fn(f64, f64) -> f64, init: f64| {
        v.iter().copied().filter(|x| x.is_finite()).fold(init, f)
    };
    let (x0, x1) = (
        fin(&xs, f64::min, f64::INFINITY),
        fin(&xs, f64::max, f64::NEG_INFINITY),
    );
    let (mut y0, mut y1) = (
        fin(&ys, f64::min, f64::INFINITY),
        fin(&ys, f64::max, f64::NEG_INFINITY),
    );
    if !(y0.is_finite() && y1.is_finite()) {
        // no finite value on this panel (an axis the trace never reports): a plain unit range,
        // not (+inf, -inf), which the plotting library loops on
        (y0, y1) = (-1.0, 1.0);
    }
    if let Some((lo, hi)) = p.limits {
        // show the limits if they are near the data
        let span = (y1 - y0).max(0.1);
        if lo > y0 - span {
            y0 = y0.min(lo);
        }
        if hi < y1 + span {
            y1 = y1.max(hi);
        }
    }
    let pad = ((y1 - y0) * 0.08).max(1e-3);
    if !(x0.is_finite() && x1.is_finite()) {
        return (0.0, 1.0, 0.0, 1.0);
    }
    (x0, x1.max(x0 + 1e-9), y0 - pad, y1 + pad)
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    panels: &[Panel],
    x_label: &str,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(e)?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, p) in areas.iter().zip(panels) {
        let (x0, x1, y0, y1) = bounds(p);
        let mut chart = ChartBuilder::on(area)
            .caption(&p.title, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(&p.y_label)
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(e)?;
        if let Some((lo, hi)) = p.limits {
            for v in [lo, hi] {
                if v >= y0 && v <= y1 {
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            if v == lo {
                                [(x0, y0), (x1, v)]
                            } else {
                                [(x0, v), (x1, y1)]
                            },
                            RED.mix(0.08).filled(),
                        )))
                        .map_err(e)?;
                    chart
                        .draw_series(LineSeries::new([(x0, v), (x1, v)], RED.mix(0.6)))
                        .map_err(e)?;
                }
            }
        }
        if let Some(b) = &p.band {
            chart
                .draw_series(std::iter::once(Polygon::new(
                    b.iter()
                        .map(|(x, lo, _)| (*x, *lo))
                        .chain(b.iter().rev().map(|(x, _, hi)| (*x, *hi)))
                        .collect::<Vec<_>>(),
                    BLUE.mix(0.15).filled(),
                )))
                .map_err(e)?
                .label(p.band_label.clone())
                .legend(|(x, y)| {
                    Rectangle::new([(x, y - 4), (x + 14, y + 4)], BLUE.mix(0.15).filled())
                });
        }
        for l in &p.background {
            chart
                .draw_series(LineSeries::new(l.iter().copied(), BLACK.mix(0.18)))
                .map_err(e)?;
        }
        for o in &p.outlines {
            chart
                .draw_series(LineSeries::new(
                    o.iter().copied(),
                    GREEN.mix(0.9).stroke_width(1),
                ))
                .map_err(e)?;
        }
        for (c, name, l) in &p.lines {
            let color = Palette99::pick(*c).to_rgba();
            chart
                .draw_series(LineSeries::new(l.iter().copied(), color.stroke_width(2)))
                .map_err(e)?
                .label(name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 14, y)], color.stroke_width(2))
                });
        }
        for (x, label) in &p.events {
            chart
                .draw_series(LineSeries::new([(*x, y0), (*x, y1)], MAGENTA.mix(0.7)))
                .map_err(e)?;
            chart
                .draw_series(std::iter::once(Text::new(
                    label.clone(),
                    (*x, y1),
                    ("sans-serif", 11).into_font().color(&MAGENTA),
                )))
                .map_err(e)?;
        }
        if !p.lines.is_empty() || p.band.is_some() {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK.mix(0.3))
                .draw()
                .map_err(e)?;
        }
    }
    root.present().map_err(e)
}

/// Write `stem.png` and `stem.svg` with the panels stacked.
pub fn write(stem: &Path, title: &str, panels: &[Panel], x_label: &str) -> crate::fail::Result {
    write_both(stem, title, panels, x_label).map_err(crate::fail::Fail::system)
}

fn write_both(stem: &Path, title: &str, panels: &[Panel], x_label: &str) -> Result<(), String> {
    ensure_font()?;
    let h = 260 * panels.len() as u32 + 40;
    let png = with_ext(stem, "png");
    let svg = with_ext(stem, "svg");
    draw(
        BitMapBackend::new(&png, (1000, h)).into_drawing_area(),
        title,
        panels,
        x_label,
    )
    .map_err(|e| format!("{}: {e}", png.display()))?;
    draw(
        SVGBackend::new(&svg, (1000, h)).into_drawing_area(),
        title,
        panels,
        x_label,
    )
    .map_err(|e| format!("{}: {e}", svg.display()))?;
    Ok(())
}

/// `STEM.EXT`, the extension appended (a stem's own dots are part of its name).
pub fn with_ext(stem: &Path, ext: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// The 2-sigma ellipse of a 2x2 covariance around a mean.
pub fn ellipse(mx: f64, my: f64, cxx: f64, cxy: f64, cyy: f64) -> Vec<(f64, f64)> {
    let m = nalgebra::Matrix2::new(cxx, cxy, cxy, cyy);
    let eig = m.symmetric_eigen();
    (0..=48)
        .map(|i| {
            let a = i as f64 / 48.0 * std::f64::consts::TAU;
            let v = eig.eigenvectors.column(0)
                * (2.0 * eig.eigenvalues[0].max(0.0).sqrt() * a.cos())
                + eig.eigenvectors.column(1) * (2.0 * eig.eigenvalues[1].max(0.0).sqrt() * a.sin());
            (mx + v[0], my + v[1])
        })
        .collect()
}
