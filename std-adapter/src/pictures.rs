//! The pictures `gersho run` and `gersho eval --out` write: the cells coloured by energy
//! (`cells.svg`, as the papers' figures), the energy against update or iteration
//! (`energy.svg`, Lu 2012 Figs. 11–13) and the histogram of the dual mesh's smallest angles
//! (`angles.svg`).

use std::fmt::Write;

use gersho_core::topology::{ANGLE_BINS, ANGLE_BIN_DEGREES};
use gersho_core::DVec2;

use crate::global::UpdateRecord;
use crate::svg::{escape, num, tick_label, ticks, PathData, Svg};
use crate::tessellation::{CellShape, Tessellation};

/// Matplotlib's viridis at `k/8`, `k = 0..=8` (perceptually uniform, readable in grey and by
/// colour-blind readers); linear interpolation between them stays within a few units of the
/// full table.
const VIRIDIS: [[u8; 3]; 9] = [
    [0x44, 0x01, 0x54],
    [0x47, 0x2d, 0x7b],
    [0x3b, 0x52, 0x8b],
    [0x2c, 0x72, 0x8e],
    [0x21, 0x90, 0x8c],
    [0x27, 0xad, 0x81],
    [0x5d, 0xc8, 0x63],
    [0xaa, 0xdc, 0x32],
    [0xfd, 0xe7, 0x25],
];

/// Fill of the interior cells whose valence is not 6 (viridis has no neutral grey, so they
/// cannot be mistaken for an energy).
pub const DEFECT_GREY: [u8; 3] = [0xa0, 0xa0, 0xa0];

/// Viridis at `t` (clamped to [0, 1]; NaN as 0).
pub fn viridis(t: f64) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * 8.0;
    let k = (x.floor() as usize).min(7);
    let f = x - k as f64;
    let (a, b) = (VIRIDIS[k], VIRIDIS[k + 1]);
    let mix = |i: usize| (a[i] as f64 + (b[i] as f64 - a[i] as f64) * f).round() as u8;
    [mix(0), mix(1), mix(2)]
}

fn hex(c: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

/// Longer side of the drawn domain, pixels.
const PLOT_SIZE: f64 = 800.0;
/// Margin around the domain, pixels.
const MARGIN: f64 = 20.0;
/// Height of the caption line above the domain.
const CAPTION: f64 = 30.0;
/// Width of the legend to the right of the domain.
const LEGEND: f64 = 190.0;

/// Where domain coordinates land on the page (y up in the domain, down in SVG).
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    min: DVec2,
    max_y: f64,
    scale: f64,
    left: f64,
    top: f64,
    /// Size of the drawn domain, pixels.
    pub size: (f64, f64),
}

impl Frame {
    /// The frame of `t`'s bounding box, its longer side 800 pixels.
    pub fn of(t: &Tessellation) -> Self {
        let b = t.bounding_box;
        let s = b.size();
        let scale = PLOT_SIZE / s.x.max(s.y);
        Frame {
            min: b.min,
            max_y: b.max.y,
            scale,
            left: MARGIN,
            top: MARGIN + CAPTION,
            size: (s.x * scale, s.y * scale),
        }
    }

    /// The pixel of domain point `p`.
    pub fn px(&self, p: DVec2) -> (f64, f64) {
        (
            self.left + (p.x - self.min.x) * self.scale,
            self.top + (self.max_y - p.y) * self.scale,
        )
    }

    /// The page size of [`cells_svg`].
    pub fn page(&self) -> (f64, f64) {
        (
            self.left + self.size.0 + MARGIN + LEGEND,
            (self.top + self.size.1 + MARGIN).max(self.top + 300.0),
        )
    }
}

