//! A tiny SVG writer: a string with helpers for numbers, paths and text. Pictures of 16,000
//! cells are megabytes of path data, so numbers are written short (two decimals of a pixel,
//! trailing zeros dropped) and directly into one buffer.

use std::fmt::Write;

/// An SVG document being written.
pub struct Svg {
    out: String,
}

impl Svg {
    /// A document of `width` × `height` pixels on a white background.
    pub fn new(width: f64, height: f64) -> Self {
        let mut out = String::with_capacity(1 << 16);
        let (w, h) = (num(width), num(height));
        let _ = write!(
            out,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" \
             viewBox=\"0 0 {w} {h}\" font-family=\"DejaVu Sans, Arial, sans-serif\">\n\
             <rect width=\"{w}\" height=\"{h}\" fill=\"white\"/>\n"
        );
        Svg { out }
    }

    /// Appends markup as it is.
    pub fn raw(&mut self, markup: &str) {
        self.out.push_str(markup);
    }

    /// The document so far, to write into directly (with `std::fmt::Write`).
    pub fn buffer(&mut self) -> &mut String {
        &mut self.out
    }

    /// Appends a short number (see [`num`]).
    pub fn num(&mut self, v: f64) {
        push_num(&mut self.out, v);
    }

    /// Appends `<text>` at (`x`, `y`), `anchor` being `start`, `middle` or `end`; `content` is
    /// escaped.
    pub fn text(&mut self, x: f64, y: f64, size: f64, anchor: &str, content: &str) {
        let _ = writeln!(
            self.out,
            "<text x=\"{}\" y=\"{}\" font-size=\"{}\" text-anchor=\"{anchor}\">{}</text>",
            num(x),
            num(y),
            num(size),
            escape(content)
        );
    }

    /// Appends a line from `a` to `b` with the given stroke attributes.
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), attrs: &str) {
        let _ = writeln!(
            self.out,
            "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" {attrs}/>",
            num(a.0),
            num(a.1),
            num(b.0),
            num(b.1)
        );
    }

    /// Appends a rectangle.
    pub fn rect(&mut self, x: f64, y: f64, w: f64, h: f64, attrs: &str) {
        let _ = writeln!(
            self.out,
            "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" {attrs}/>",
            num(x),
            num(y),
            num(w),
            num(h)
        );
    }

    /// The finished document.
    pub fn finish(mut self) -> String {
        self.out.push_str("</svg>\n");
        self.out
    }
}

/// Path data: `M`/`L`/`Z` commands with short numbers.
#[derive(Default)]
pub struct PathData {
    d: String,
}

impl PathData {
    /// Empty path data.
    pub fn new() -> Self {
        Self::default()
    }

    /// Starts a subpath at `p`.
    pub fn move_to(&mut self, p: (f64, f64)) {
        self.d.push('M');
        self.pair(p);
    }

    /// A straight segment to `p`.
    pub fn line_to(&mut self, p: (f64, f64)) {
        self.d.push('L');
        self.pair(p);
    }

    /// Closes the subpath.
    pub fn close(&mut self) {
        self.d.push('Z');
    }

    /// A closed polygon.
    pub fn polygon(&mut self, points: impl IntoIterator<Item = (f64, f64)>) {
        let mut first = true;
        for p in points {
            if first {
                self.move_to(p);
                first = false;
            } else {
                self.line_to(p);
            }
        }
        if !first {
            self.close();
        }
    }

    /// True if nothing was added.
    pub fn is_empty(&self) -> bool {
        self.d.is_empty()
    }

    fn pair(&mut self, (x, y): (f64, f64)) {
        push_num(&mut self.d, x);
        // A negative number separates itself; otherwise a space is needed.
        if !(y < 0.0 && num(y).starts_with('-')) {
            self.d.push(' ');
        }
        push_num(&mut self.d, y);
    }

