//! Minimal SVG charts for the report: framed axes with ticks and labels, polylines,
//! bands, bars, rectangles. Output is XML-clean (escaped text, closed tags) so the
//! whole report parses as XHTML.

use std::fmt::Write;

/// Chart width, px.
pub const WIDTH: f64 = 640.0;
/// Chart height, px.
pub const HEIGHT: f64 = 400.0;
const LEFT: f64 = 70.0;
const RIGHT: f64 = 20.0;
const TOP: f64 = 34.0;
const BOTTOM: f64 = 52.0;

/// The envelope tables' columns the band charts read (time-history envelopes and
/// margins_envelopes share them), in the order the charts index them.
pub const BAND_COLUMNS: [&str; 5] = ["mean", "min", "max", "p0_135", "p99_865"];

/// The smallest N whose extreme samples resolve the 0.135 % and 99.865 % percentiles
/// (at least one sample expected beyond each: N ≥ 1/0.00135); below it the order
/// statistics are only the minimum and maximum and are shown as such.
pub const N_RESOLVES_3SIGMA: u64 = 741;

/// The percentile bands of an envelope over `n` samples: the min–max band always,
/// the 0.135–99.865 % band when N resolves it; each with its legend text.
pub fn percentile_bands(n: u64) -> (String, Option<String>) {
    if n >= N_RESOLVES_3SIGMA {
        ("min – max".into(), Some("0.135 – 99.865 %".into()))
    } else {
        (
            format!("min – max (N = {n}; 0.135–99.865 % needs N ≥ {N_RESOLVES_3SIGMA})"),
            None,
        )
    }
}

/// How far (px) a drawn curve may depart from the full polyline: below what a screen
/// or a print at the chart's size shows.
pub const THIN_PX: f64 = 0.5;

/// Ramer–Douglas–Peucker: the fewest of `pts` (first and last kept) whose polyline
/// stays within `tol` of every dropped point.
pub fn simplify(pts: &[(f64, f64)], tol: f64) -> Vec<(f64, f64)> {
    if pts.len() <= 2 {
        return pts.to_vec();
    }
    let mut keep = vec![false; pts.len()];
    keep[0] = true;
    keep[pts.len() - 1] = true;
    let mut stack = vec![(0usize, pts.len() - 1)];
    while let Some((a, b)) = stack.pop() {
        if b <= a + 1 {
            continue;
        }
        let (p, q) = (pts[a], pts[b]);
        let (dx, dy) = (q.0 - p.0, q.1 - p.1);
        let len = dx.hypot(dy);
        let (mut far, mut at) = (0.0, a);
        for (i, r) in pts.iter().enumerate().take(b).skip(a + 1) {
            // Distance to the segment (to p itself when p and q coincide).
            let dist = if len == 0.0 {
                (r.0 - p.0).hypot(r.1 - p.1)
            } else {
                let t = (((r.0 - p.0) * dx + (r.1 - p.1) * dy) / (len * len)).clamp(0.0, 1.0);
                (r.0 - p.0 - t * dx).hypot(r.1 - p.1 - t * dy)
            };
            if dist > far {
                (far, at) = (dist, i);
            }
        }
        if far > tol {
            keep[at] = true;
            stack.push((a, at));
            stack.push((at, b));
        }
    }
    pts.iter()
        .zip(keep)
        .filter_map(|(p, k)| k.then_some(*p))
        .collect()
}

/// Appends one polyline to a path's `d`: the first point absolute (`M`), then relative
/// steps (`l`), every coordinate on a 0.1 px lattice with the steps taken between
/// lattice points, so the decoded points are the rounded absolute ones exactly (no
/// drift) at about half the characters of absolute `L` commands; a step of zero is left
/// out.
pub fn push_path(d: &mut String, pts: &[(f64, f64)]) {
    fn tenths(t: i64, out: &mut String) {
        let (sign, a) = if t < 0 { ("-", -t) } else { ("", t) };
        let _ = match (a / 10, a % 10) {
            (w, 0) => write!(out, "{sign}{w}"),
            (0, f) => write!(out, "{sign}.{f}"),
            (w, f) => write!(out, "{sign}{w}.{f}"),
        };
    }
    let q = |v: f64| (v * 10.0).round() as i64;
    let mut prev: Option<(i64, i64)> = None;
    for &(x, y) in pts {
        let (xi, yi) = (q(x), q(y));
        match prev {
            None => {
                d.push('M');
                tenths(xi, d);
                d.push(',');
                tenths(yi, d);
                d.push('l');
            }
            Some((px, py)) => {
                if (xi, yi) == (px, py) {
                    continue;
                }
                if !d.ends_with('l') {
                    d.push(' ');
                }
                tenths(xi - px, d);
                d.push(',');
                tenths(yi - py, d);
            }
        }
        prev = Some((xi, yi));
    }
    // A lone point: no empty `l`.
    if d.ends_with('l') {
        d.pop();
    }
}