/// The translates of a cell to draw: on a periodic domain every image by one period that
/// overlaps the rectangle (the clip path cuts them), so that cells reaching past one side
/// also fill the other; just the cell itself otherwise.
fn images(t: &Tessellation, cell: &CellShape) -> Vec<DVec2> {
    let Some(p) = t.period else {
        return vec![DVec2::ZERO];
    };
    let (mut lo, mut hi) = (DVec2::INFINITY, DVec2::NEG_INFINITY);
    for v in cell.rings.iter().flatten() {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    let mut out = Vec::new();
    for ky in -1..=1 {
        for kx in -1..=1 {
            let d = DVec2::new(kx as f64 * p.x, ky as f64 * p.y);
            let (a, b) = (lo + d, hi + d);
            if a.x < p.x && b.x > 0.0 && a.y < p.y && b.y > 0.0 {
                out.push(d);
            }
        }
    }
    out
}

/// The cells of `t`: filled by energy (viridis, lowest to highest cell energy, with a colour
/// bar), interior cells whose valence is not 6 grey, Voronoi edges dark, sites as dots, ∂Ω
/// outlined (a periodic rectangle dashed, its cells clipped to it); `caption` on top.
pub fn cells_svg(t: &Tessellation, caption: &str) -> String {
    let frame = Frame::of(t);
    let (w, h) = frame.page();
    let mut svg = Svg::new(w, h);
    let (lo, hi) = colour_range(t.energy_range());
    let span = hi - lo;
    let colour = |c: &CellShape| {
        if c.is_defect() {
            DEFECT_GREY
        } else if span > 0.0 {
            viridis((c.energy - lo) / span)
        } else {
            viridis(0.5)
        }
    };
    svg.text(MARGIN, MARGIN + 12.0, 14.0, "start", caption);
    let stops: String = (0..VIRIDIS.len())
        .map(|k| {
            format!(
                "<stop offset=\"{}\" stop-color=\"{}\"/>",
                num(k as f64 / 8.0),
                hex(VIRIDIS[k])
            )
        })
        .collect();
    let (x0, y0) = frame.px(t.bounding_box.min);
    let (x1, y1) = frame.px(t.bounding_box.max);
    let _ = write!(
        svg_raw(&mut svg),
        "<defs><linearGradient id=\"viridis\" x1=\"0\" y1=\"1\" x2=\"0\" y2=\"0\">{stops}</linearGradient>"
    );
    let periodic = t.period.is_some();
    if periodic {
        svg.raw(&format!(
            "<clipPath id=\"domain\"><rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\"/></clipPath>",
            num(x0),
            num(y1),
            num(x1 - x0),
            num(y0 - y1)
        ));
    }
    svg.raw("</defs>\n");
    svg.raw(if periodic {
        "<g id=\"cells\" clip-path=\"url(#domain)\">\n"
    } else {
        "<g id=\"cells\">\n"
    });
    let mut edges = PathData::new();
    for cell in &t.cells {
        let mut d = PathData::new();
        for shift in images(t, cell) {
            for ring in &cell.rings {
                d.polygon(ring.iter().map(|&v| frame.px(v + shift)));
            }
            for e in &cell.edges {
                edges.move_to(frame.px(e[0] + shift));
                edges.line_to(frame.px(e[1] + shift));
            }
        }
        d.write(&mut svg, &format!("fill=\"{}\"", hex(colour(cell))));
    }
    let spacing = frame.scale * (t.evaluation.area / t.cells.len().max(1) as f64).sqrt();
    let edge_width = (0.04 * spacing).clamp(0.3, 1.2);
    edges.write(
        &mut svg,
        &format!(
            "fill=\"none\" stroke=\"#1a1a1a\" stroke-width=\"{}\" stroke-linecap=\"round\"",
            num(edge_width)
        ),
    );
    svg.raw("</g>\n");
    // Dots a tenth of the mean spacing, but no wider than a fifth of their own cell's: under
    // a varying density the small cells would otherwise be all dot.
    let r = (0.1 * spacing).clamp(0.45, 3.0);
    svg.raw("<g id=\"sites\" fill=\"black\">\n");
    for cell in &t.cells {
        let area: f64 = cell.rings.iter().map(|ring| ring_area(ring)).sum();
        let ri = r.min(0.2 * frame.scale * area.sqrt()).max(0.35);
        let (x, y) = frame.px(cell.site);
        let _ = writeln!(
            svg_raw(&mut svg),
            "<circle cx=\"{}\" cy=\"{}\" r=\"{}\"/>",
            num(x),
            num(y),
            num(ri)
        );
    }
    svg.raw("</g>\n");
    if periodic {
        svg.rect(
            x0,
            y1,
            x1 - x0,
            y0 - y1,
            "fill=\"none\" stroke=\"black\" stroke-width=\"1.5\" stroke-dasharray=\"6 4\"",
        );
    } else {
        let mut b = PathData::new();
        for e in &t.boundary {
            b.move_to(frame.px(e[0]));
            b.line_to(frame.px(e[1]));
        }
        b.write(
            &mut svg,
            "id=\"boundary\" fill=\"none\" stroke=\"black\" stroke-width=\"1.5\" stroke-linecap=\"round\"",
        );
    }
    legend(&mut svg, &frame, t, lo, hi);
    svg.finish()
}

/// The energies the colour map spans: the cells' range, widened about its middle to at least
/// 1% of it, so that equal cells (a perfect lattice, whose energies differ only by rounding)
/// come out one colour instead of the rounding noise stretched over the whole map.
pub fn colour_range((lo, hi): (f64, f64)) -> (f64, f64) {
    let mid = 0.5 * (lo + hi);
    let half = (0.5 * (hi - lo)).max(0.005 * mid.abs());
    (mid - half, mid + half)
}

/// The area of a polygon (shoelace, either orientation).
fn ring_area(ring: &[DVec2]) -> f64 {
    let n = ring.len();
    let twice: f64 = (0..n).map(|k| ring[k].perp_dot(ring[(k + 1) % n])).sum();
    0.5 * twice.abs()
}

/// The colour bar and the grey swatch, right of the domain.
fn legend(svg: &mut Svg, frame: &Frame, t: &Tessellation, lo: f64, hi: f64) {
    let x = frame.left + frame.size.0 + MARGIN + 10.0;
    let top = frame.top + 10.0;
    let bar_h = (frame.size.1 * 0.6).clamp(150.0, 320.0);
    svg.text(x, top, 13.0, "start", "cell energy");
    let bar_top = top + 12.0;
    svg.rect(
        x,
        bar_top,
        22.0,
        bar_h,
        "fill=\"url(#viridis)\" stroke=\"black\" stroke-width=\"0.5\"",
    );
    for (frac, v) in [(0.0, hi), (0.5, 0.5 * (lo + hi)), (1.0, lo)] {
        let y = bar_top + frac * bar_h;
        svg.line((x + 22.0, y), (x + 27.0, y), "stroke=\"black\"");
        svg.text(x + 30.0, y + 4.0, 12.0, "start", &format!("{v:.4e}"));
    }
    let sw = bar_top + bar_h + 24.0;
    svg.rect(
        x,
        sw,
        22.0,
        14.0,
        &format!(
            "fill=\"{}\" stroke=\"black\" stroke-width=\"0.5\"",
            hex(DEFECT_GREY)
        ),
    );
    let defects = t.cells.iter().filter(|c| c.is_defect()).count();
    svg.text(x + 30.0, sw + 11.0, 12.0, "start", "interior, valence ≠ 6");
    svg.text(
        x + 30.0,
        sw + 27.0,
        12.0,
        "start",
        &format!("{defects} of {} interior", t.quality.interior),
    );
}

fn svg_raw(svg: &mut Svg) -> &mut String {
    svg.buffer()
}

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Style {
    /// A polyline of this width, pixels.
    Line(f64),
    /// A dot of this radius at every point, pixels.
    Dots(f64),
    /// A staircase of this width: each value holds until the next point (a value that changes
    /// only at updates, such as the best energy so far).
    Steps(f64),
}

/// One series of a [`LinePlot`].
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// (x, y) points; non-finite ones are skipped.
    pub points: Vec<(f64, f64)>,
    /// SVG colour.
    pub colour: &'static str,
    /// Line or dots.
    pub style: Style,
    /// Whether its points set the y range (others are clipped to it).
    pub sets_range: bool,
}

