//! Figures, PNG and SVG: the learned model (demonstrations, GMM components as 2-sigma ellipses, GMR
//! mean +- 2 sigma per axis, like the seed's Figure 8) and setpoint traces.

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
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

/// One panel's content. Everything drawn is named in the panel's legend, which sits in a column
/// of its own to the right of the data, never over it.
pub struct Panel {
    /// Title.
    pub title: String,
    /// Y label.
    pub y_label: String,
    /// Grey lines (e.g. demonstrations).
    pub background: Vec<Series>,
    /// The grey lines' legend label ("" for none).
    pub background_label: String,
    /// Closed outlines (e.g. GMM ellipses).
    pub outlines: Vec<Series>,
    /// The outlines' legend label ("" for none).
    pub outlines_label: String,
    /// Main lines, solid, with a colour index and a legend label.
    pub lines: Vec<(usize, String, Series)>,
    /// Lines drawn dashed over the solid ones (a commanded value over what was done).
    pub dashed: Vec<(usize, String, Series)>,
    /// A band (lower, upper) over x.
    pub band: Option<Vec<(f64, f64, f64)>>,
    /// The band's legend label.
    pub band_label: String,
    /// A range of y (e.g. Table I's) shaded outside, on scale when it is near the data; when it
    /// is far, the legend says how far instead.
    pub limits: Option<(f64, f64)>,
    /// What the limits are ("Table I range").
    pub limits_label: String,
    /// Vertical event markers (x, label).
    pub events: Vec<(f64, String)>,
    /// Shaded x spans (from, to, label, colour index into [`SPAN_COLOURS`]): phases of a run.
    pub spans: Vec<(f64, f64, String, usize)>,
    /// One unit of x as long as one unit of y on the page (maps).
    pub equal_aspect: bool,
    /// The x range is at least this wide (a run that ended at once still gets readable labels).
    pub min_x_span: f64,
    /// The x range holds at least this one (a trace's whole span, frames without rows included).
    pub x_range: Option<(f64, f64)>,
    /// The y range holds at least this one (panels of one sequence drawn to one scale).
    pub y_range: Option<(f64, f64)>,
}

impl Panel {
    /// An empty panel.
    pub fn new(title: impl Into<String>, y_label: impl Into<String>) -> Self {
        Self {
            title: title.into(),
            y_label: y_label.into(),
            background: Vec::new(),
            background_label: String::new(),
            outlines: Vec::new(),
            outlines_label: String::new(),
            lines: Vec::new(),
            dashed: Vec::new(),
            band: None,
            band_label: String::new(),
            limits: None,
            limits_label: "limits".into(),
            events: Vec::new(),
            spans: Vec::new(),
            equal_aspect: false,
            min_x_span: 0.0,
            x_range: None,
            y_range: None,
        }
    }
}

/// The shades of [`Panel::spans`].
pub const SPAN_COLOURS: [RGBColor; 5] = [
    RGBColor(70, 130, 220),
    RGBColor(60, 170, 90),
    RGBColor(150, 150, 150),
    RGBColor(220, 40, 40),
    RGBColor(230, 160, 40),
];

/// A panel's ranges, and whether its limits are on scale.
struct Bounds {
    x: (f64, f64),
    y: (f64, f64),
    /// The data's own y range.
    data_y: (f64, f64),
    /// Whether the lower and the upper limit are on scale.
    limits_shown: (bool, bool),
}

fn finite_range(v: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = v
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    (lo <= hi).then_some((lo, hi))
}

fn bounds(p: &Panel) -> Bounds {
    let series = || {
        p.background
            .iter()
            .chain(&p.outlines)
            .chain(p.lines.iter().chain(&p.dashed).map(|(_, _, l)| l))
            .flatten()
    };
    let band = || p.band.iter().flatten();
    let xs = series()
        .map(|(x, _)| *x)
        .chain(band().map(|(x, _, _)| *x))
        .chain(p.events.iter().map(|(x, _)| *x))
        .chain(p.x_range.iter().flat_map(|(a, b)| [*a, *b]));
    let ys = series()
        .map(|(_, y)| *y)
        .chain(band().flat_map(|(_, lo, hi)| [*lo, *hi]))
        .chain(p.y_range.iter().flat_map(|(a, b)| [*a, *b]));
    let (x0, mut x1) = finite_range(xs).unwrap_or((0.0, 1.0));
    // no finite value on this panel (an axis the trace never reports): a plain unit range, not
    // (+inf, -inf), which the plotting library loops on
    let data_y = finite_range(ys).unwrap_or((-1.0, 1.0));
    let (mut y0, mut y1) = data_y;
    let mut limits_shown = (false, false);
    if let Some((lo, hi)) = p.limits {
        // each on scale when it is within one data span of the data
        let span = (y1 - y0).max(0.1);
        if lo > y0 - span {
            y0 = y0.min(lo);
            limits_shown.0 = true;
        }
        if hi < y1 + span {
            y1 = y1.max(hi);
            limits_shown.1 = true;
        }
    }
    x1 = x1.max(x0 + p.min_x_span.max(1e-9));
    let pad = ((y1 - y0) * 0.08).max(1e-3);
    Bounds {
        x: (x0, x1),
        y: (y0 - pad, y1 + pad),
        data_y,
        limits_shown,
    }
}