/// Escape text for XML.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// About `n` round tick values covering [lo, hi].
pub fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !(hi > lo) || !lo.is_finite() || !hi.is_finite() {
        return vec![lo];
    }
    let raw = (hi - lo) / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() * step;
    let mut out = Vec::new();
    let mut k = 0.0;
    while first + k * step <= hi + 1e-9 * step {
        out.push(first + k * step);
        k += 1.0;
    }
    out
}

fn fmt_tick(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (1e-3..1e5).contains(&a) {
        let s = format!("{v:.4}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{v:.1e}")
    }
}

/// A chart: data ranges mapped to the plot area, drawn into `body`.
pub struct Chart {
    /// Data range on x.
    pub x: (f64, f64),
    /// Data range on y.
    pub y: (f64, f64),
    /// SVG elements drawn so far.
    pub body: String,
    title: String,
    xlabel: String,
    ylabel: String,
    y_ticks: bool,
    legend: Vec<(String, String)>,
    css: String,
    /// Marker labels placed so far: (x from, x to, baseline y), px.
    marker_labels: Vec<(f64, f64, f64)>,
}

impl Chart {
    /// Ranges are widened when empty or degenerate so that every chart has a frame.
    pub fn new(title: &str, xlabel: &str, ylabel: &str, x: (f64, f64), y: (f64, f64)) -> Chart {
        let widen = |(a, b): (f64, f64)| {
            if !(a.is_finite() && b.is_finite()) {
                (0.0, 1.0)
            } else if b > a {
                (a, b)
            } else {
                let d = if a == 0.0 { 1.0 } else { 0.05 * a.abs() };
                (a - d, b + d)
            }
        };
        Chart {
            x: widen(x),
            y: widen(y),
            body: String::new(),
            title: title.into(),
            xlabel: xlabel.into(),
            ylabel: ylabel.into(),
            y_ticks: true,
            legend: Vec::new(),
            css: String::new(),
            marker_labels: Vec::new(),
        }
    }

    /// For category axes (bar charts): no numeric y ticks.
    pub fn hide_y_ticks(&mut self) {
        self.y_ticks = false;
    }

    /// Pixel x of data x.
    pub fn px(&self, x: f64) -> f64 {
        LEFT + (x - self.x.0) / (self.x.1 - self.x.0) * (WIDTH - LEFT - RIGHT)
    }

    /// Pixel y of data y.
    pub fn py(&self, y: f64) -> f64 {
        HEIGHT - BOTTOM - (y - self.y.0) / (self.y.1 - self.y.0) * (HEIGHT - TOP - BOTTOM)
    }

    /// Style rules kept in the chart's own `<style>` (for what hundreds of paths share:
    /// each then carries only its class).
    pub fn css(&mut self, rules: &str) {
        self.css.push_str(rules);
    }