/// A plot of series against a common x axis, with ticks, labels and a legend.
#[derive(Clone, Debug)]
pub struct LinePlot {
    /// Caption above the plot.
    pub title: String,
    /// x axis label.
    pub x_label: String,
    /// y axis label.
    pub y_label: String,
    /// The series, drawn in order.
    pub series: Vec<Series>,
}

const PLOT_W: f64 = 640.0;
const PLOT_H: f64 = 380.0;
const PLOT_LEFT: f64 = 100.0;
const PLOT_TOP: f64 = 58.0;

/// Axes with nice ticks over `[x0, x1] × [y0, y1]`; returns the map to pixels.
fn axes(
    svg: &mut Svg,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    x_label: &str,
    y_label: &str,
) -> impl Fn(f64, f64) -> (f64, f64) {
    let sx = PLOT_W / (x1 - x0);
    let sy = PLOT_H / (y1 - y0);
    let map = move |x: f64, y: f64| (PLOT_LEFT + (x - x0) * sx, PLOT_TOP + PLOT_H - (y - y0) * sy);
    svg.rect(
        PLOT_LEFT,
        PLOT_TOP,
        PLOT_W,
        PLOT_H,
        "fill=\"none\" stroke=\"black\"",
    );
    let (xt, xstep) = ticks(x0, x1, 8);
    let xl = x0.abs().max(x1.abs());
    for x in xt {
        let (px, py) = map(x, y0);
        svg.line((px, py), (px, py + 5.0), "stroke=\"black\"");
        svg.line((px, PLOT_TOP), (px, py), "stroke=\"#dddddd\"");
        svg.text(px, py + 19.0, 12.0, "middle", &tick_label(x, xstep, xl));
    }
    let (yt, ystep) = ticks(y0, y1, 6);
    let yl = y0.abs().max(y1.abs());
    for y in yt {
        let (px, py) = map(x0, y);
        svg.line((px - 5.0, py), (px, py), "stroke=\"black\"");
        svg.line((px, py), (PLOT_LEFT + PLOT_W, py), "stroke=\"#dddddd\"");
        svg.text(px - 8.0, py + 4.0, 12.0, "end", &tick_label(y, ystep, yl));
    }
    svg.text(
        PLOT_LEFT + PLOT_W / 2.0,
        PLOT_TOP + PLOT_H + 42.0,
        13.0,
        "middle",
        x_label,
    );
    let (lx, ly) = (22.0, PLOT_TOP + PLOT_H / 2.0);
    svg.raw(&format!(
        "<text x=\"{}\" y=\"{}\" font-size=\"13\" text-anchor=\"middle\" transform=\"rotate(-90 {} {})\">{}</text>\n",
        num(lx),
        num(ly),
        num(lx),
        num(ly),
        escape(y_label)
    ));
    map
}