/// Widen the shorter range so one unit is as long on x as on y in a `w` x `h` pixel area.
fn equalize(b: &mut Bounds, w: f64, h: f64) {
    let (dx, dy) = (b.x.1 - b.x.0, b.y.1 - b.y.0);
    let per_px = (dx / w).max(dy / h);
    let grow = |r: &mut (f64, f64), want: f64| {
        let extra = (want - (r.1 - r.0)) / 2.0;
        *r = (r.0 - extra, r.1 + extra);
    };
    grow(&mut b.x, per_px * w);
    grow(&mut b.y, per_px * h);
}

/// The legend label of limits: their values, and for those off scale how far the data stay.
fn limits_text(
    p: &Panel,
    (lo, hi): (f64, f64),
    (d0, d1): (f64, f64),
    shown: (bool, bool),
) -> String {
    let t = format!("{} {lo:.2}..{hi:.2} {}", p.limits_label, p.y_label);
    let unit = &p.y_label;
    match shown {
        (true, true) => t,
        (false, false) => format!(
            "{t}: off scale, the data {:.2} {unit} inside",
            (d0 - lo).min(hi - d1).max(0.0)
        ),
        (false, true) => format!(
            "{t}; {lo:.2} off scale, {:.2} {unit} below the data",
            d0 - lo
        ),
        (true, false) => format!(
            "{t}; {hi:.2} off scale, {:.2} {unit} above the data",
            hi - d1
        ),
    }
}

/// Pixels of the legend column, and of the axes' label areas.
const LEGEND_W: u32 = 210;
const Y_LABEL_W: u32 = 60;
const X_LABEL_H: u32 = 30;

/// One legend entry's mark.
enum Mark {
    Line(RGBAColor, bool),
    Fill(RGBAColor),
}

fn legend_entries(p: &Panel, b: &Bounds) -> Vec<(Mark, String)> {
    let mut v = Vec::new();
    for (c, name, _) in &p.lines {
        v.push((
            Mark::Line(Palette99::pick(*c).to_rgba(), false),
            name.clone(),
        ));
    }
    for (c, name, _) in &p.dashed {
        v.push((
            Mark::Line(Palette99::pick(*c).to_rgba(), true),
            name.clone(),
        ));
    }
    if p.band.is_some() && !p.band_label.is_empty() {
        v.push((Mark::Fill(BLUE.mix(0.15)), p.band_label.clone()));
    }
    if !p.background.is_empty() && !p.background_label.is_empty() {
        v.push((
            Mark::Line(BLACK.mix(0.35), false),
            p.background_label.clone(),
        ));
    }
    if !p.outlines.is_empty() && !p.outlines_label.is_empty() {
        v.push((Mark::Line(GREEN.mix(0.9), false), p.outlines_label.clone()));
    }
    if let Some(l) = p.limits {
        v.push((
            Mark::Fill(RED.mix(0.15)),
            limits_text(p, l, b.data_y, b.limits_shown),
        ));
    }
    let mut seen = Vec::new();
    for (_, _, label, c) in &p.spans {
        if !seen.contains(label) {
            seen.push(label.clone());
            v.push((
                Mark::Fill(SPAN_COLOURS[c % SPAN_COLOURS.len()].mix(0.18)),
                label.clone(),
            ));
        }
    }
    v
}

/// `text` cut into lines of at most `n` characters at spaces.
fn wrap(text: &str, n: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for w in text.split(' ') {
        match lines.last_mut() {
            Some(l) if l.len() + 1 + w.len() <= n => {
                l.push(' ');
                l.push_str(w);
            }
            _ => lines.push(w.to_string()),
        }
    }
    lines
}

fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(Mark, String)],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let font = ("sans-serif", 12).into_font();
    let mut y = 34;
    for (mark, text) in entries {
        match mark {
            Mark::Line(c, dashed) => {
                if *dashed {
                    for x in [4, 12, 20] {
                        area.draw(&PathElement::new(
                            vec![(x, y + 6), (x + 5, y + 6)],
                            c.stroke_width(2),
                        ))?;
                    }
                } else {
                    area.draw(&PathElement::new(
                        vec![(4, y + 6), (26, y + 6)],
                        c.stroke_width(2),
                    ))?;
                }
            }
            Mark::Fill(c) => area.draw(&Rectangle::new([(4, y), (26, y + 12)], c.filled()))?,
        }
        for line in wrap(text, 28) {
            area.draw(&Text::new(line, (32, y), font.clone()))?;
            y += 15;
        }
        y += 4;
    }
    Ok(())
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    panels: &[Panel],
    x_label: &str,
    joinless: bool,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(e)?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, p) in areas.iter().zip(panels) {
        draw_panel(area, p, x_label, joinless).map_err(e)?;
    }
    root.present().map_err(e)
}

/// One panel: its chart on the left, its legend in a column on the right.
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
    x_label: &str,
    joinless: bool,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, h) = area.dim_in_pixel();
    let (plot_area, legend_area) = area.split_horizontally(w.saturating_sub(LEGEND_W));
    let mut b = bounds(p);
    if p.equal_aspect {
        // the data's pixels: the area less the margins, label areas and caption
        let pw = f64::from(w.saturating_sub(LEGEND_W + Y_LABEL_W + 16).max(1));
        let ph = f64::from(h.saturating_sub(X_LABEL_H + 16 + 24).max(1));
        equalize(&mut b, pw, ph);
    }
    let ((x0, x1), (y0, y1)) = (b.x, b.y);
    let mut chart = ChartBuilder::on(&plot_area)
        .caption(&p.title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(X_LABEL_H)
        .y_label_area_size(Y_LABEL_W)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(&p.y_label)
        .light_line_style(WHITE.mix(0.0))
        .draw()?;
    for (s0, s1, _, c) in &p.spans {
        let colour = SPAN_COLOURS[c % SPAN_COLOURS.len()].mix(0.12);
        chart.draw_series(std::iter::once(Rectangle::new(
            [(*s0, y0), (*s1, y1)],
            colour.filled(),
        )))?;
    }
    if let Some((lo, hi)) = p.limits {
        let on = [b.limits_shown.0, b.limits_shown.1];
        let both = [(lo, [(x0, y0), (x1, lo)]), (hi, [(x0, hi), (x1, y1)])];
        for (_, (v, rect)) in on.iter().zip(both).filter(|(on, _)| **on) {
            chart.draw_series(std::iter::once(Rectangle::new(
                rect,
                RED.mix(0.08).filled(),
            )))?;
            chart.draw_series(LineSeries::new([(x0, v), (x1, v)], RED.mix(0.6)))?;
        }
    }
    if let Some(band) = &p.band {
        chart.draw_series(std::iter::once(Polygon::new(
            band.iter()
                .map(|(x, lo, _)| (*x, *lo))
                .chain(band.iter().rev().map(|(x, _, hi)| (*x, *hi)))
                .collect::<Vec<_>>(),
            BLUE.mix(0.15).filled(),
        )))?;
    }
    for l in &p.background {
        chart.draw_series(LineSeries::new(l.iter().copied(), BLACK.mix(0.18)))?;
    }
    for o in &p.outlines {
        chart.draw_series(LineSeries::new(
            o.iter().copied(),
            GREEN.mix(0.9).stroke_width(1),
        ))?;
    }
    let buckets = 2 * (w.saturating_sub(LEGEND_W + Y_LABEL_W + 16)).max(1) as usize;
    for (c, _, l) in &p.lines {
        let colour = Palette99::pick(*c).to_rgba().stroke_width(3);
        let l = thin(l, (x0, x1), buckets);
        if joinless {
            // one path per segment: the bitmap backend joins a thick path's segments with
            // unbounded mitres, which turn every reversal of a noisy line into a long spike
            chart.draw_series(l.windows(2).map(|s| PathElement::new(s.to_vec(), colour)))?;
        } else {
            chart.draw_series(LineSeries::new(l.iter().copied(), colour))?;
        }
        if l.len() < 3 {
            // too short to show as a line
            chart.draw_series(l.iter().map(|p| Circle::new(*p, 4, colour.filled())))?;
        }
    }
    let dash = ((x1 - x0) / 150.0, (x1 - x0) / 300.0);
    for (c, _, l) in &p.dashed {
        let colour = Palette99::pick(*c).to_rgba().stroke_width(2);
        let l = thin(l, (x0, x1), buckets);
        if joinless {
            chart.draw_series(dashed(&l, dash).flat_map(|piece| {
                piece
                    .windows(2)
                    .map(|s| PathElement::new(s.to_vec(), colour))
                    .collect::<Vec<_>>()
            }))?;
        } else {
            chart.draw_series(dashed(&l, dash).map(|piece| PathElement::new(piece, colour)))?;
        }
    }
    draw_labels(&mut chart, p, b.x, b.y)?;
    draw_legend(&legend_area, &legend_entries(p, &b))?;
    Ok(())
}