    /// Appends `<path d="…" attrs/>` to `svg` (nothing if the path is empty).
    pub fn write(&self, svg: &mut Svg, attrs: &str) {
        if self.d.is_empty() {
            return;
        }
        svg.raw("<path d=\"");
        svg.raw(&self.d);
        svg.raw("\" ");
        svg.raw(attrs);
        svg.raw("/>\n");
    }
}

/// `v` with at most two decimals, trailing zeros and a negative zero dropped (`12.5`, `-3`,
/// `0.07`); a non-finite value as 0 so that the document stays valid.
pub fn num(v: f64) -> String {
    let mut s = String::new();
    push_num(&mut s, v);
    s
}

fn push_num(out: &mut String, v: f64) {
    if !v.is_finite() {
        out.push('0');
        return;
    }
    let start = out.len();
    let _ = write!(out, "{v:.2}");
    while out.ends_with('0') {
        out.pop();
    }
    if out.ends_with('.') {
        out.pop();
    }
    if &out[start..] == "-0" {
        out.truncate(start);
        out.push('0');
    }
}

/// `s` with the five XML special characters escaped.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// Evenly spaced "nice" ticks (steps of 1, 2 or 5 × 10^k) covering `[lo, hi]`, about
/// `target` of them, and the step.
pub fn ticks(lo: f64, hi: f64, target: usize) -> (Vec<f64>, f64) {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return (vec![lo], 1.0);
    }
    let raw = (hi - lo) / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|&s| s >= raw)
        .unwrap_or(10.0 * mag);
    let mut out = Vec::new();
    let mut k = (lo / step).ceil();
    while k * step <= hi + step * 1e-9 {
        // Multiplying (not accumulating) keeps 0.30000000000000004 out of the labels.
        let t = k * step;
        out.push(if t.abs() < step * 1e-9 { 0.0 } else { t });
        k += 1.0;
    }
    (out, step)
}

/// A tick label: fixed decimals for magnitudes in [1e-3, 1e6), otherwise scientific, with as
/// many digits as the step needs for neighbouring ticks to differ.
pub fn tick_label(v: f64, step: f64, largest: f64) -> String {
    let step_exp = step.abs().log10().floor() as i32;
    if largest.abs() < 1e6 && largest.abs() >= 1e-3 || v == 0.0 && largest == 0.0 {
        let decimals = (-step_exp).max(0) as usize;
        format!("{v:.decimals$}")
    } else {
        let exp = largest.abs().log10().floor() as i32;
        let digits = (exp - step_exp).clamp(0, 12) as usize;
        format!("{v:.digits$e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_short() {
        assert_eq!(num(12.5), "12.5");
        assert_eq!(num(3.0), "3");
        assert_eq!(num(0.069), "0.07");
        assert_eq!(num(-0.001), "0");
        assert_eq!(num(-2.25), "-2.25");
        assert_eq!(num(f64::NAN), "0");
    }

    #[test]
    fn path_data_separates_numbers() {
        let mut p = PathData::new();
        p.polygon([(1.0, 2.0), (3.5, -4.0), (-5.0, 6.0)]);
        assert_eq!(p.d, "M1 2L3.5-4L-5 6Z");
    }

    #[test]
    fn ticks_are_nice_and_cover_the_range() {
        let (t, step) = ticks(0.0, 200.0, 5);
        assert_eq!(step, 50.0);
        assert_eq!(t, vec![0.0, 50.0, 100.0, 150.0, 200.0]);
        let (t, step) = ticks(0.010_321, 0.010_365, 5);
        assert!((step - 1e-5).abs() < 1e-18);
        assert!(t.len() >= 4 && t[0] >= 0.010_321 && *t.last().unwrap() <= 0.010_365);
        assert_eq!(tick_label(t[0], step, 0.010_365), "0.01033");
        assert_eq!(tick_label(2.5e-4, 1e-5, 2.6e-4), "2.5e-4");
    }

    #[test]
    fn text_is_escaped() {
        assert_eq!(escape("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
    }
}