/// Pads a range by 4% on each side (and widens an empty one).
fn padded(lo: f64, hi: f64) -> (f64, f64) {
    let span = hi - lo;
    if span > 0.0 {
        (lo - 0.04 * span, hi + 0.04 * span)
    } else {
        let d = if lo == 0.0 { 1.0 } else { lo.abs() * 1e-6 };
        (lo - d, hi + d)
    }
}

/// The SVG of `plot`.
pub fn line_plot_svg(plot: &LinePlot) -> String {
    let mut svg = Svg::new(PLOT_LEFT + PLOT_W + 30.0, PLOT_TOP + PLOT_H + 60.0);
    svg.text(PLOT_LEFT, 30.0, 14.0, "start", &plot.title);
    let finite = |s: &Series| {
        s.points
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect::<Vec<_>>()
    };
    let (mut xr, mut yr) = (
        (f64::INFINITY, f64::NEG_INFINITY),
        (f64::INFINITY, f64::NEG_INFINITY),
    );
    for s in &plot.series {
        for (x, y) in finite(s) {
            xr = (xr.0.min(x), xr.1.max(x));
            if s.sets_range {
                yr = (yr.0.min(y), yr.1.max(y));
            }
        }
    }
    if !xr.0.is_finite() {
        xr = (0.0, 1.0);
    }
    if !yr.0.is_finite() {
        yr = (0.0, 1.0);
    }
    if xr.1 <= xr.0 {
        xr.1 = xr.0 + 1.0;
    }
    let yr = padded(yr.0, yr.1);
    let map = axes(&mut svg, xr, yr, &plot.x_label, &plot.y_label);
    svg.raw(&format!(
        "<defs><clipPath id=\"plot\"><rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\"/></clipPath></defs>\n<g clip-path=\"url(#plot)\">\n",
        num(PLOT_LEFT), num(PLOT_TOP), num(PLOT_W), num(PLOT_H)
    ));
    for s in &plot.series {
        let pts = finite(s);
        match s.style {
            Style::Line(width) | Style::Steps(width) => {
                let mut d = PathData::new();
                for (k, &(x, y)) in pts.iter().enumerate() {
                    if k == 0 {
                        d.move_to(map(x, y));
                    } else {
                        if matches!(s.style, Style::Steps(_)) {
                            d.line_to(map(x, pts[k - 1].1));
                        }
                        d.line_to(map(x, y));
                    }
                }
                d.write(
                    &mut svg,
                    &format!(
                        "fill=\"none\" stroke=\"{}\" stroke-width=\"{}\" stroke-linejoin=\"round\"",
                        s.colour,
                        num(width)
                    ),
                );
            }
            Style::Dots(r) => {
                let _ = writeln!(svg_raw(&mut svg), "<g fill=\"{}\">", s.colour);
                for &(x, y) in &pts {
                    let (px, py) = map(x, y);
                    let _ = writeln!(
                        svg_raw(&mut svg),
                        "<circle cx=\"{}\" cy=\"{}\" r=\"{}\"/>",
                        num(px),
                        num(py),
                        num(r)
                    );
                }
                svg.raw("</g>\n");
            }
        }
    }
    svg.raw("</g>\n");
    // Legend, top right inside the plot.
    let lx = PLOT_LEFT + PLOT_W - 190.0;
    svg.rect(
        lx - 8.0,
        PLOT_TOP + 4.0,
        186.0,
        18.0 * plot.series.len() as f64 + 6.0,
        "fill=\"white\" fill-opacity=\"0.85\" stroke=\"#bbbbbb\"",
    );
    for (k, s) in plot.series.iter().enumerate() {
        let y = PLOT_TOP + 18.0 + 18.0 * k as f64;
        match s.style {
            Style::Line(width) | Style::Steps(width) => svg.line(
                (lx, y - 4.0),
                (lx + 24.0, y - 4.0),
                &format!("stroke=\"{}\" stroke-width=\"{}\"", s.colour, num(width)),
            ),
            Style::Dots(r) => svg.raw(&format!(
                "<circle cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"{}\"/>\n",
                num(lx + 12.0),
                num(y - 4.0),
                num(r.max(2.0)),
                s.colour
            )),
        }
        svg.text(lx + 30.0, y, 12.0, "start", &s.label);
    }
    svg.finish()
}