    /// A curve in data coordinates, as one `<path>` (no style attribute when `style`
    /// is empty: the chart's [`Chart::css`] styles it by class). Points outside the plot area are
    /// dropped unless a neighbour is inside (the clip path trims those segments), and
    /// each run is simplified to within [`THIN_PX`] pixels ([`simplify`]): neither is
    /// visible, and a chart of hundreds of 2,000-point responses stays small.
    pub fn line(&mut self, xs: &[f64], ys: &[f64], class: &str, style: &str) {
        let n = xs.len().min(ys.len());
        let (l, r, t, b) = (LEFT, WIDTH - RIGHT, TOP, HEIGHT - BOTTOM);
        let pts: Vec<Option<(f64, f64)>> = (0..n)
            .map(|i| {
                (xs[i].is_finite() && ys[i].is_finite()).then(|| (self.px(xs[i]), self.py(ys[i])))
            })
            .collect();
        let inside = |i: usize| pts[i].is_some_and(|(a, c)| a >= l && a <= r && c >= t && c <= b);
        // Runs of drawable points (finite, inside or next to the plot area), each
        // simplified to within THIN_PX of the full polyline.
        let mut d = String::new();
        let mut run: Vec<(f64, f64)> = Vec::new();
        let flush = |run: &mut Vec<(f64, f64)>, d: &mut String| {
            if !run.is_empty() {
                push_path(d, &simplify(run, THIN_PX));
            }
            run.clear();
        };
        for i in 0..n {
            let near = inside(i) || (i > 0 && inside(i - 1)) || (i + 1 < n && inside(i + 1));
            match pts[i].filter(|_| near) {
                Some(p) => run.push(p),
                None => flush(&mut run, &mut d),
            }
        }
        flush(&mut run, &mut d);
        if style.is_empty() {
            let _ = writeln!(self.body, r#"<path class="{class}" d="{d}" fill="none"/>"#);
        } else {
            let _ = writeln!(
                self.body,
                r#"<path class="{class}" d="{d}" fill="none" style="{style}"/>"#
            );
        }
    }

    /// A filled band between lo(x) and hi(x).
    pub fn band(&mut self, xs: &[f64], lo: &[f64], hi: &[f64], class: &str, fill: &str) {
        let mut pts = String::new();
        for i in 0..xs.len() {
            if lo[i].is_finite() && hi[i].is_finite() {
                let _ = write!(pts, "{:.1},{:.1} ", self.px(xs[i]), self.py(hi[i]));
            }
        }
        for i in (0..xs.len()).rev() {
            if lo[i].is_finite() && hi[i].is_finite() {
                let _ = write!(pts, "{:.1},{:.1} ", self.px(xs[i]), self.py(lo[i]));
            }
        }
        let _ = writeln!(
            self.body,
            r#"<polygon class="{class}" points="{}" style="fill:{fill};stroke:none"/>"#,
            pts.trim_end()
        );
    }

    /// A rectangle in data coordinates (clipped to the plot area); false when none of
    /// it is inside, and nothing is drawn.
    pub fn rect(&mut self, x: (f64, f64), y: (f64, f64), class: &str, style: &str) -> bool {
        let cx = |v: f64| v.clamp(self.x.0, self.x.1);
        let cy = |v: f64| v.clamp(self.y.0, self.y.1);
        let (x0, x1) = (self.px(cx(x.0)), self.px(cx(x.1)));
        let (y0, y1) = (self.py(cy(y.1)), self.py(cy(y.0)));
        if !(x1 - x0 >= 0.0 && y1 - y0 >= 0.0) {
            return false;
        }
        // At least a visible sliver (a zero PM or GM limit still shows its edge).
        let (x0, x1) = if x1 - x0 < 1.5 {
            (0.5 * (x0 + x1) - 0.75, 0.5 * (x0 + x1) + 0.75)
        } else {
            (x0, x1)
        };
        let (y0, y1) = if y1 - y0 < 1.5 {
            (0.5 * (y0 + y1) - 0.75, 0.5 * (y0 + y1) + 0.75)
        } else {
            (y0, y1)
        };
        let _ = writeln!(
            self.body,
            r#"<rect class="{class}" x="{x0:.1}" y="{y0:.1}" width="{:.1}" height="{:.1}" style="{style}"/>"#,
            x1 - x0,
            y1 - y0
        );
        true
    }

    /// A point marked by a ring with a label beside it (placed left of the ring in
    /// the right half of the plot, so it stays inside the frame).
    pub fn marker(&mut self, x: f64, y: f64, class: &str, colour: &str, label: &str) {
        if !(x.is_finite() && y.is_finite()) {
            return;
        }
        let (a, b) = (self.px(x), self.py(y));
        let right_half = a > 0.5 * (LEFT + WIDTH - RIGHT);
        let (tx, anchor) = if right_half {
            (a - 8.0, "end")
        } else {
            (a + 8.0, "start")
        };
        let ty = if b - 8.0 < TOP + 10.0 {
            b + 16.0
        } else {
            b - 8.0
        };
        let _ = writeln!(
            self.body,
            r#"<circle class="{class}" cx="{a:.1}" cy="{b:.1}" r="5" style="fill:none;stroke:{colour};stroke-width:2"/><text class="{class}-label" x="{tx:.1}" y="{ty:.1}" font-size="11" text-anchor="{anchor}">{}</text>"#,
            esc(label)
        );
    }

    /// A vertical marker line at x with a label at the top.
    pub fn vline(&mut self, x: f64, class: &str, style: &str, label: &str) {
        if x < self.x.0 || x > self.x.1 {
            return;
        }
        let a = self.px(x);
        let _ = writeln!(
            self.body,
            r#"<line class="{class}" x1="{a:.1}" x2="{a:.1}" y1="{:.1}" y2="{:.1}" style="{style}"/>"#,
            self.py(self.y.1),
            self.py(self.y.0)
        );
        // Below any earlier marker label it would overlap (a limit and a tolerance
        // bound close together); widths estimated generously for 11 px sans-serif.
        let (x0, x1) = (a + 3.0, a + 3.0 + 7.0 * label.chars().count() as f64);
        let mut y = self.py(self.y.1) + 12.0;
        while self
            .marker_labels
            .iter()
            .any(|&(u0, u1, v)| (v - y).abs() < 13.0 && x0 < u1 && u0 < x1)
        {
            y += 14.0;
        }
        if !label.is_empty() {
            self.marker_labels.push((x0, x1, y));
        }
        let _ = writeln!(
            self.body,
            r#"<text class="marker-label" x="{x0:.1}" y="{y:.1}" font-size="11">{}</text>"#,
            esc(label)
        );
    }

    /// Legend entries (colour, text), drawn by [`Chart::finish`] below the plot area
    /// (never over the data).
    pub fn legend(&mut self, items: &[(&str, String)]) {
        self.legend = items
            .iter()
            .map(|(c, t)| (c.to_string(), t.clone()))
            .collect();
    }

    /// The legend strip under the x-axis label: two columns when every entry fits half
    /// the width, else one; returns its height.
    fn draw_legend(&self, s: &mut String) -> f64 {
        if self.legend.is_empty() {
            return 0.0;
        }
        const ROW: f64 = 16.0;
        // About 6 px per character at 11 px.
        let widest = self.legend.iter().map(|(_, t)| t.chars().count()).max();
        let cols = if widest.unwrap_or(0) as f64 * 6.0 + 30.0 <= 0.5 * (WIDTH - LEFT - RIGHT) {
            2
        } else {
            1
        };
        let rows = self.legend.len().div_ceil(cols);
        let h = ROW * rows as f64 + 8.0;
        let (x0, y0) = (LEFT, HEIGHT);
        let _ = writeln!(
            s,
            r#"<rect class="legend-box" x="{x0:.1}" y="{y0:.1}" width="{:.1}" height="{h:.1}" style="fill:#fff;stroke:#bbb"/>"#,
            WIDTH - LEFT - RIGHT
        );
        let col_w = (WIDTH - LEFT - RIGHT) / cols as f64;
        // Entries longer than a column holds are cut (the caption has the whole text).
        let room = ((col_w - 30.0) / 6.0) as usize;
        for (k, (color, text)) in self.legend.iter().enumerate() {
            let text = if text.chars().count() > room {
                let cut: String = text.chars().take(room.saturating_sub(1)).collect();
                format!("{cut}…")
            } else {
                text.clone()
            };
            let x = x0 + 6.0 + col_w * (k % cols) as f64;
            let y = y0 + 14.0 + ROW * (k / cols) as f64;
            let _ = writeln!(
                s,
                r#"<rect class="legend" x="{x:.1}" y="{:.1}" width="14" height="4" style="fill:{color}"/><text x="{:.1}" y="{:.1}" font-size="11">{}</text>"#,
                y - 4.0,
                x + 20.0,
                y + 1.0,
                esc(&text)
            );
        }
        h + 4.0
    }

    /// The complete `<svg>` element: frame, ticks, grid, labels, then the body.
    pub fn finish(&self, id: &str) -> String {
        let mut s = String::new();
        let mut legend = String::new();
        let h = HEIGHT + self.draw_legend(&mut legend);
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" id="{}" class="chart" width="{WIDTH}" height="{h}" viewBox="0 0 {WIDTH} {h}" font-family="sans-serif">"#,
            esc(id)
        );
        if !self.css.is_empty() {
            let _ = writeln!(s, "<style>{}</style>", self.css);
        }
        let _ = writeln!(
            s,
            r#"<g class="axes" style="stroke:rgb(68,68,68);stroke-width:1">"#
        );
        let (l, r, t, b) = (LEFT, WIDTH - RIGHT, TOP, HEIGHT - BOTTOM);
        let _ = writeln!(
            s,
            r#"<rect x="{l}" y="{t}" width="{}" height="{}" style="fill:none"/>"#,
            r - l,
            b - t
        );
        let mut labels = String::new();
        for v in nice_ticks(self.x.0, self.x.1, 8) {
            let a = self.px(v);
            let _ = writeln!(
                s,
                r##"<line x1="{a:.1}" x2="{a:.1}" y1="{t}" y2="{b}" style="stroke:#ddd"/>"##
            );
            let _ = writeln!(
                labels,
                r#"<text class="tick" x="{a:.1}" y="{:.1}" font-size="11" text-anchor="middle">{}</text>"#,
                b + 15.0,
                fmt_tick(v)
            );
        }
        let yt = if self.y_ticks {
            nice_ticks(self.y.0, self.y.1, 6)
        } else {
            Vec::new()
        };
        for v in yt {
            let a = self.py(v);
            let _ = writeln!(
                s,
                r##"<line x1="{l}" x2="{r}" y1="{a:.1}" y2="{a:.1}" style="stroke:#ddd"/>"##
            );
            let _ = writeln!(
                labels,
                r#"<text class="tick" x="{:.1}" y="{:.1}" font-size="11" text-anchor="end">{}</text>"#,
                l - 5.0,
                a + 4.0,
                fmt_tick(v)
            );
        }
        s.push_str("</g>\n");
        s.push_str(&labels);
        let _ = writeln!(
            s,
            r#"<text class="title" x="{:.1}" y="20" font-size="14" text-anchor="middle">{}</text>"#,
            0.5 * (l + r),
            esc(&self.title)
        );
        let _ = writeln!(
            s,
            r#"<text class="xlabel" x="{:.1}" y="{:.1}" font-size="12" text-anchor="middle">{}</text>"#,
            0.5 * (l + r),
            HEIGHT - 12.0,
            esc(&self.xlabel)
        );
        let _ = writeln!(
            s,
            r#"<text class="ylabel" x="16" y="{:.1}" font-size="12" text-anchor="middle" transform="rotate(-90 16 {:.1})">{}</text>"#,
            0.5 * (t + b),
            0.5 * (t + b),
            esc(&self.ylabel)
        );
        // Clip the data to the plot area.
        let _ = writeln!(
            s,
            r#"<clipPath id="clip-{0}"><rect x="{l}" y="{t}" width="{1}" height="{2}"/></clipPath><g clip-path="url(#clip-{0})">"#,
            esc(id),
            r - l,
            b - t
        );
        s.push_str(&self.body);
        s.push_str("</g>\n");
        s.push_str(&legend);
        s.push_str("</svg>\n");
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// N·0.00135 ≥ 1 from N = 741 (740·0.00135 = 0.999): below it no sample is
    /// expected beyond the 0.135 % percentile and only min–max is drawn.
    /// Every dropped point of a random walk lies within the tolerance of the kept
    /// polyline (distance computed here by brute force over all kept segments), and a
    /// straight line keeps only its ends.
    #[test]
    fn thinned_curves_stay_within_the_tolerance_of_every_dropped_point() {
        let mut y = 0.0f64;
        let mut state = 12345u64;
        let pts: Vec<(f64, f64)> = (0..2000)
            .map(|i| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                y += ((state >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.8;
                (i as f64 * 0.3, y)
            })
            .collect();
        let kept = simplify(&pts, THIN_PX);
        assert!(kept.len() < pts.len() && kept.len() > 2);
        let seg = |p: (f64, f64), a: (f64, f64), b: (f64, f64)| {
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let t = (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
            (p.0 - a.0 - t * dx).hypot(p.1 - a.1 - t * dy)
        };
        for p in &pts {
            let d = kept
                .windows(2)
                .map(|w| seg(*p, w[0], w[1]))
                .fold(f64::INFINITY, f64::min);
            assert!(d <= THIN_PX + 1e-12, "{p:?} is {d} px off");
        }
        let line: Vec<(f64, f64)> = (0..100).map(|i| (i as f64, 2.0 * i as f64)).collect();
        assert_eq!(simplify(&line, THIN_PX), vec![(0.0, 0.0), (99.0, 198.0)]);
    }

    /// The relative path decodes (by the SVG grammar, parsed here by hand) to the
    /// absolute points rounded to 0.1 px, exactly: no drift over 2,000 steps; on a
    /// curve's few-pixel steps it takes under 75 % of the absolute form's characters.
    #[test]
    fn relative_paths_decode_to_the_rounded_absolute_points() {
        let mut state = 99u64;
        let mut r = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        // A curve's steps: a random walk of a few pixels per point.
        let (mut x, mut y) = (60.0, 300.0);
        let pts: Vec<(f64, f64)> = (0..2000)
            .map(|_| {
                x += 8.0 * (r() - 0.5);
                y += 8.0 * (r() - 0.5);
                (x, y)
            })
            .collect();
        let mut d = String::new();
        push_path(&mut d, &pts);
        let body = d.strip_prefix('M').unwrap();
        let (first, rest) = body.split_once('l').unwrap();
        let pair = |s: &str| -> (f64, f64) {
            let (a, b) = s.split_once(',').unwrap();
            (a.parse().unwrap(), b.parse().unwrap())
        };
        let (mut x, mut y) = pair(first);
        let mut got = vec![(x, y)];
        for step in rest.split(' ') {
            let (dx, dy) = pair(step);
            x += dx;
            y += dy;
            got.push((x, y));
        }
        let want: Vec<(f64, f64)> = pts
            .iter()
            .map(|p| ((p.0 * 10.0).round() / 10.0, (p.1 * 10.0).round() / 10.0))
            .collect();
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(&want) {
            assert!(
                (g.0 - w.0).abs() < 1e-6 && (g.1 - w.1).abs() < 1e-6,
                "{g:?} vs {w:?}"
            );
        }
        let absolute: usize = want
            .iter()
            .map(|p| format!("L{:.1},{:.1}", p.0, p.1).len())
            .sum();
        assert!(d.len() * 4 < absolute * 3, "{} vs {absolute}", d.len());
        let mut one = String::new();
        push_path(&mut one, &[(1.25, 2.0)]);
        assert_eq!(one, "M1.3,2");
    }

    /// Two marker lines a few pixels apart (a limit and a tolerance bound): the second
    /// label goes below the first instead of over it; a third far away stays on top.
    #[test]
    fn close_marker_labels_are_stacked_not_overlapped() {
        let mut c = Chart::new("t", "x", "y", (0.0, 100.0), (0.0, 1.0));
        c.vline(50.0, "limit", "", "limit");
        c.vline(51.0, "bound", "", "tolerance bound");
        c.vline(95.0, "far", "", "far");
        let ys: Vec<f64> = c
            .body
            .lines()
            .filter(|l| l.contains("marker-label"))
            .map(|l| {
                l.split("y=\"")
                    .nth(1)
                    .unwrap()
                    .split('"')
                    .next()
                    .unwrap()
                    .parse()
                    .unwrap()
            })
            .collect();
        assert_eq!(ys.len(), 3);
        assert!(ys[1] >= ys[0] + 13.0, "{ys:?}");
        assert_eq!(ys[2], ys[0]);
    }

    #[test]
    fn the_three_sigma_band_needs_one_expected_sample_in_each_tail() {
        let tail = crate::stats::PERCENTILES[0] / 100.0;
        assert_eq!((1.0 / tail).ceil() as u64, N_RESOLVES_3SIGMA);
        assert!(percentile_bands(740).1.is_none());
        assert!(percentile_bands(741).1.is_some());
        assert!(percentile_bands(12).0.contains("N = 12"));
    }
}