/// The spans' names and the events' lines and labels on a panel's chart.
fn draw_labels<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    p: &Panel,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let font = ("sans-serif", 11).into_font();
    for (s0, s1, label, _) in &p.spans {
        // labelled where the span is wide enough to hold its name
        if (s1 - s0) > (x1 - x0) * 0.08 {
            chart.draw_series(std::iter::once(Text::new(
                label.clone(),
                ((s0 + s1) / 2.0, y1),
                font.color(&BLACK.mix(0.6))
                    .pos(Pos::new(HPos::Center, VPos::Top)),
            )))?;
        }
    }
    let mut last_label: Option<f64> = None;
    let mut row = 0;
    for (x, label) in &p.events {
        chart.draw_series(LineSeries::new([(*x, y0), (*x, y1)], MAGENTA.mix(0.7)))?;
        // labels near each other go one under the other; each on the side with room, never
        // cut off at the right edge
        row = match last_label {
            Some(l) if (x - l).abs() < (x1 - x0) * 0.15 => (row + 1) % 4,
            _ => 0,
        };
        last_label = Some(*x);
        let right = *x > x0 + (x1 - x0) * 0.75;
        let pos = Pos::new(if right { HPos::Right } else { HPos::Left }, VPos::Top);
        chart.draw_series(std::iter::once(Text::new(
            format!(" {label} "),
            (*x, y1 - (y1 - y0) * (0.08 + 0.1 * f64::from(row))),
            font.color(&MAGENTA).pos(pos),
        )))?;
    }
    Ok(())
}

/// `points` (in x order) with at most four per bucket of x: the first, lowest, highest and last
/// of each, in x order, so a line too dense for its pixels keeps its envelope and its ends. A
/// series of at most `4 * buckets` points is returned as it is.
fn thin(points: &[(f64, f64)], (x0, x1): (f64, f64), buckets: usize) -> Vec<(f64, f64)> {
    if points.len() <= 4 * buckets || x1 <= x0 {
        return points.to_vec();
    }
    let bucket = |x: f64| (((x - x0) / (x1 - x0) * buckets as f64) as usize).min(buckets - 1);
    let mut out = Vec::with_capacity(4 * buckets);
    let mut i = 0;
    while i < points.len() {
        let b = bucket(points[i].0);
        let mut j = i;
        let (mut lo, mut hi) = (i, i);
        while j < points.len() && bucket(points[j].0) == b {
            if points[j].1 < points[lo].1 {
                lo = j;
            }
            if points[j].1 > points[hi].1 {
                hi = j;
            }
            j += 1;
        }
        let mut keep = [i, lo, hi, j - 1];
        keep.sort_unstable();
        let mut last = usize::MAX;
        for k in keep {
            if k != last {
                out.push(points[k]);
                last = k;
            }
        }
        i = j;
    }
    out
}

/// The pieces of a dashed line along `points`: `on` long, `off` apart, in x units (for a line
/// over time; a vertical step stays one piece).
fn dashed(points: &[(f64, f64)], (on, off): (f64, f64)) -> impl Iterator<Item = Vec<(f64, f64)>> {
    let mut pieces = Vec::new();
    let mut cur = Vec::new();
    let period = on + off;
    for &(x, y) in points {
        let phase = if period > 0.0 {
            (x.rem_euclid(period)) < on
        } else {
            true
        };
        if phase {
            cur.push((x, y));
        } else if !cur.is_empty() {
            cur.push((x, y));
            pieces.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        pieces.push(cur);
    }
    pieces.into_iter()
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
        true,
    )
    .map_err(|e| format!("{}: {e}", png.display()))?;
    draw(
        SVGBackend::new(&svg, (1000, h)).into_drawing_area(),
        title,
        panels,
        x_label,
        false,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_keeps_each_buckets_envelope_and_the_ends() {
        // a noisy line: 100,000 points, a spike of 5 at x = 0.5
        let pts: Vec<(f64, f64)> = (0..100_000)
            .map(|i| {
                let x = f64::from(i) / 99_999.0;
                (
                    x,
                    if i == 50_000 {
                        5.0
                    } else {
                        f64::from(i % 7) * 0.1
                    },
                )
            })
            .collect();
        let t = thin(&pts, (0.0, 1.0), 500);
        assert!(t.len() <= 2000, "{} points", t.len());
        assert_eq!((t[0], t[t.len() - 1]), (pts[0], pts[99_999]));
        assert!(t.iter().any(|p| p.1 == 5.0), "the spike stays");
        assert!(t.windows(2).all(|w| w[0].0 <= w[1].0), "in x order");
        let short = &pts[..1000];
        assert_eq!(thin(short, (0.0, 1.0), 500), short);
    }
}