/// Lu 2012 Figs. 11–13: the energy of every update of a global method — each proposal's
/// local minimum (dots), the current minimiser and the best so far — from the start
/// minimiser's `start_energy` at update 0.
pub fn global_energy_plot(trace: &[UpdateRecord], start_energy: f64, title: &str) -> LinePlot {
    let with_start = |f: fn(&UpdateRecord) -> f64| {
        std::iter::once((0.0, start_energy))
            .chain(trace.iter().map(|r| (r.update as f64, f(r))))
            .collect::<Vec<_>>()
    };
    LinePlot {
        title: title.to_string(),
        x_label: "update".into(),
        y_label: "energy F".into(),
        series: vec![
            Series {
                label: "proposal minimum".into(),
                points: trace.iter().map(|r| (r.update as f64, r.energy)).collect(),
                colour: "#9a9a9a",
                style: Style::Dots(1.8),
                sets_range: false,
            },
            Series {
                label: "current".into(),
                points: with_start(|r| r.current),
                colour: "#21908c",
                style: Style::Steps(1.5),
                sets_range: true,
            },
            Series {
                label: "best so far".into(),
                points: with_start(|r| r.best),
                colour: "#440154",
                style: Style::Steps(2.5),
                sets_range: true,
            },
        ],
    }
}

/// The energy after every iteration of a local method.
pub fn local_energy_plot(energies: &[f64], title: &str) -> LinePlot {
    LinePlot {
        title: title.to_string(),
        x_label: "iteration".into(),
        y_label: "energy F".into(),
        series: vec![Series {
            label: "energy".into(),
            points: energies
                .iter()
                .enumerate()
                .map(|(k, &e)| ((k + 1) as f64, e))
                .collect(),
            colour: "#3b528b",
            style: Style::Line(1.8),
            sets_range: true,
        }],
    }
}

/// The histogram of the dual triangles' smallest angles in 5° bins (SPEC §5), with the
/// minimum and the mean marked.
pub fn angles_svg(t: &Tessellation, caption: &str) -> String {
    quality_angles_svg(&t.quality, caption)
}

/// [`angles_svg`] of any dual mesh's figures (a remeshed surface's too).
pub fn quality_angles_svg(q: &gersho_core::Quality, caption: &str) -> String {
    let mut svg = Svg::new(PLOT_LEFT + PLOT_W + 30.0, PLOT_TOP + PLOT_H + 60.0);
    svg.text(PLOT_LEFT, 22.0, 14.0, "start", caption);
    let stats = format!(
        "smallest angles of the {} dual triangles: min {:.2}°, mean {:.2}°",
        q.triangles, q.min_angle, q.mean_min_angle
    );
    svg.text(PLOT_LEFT, 40.0, 12.0, "start", &stats);
    let top = q.angle_histogram.iter().copied().max().unwrap_or(0).max(1) as f64;
    let x1 = ANGLE_BINS as f64 * ANGLE_BIN_DEGREES;
    let map = axes(
        &mut svg,
        (0.0, x1),
        (0.0, top * 1.08),
        "smallest angle of a dual triangle, degrees",
        "triangles",
    );
    for (k, &count) in q.angle_histogram.iter().enumerate() {
        if count == 0 {
            continue;
        }
        let a = k as f64 * ANGLE_BIN_DEGREES;
        let (px0, py0) = map(a, 0.0);
        let (px1, py1) = map(a + ANGLE_BIN_DEGREES, count as f64);
        svg.rect(
            px0 + 1.0,
            py1,
            px1 - px0 - 2.0,
            py0 - py1,
            "fill=\"#3b528b\"",
        );
        svg.text(
            (px0 + px1) / 2.0,
            py1 - 4.0,
            11.0,
            "middle",
            &count.to_string(),
        );
    }
    if q.triangles > 0 {
        for (v, colour, label) in [
            (q.min_angle, "#d62728", "min"),
            (q.mean_min_angle, "#27ad81", "mean"),
        ] {
            let (px, _) = map(v, 0.0);
            svg.line(
                (px, PLOT_TOP),
                (px, PLOT_TOP + PLOT_H),
                &format!("stroke=\"{colour}\" stroke-width=\"1.5\" stroke-dasharray=\"5 3\""),
            );
            svg.text(px, PLOT_TOP - 3.0, 11.0, "middle", label);
        }
    }
    svg.finish()
}

/// Writes `dual.obj` and, with `svg`, `cells.svg`, `angles.svg` and (given a plot)
/// `energy.svg` into `dir`, each through [`crate::output::write_atomic`]; returns the names
/// written.
///
/// # Errors
/// The first I/O error.
pub fn write_all(
    dir: &std::path::Path,
    t: &Tessellation,
    caption: &str,
    energy: Option<&LinePlot>,
    svg: bool,
) -> std::io::Result<Vec<&'static str>> {
    use crate::output::write_atomic;
    let mut written = vec!["dual.obj"];
    write_atomic(
        &dir.join("dual.obj"),
        crate::mesh::dual_obj(t, caption).as_bytes(),
    )?;
    if svg {
        write_atomic(&dir.join("cells.svg"), cells_svg(t, caption).as_bytes())?;
        write_atomic(&dir.join("angles.svg"), angles_svg(t, caption).as_bytes())?;
        written.extend(["cells.svg", "angles.svg"]);
        if let Some(plot) = energy {
            write_atomic(&dir.join("energy.svg"), line_plot_svg(plot).as_bytes())?;
            written.push("energy.svg");
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viridis_runs_from_purple_to_yellow() {
        assert_eq!(viridis(0.0), VIRIDIS[0]);
        assert_eq!(viridis(1.0), VIRIDIS[8]);
        assert_eq!(viridis(0.5), VIRIDIS[4]);
        assert_eq!(viridis(f64::NAN), VIRIDIS[0]);
        assert_eq!(viridis(7.0), VIRIDIS[8]);
        // Lightness grows along the map: the sum of channels is a crude proxy.
        let sum = |c: [u8; 3]| c.iter().map(|&v| v as u32).sum::<u32>();
        assert!(sum(viridis(0.1)) < sum(viridis(0.6)) && sum(viridis(0.6)) < sum(viridis(0.95)));
    }

    #[test]
    fn one_path_per_cell_and_a_colour_bar() {
        let sites = [0.25, 0.25, 0.75, 0.25, 0.25, 0.75, 0.7, 0.8];
        let t = Tessellation::capture(
            &gersho_core::Domain::unit(),
            crate::DensityKind::Uniform,
            &sites,
        )
        .unwrap();
        let s = cells_svg(&t, "test");
        let cells = s.split("<g id=\"cells\">").nth(1).unwrap();
        let cells = cells.split("</g>").next().unwrap();
        // Four cell paths and the edge path.
        assert_eq!(cells.matches("<path").count(), 5);
        assert_eq!(s.matches("<circle").count(), 4);
        assert!(s.contains("url(#viridis)") && s.contains("id=\"boundary\""));
    }
}
