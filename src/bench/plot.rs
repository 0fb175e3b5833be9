//! A small hand-written SVG plot of error against precompute time (log–log), one point per
//! quality level and atmosphere family: the figure of docs/accuracy.md.

use super::BenchRow;

/// The frame of a figure: its size and the margins around its plot area, px. Both figures
/// of the report (this one and [`super::twilight::svg`]) draw their page, grid lines and axis
/// titles through it.
#[derive(Clone, Copy)]
pub struct Frame {
    pub w: f64,
    pub h: f64,
    pub left: f64,
    pub right: f64,
    pub top: f64,
    pub bottom: f64,
}

impl Frame {
    /// The plot area's horizontal pixel at `u` ∈ [0, 1] of its width.
    pub fn x(&self, u: f64) -> f64 {
        self.left + u * (self.w - self.left - self.right)
    }

    /// The plot area's vertical pixel at `v` ∈ [0, 1] of its height, 0 at the bottom.
    pub fn y(&self, v: f64) -> f64 {
        self.h - self.bottom - v * (self.h - self.top - self.bottom)
    }

    /// The SVG's opening tag and its white page.
    pub fn page(&self) -> String {
        format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" \
             font-family=\"sans-serif\" font-size=\"12\">\n\
             <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n",
            self.w, self.h
        )
    }

    /// A vertical grid line at pixel `xv`, labelled below the plot area.
    pub fn x_grid(&self, xv: f64, label: &str) -> String {
        format!(
            "<line x1=\"{xv:.1}\" y1=\"{}\" x2=\"{xv:.1}\" y2=\"{:.1}\" stroke=\"#ddd\"/>\n\
             <text x=\"{xv:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{label}</text>\n",
            self.top,
            self.h - self.bottom,
            self.h - self.bottom + 16.0
        )
    }

    /// A horizontal grid line at pixel `yv`, labelled left of the plot area.
    pub fn y_grid(&self, yv: f64, label: &str) -> String {
        format!(
            "<line x1=\"{}\" y1=\"{yv:.1}\" x2=\"{:.1}\" y2=\"{yv:.1}\" stroke=\"#ddd\"/>\n\
             <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{label}</text>\n",
            self.left,
            self.w - self.right,
            self.left - 6.0,
            yv + 4.0
        )
    }

    /// The axes' titles: below the plot area, and turned up along its left.
    pub fn titles(&self, x_title: &str, y_title: &str) -> String {
        let mid_y = (self.top + self.h - self.bottom) / 2.0;
        format!(
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{x_title}</text>\n\
             <text x=\"16\" y=\"{mid_y:.1}\" transform=\"rotate(-90 16 {mid_y:.1})\" \
             text-anchor=\"middle\">{y_title}</text>\n",
            (self.left + self.w - self.right) / 2.0,
            self.h - 12.0
        )
    }

    /// The top of the legend's line `i`, right of the plot area.
    pub fn legend_y(&self, i: usize) -> f64 {
        self.top + 16.0 * i as f64
    }
}

const FRAME: Frame = Frame {
    w: 640.0,
    h: 420.0,
    left: 70.0,
    right: 160.0,
    top: 30.0,
    bottom: 50.0,
};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { 0.0 } else { v[v.len() / 2] }
}

/// SVG text: x = precompute time (ms), y = median sky RMS relative luminance error (%).
pub fn error_vs_time_svg(rows: &[BenchRow]) -> String {
    // (label, colour) per family; marker size per quality.
    let mut points: Vec<(String, String, String, f64, f64)> = Vec::new();
    let mut keys: Vec<(String, String, String)> = rows
        .iter()
        .map(|r| (r.family.clone(), r.domain.clone(), r.quality.clone()))
        .collect();
    keys.sort();
    keys.dedup();
    for (family, domain, quality) in keys {
        let g: Vec<&BenchRow> = rows
            .iter()
            .filter(|r| r.family == family && r.domain == domain && r.quality == quality)
            .collect();
        let t = median(g.iter().map(|r| r.precompute_ms).collect());
        let e = median(g.iter().map(|r| 100.0 * r.sky_rms_rel_err).collect());
        if t > 0.0 && e > 0.0 {
            points.push((family, domain, quality, t, e));
        }
    }
    let (mut tmin, mut tmax, mut emin, mut emax) = (1e9f64, 1e-9f64, 1e9f64, 1e-9f64);
    for p in &points {
        tmin = tmin.min(p.3);
        tmax = tmax.max(p.3);
        emin = emin.min(p.4);
        emax = emax.max(p.4);
    }
    let (t0, t1) = (
        (tmin.log10()).floor(),
        (tmax.log10()).ceil().max(tmin.log10().floor() + 1.0),
    );
    let (e0, e1) = (
        (emin.log10()).floor(),
        (emax.log10()).ceil().max(emin.log10().floor() + 1.0),
    );
    let f = FRAME;
    let x = |t: f64| f.x((t.log10() - t0) / (t1 - t0));
    let y = |e: f64| f.y((e.log10() - e0) / (e1 - e0));
    let colours = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e"];
    let mut families: Vec<String> = points
        .iter()
        .map(|p| format!("{} ({})", p.0, p.1))
        .collect();
    families.sort();
    families.dedup();
    let mut s = f.page();
    // Axes and decades.
    for d in (t0 as i32)..=(t1 as i32) {
        s += &f.x_grid(x(10f64.powi(d)), &fmt_decade(d));
    }
    for d in (e0 as i32)..=(e1 as i32) {
        s += &f.y_grid(y(10f64.powi(d)), &fmt_decade(d));
    }
    s += &f.titles(
        "cold precompute, ms (2 cores)",
        "sky luminance RMS error, % (median scene)",
    );
    for (i, fam) in families.iter().enumerate() {
        let c = colours[i % colours.len()];
        let mut pts: Vec<&(String, String, String, f64, f64)> = points
            .iter()
            .filter(|p| &format!("{} ({})", p.0, p.1) == fam)
            .collect();
        pts.sort_by(|a, b| a.3.total_cmp(&b.3));
        let path: Vec<String> = pts
            .iter()
            .map(|p| format!("{:.1},{:.1}", x(p.3), y(p.4)))
            .collect();
        s += &format!(
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{c}\"/>\n",
            path.join(" ")
        );
        for p in pts {
            s += &format!(
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"4\" fill=\"{c}\"><title>{} {} {}: {:.0} ms, {:.2} %</title></circle>\n<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"10\">{}</text>\n",
                x(p.3),
                y(p.4),
                p.0,
                p.1,
                p.2,
                p.3,
                p.4,
                x(p.3) + 6.0,
                y(p.4) - 6.0,
                p.2
            );
        }
        let ly = f.legend_y(i);
        s += &format!(
            "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"10\" height=\"10\" fill=\"{c}\"/><text x=\"{:.1}\" y=\"{:.1}\">{fam}</text>\n",
            f.w - f.right + 12.0,
            ly,
            f.w - f.right + 26.0,
            ly + 9.0
        );
    }
    s += "</svg>\n";
    s
}

fn fmt_decade(d: i32) -> String {
    let v = 10f64.powi(d);
    if v >= 1.0 {
        format!("{v:.0}")
    } else {
        format!("{v}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(family: &str, domain: &str, quality: &str, ms: f64, err: f64) -> BenchRow {
        BenchRow {
            quality: quality.into(),
            scene: "s".into(),
            family: family.into(),
            domain: domain.into(),
            precompute_ms: ms,
            query_us_per_view: 0.0,
            bake_ms: 0.0,
            lut_bytes: 0,
            orders: 3,
            converged: true,
            rms_rel_err: err,
            max_rel_err: err,
            sky_rms_rel_err: err,
            sky_max_rel_err: err,
            ground_rms_rel_err: err,
            ground_max_rel_err: err,
            reference_noise_rel: 0.0,
            views_scored: 3,
            colour_max_dxy: 0.0,
            colour_max_dy: 0.0,
        }
    }

    /// The frame maps the unit square onto its plot area, and each point of the figure sits
    /// at its time and error on the log axes, between the decades around them.
    #[test]
    fn each_point_sits_at_its_time_and_error() {
        assert_eq!((FRAME.x(0.0), FRAME.x(1.0)), (70.0, 480.0));
        assert_eq!((FRAME.y(0.0), FRAME.y(1.0)), (370.0, 30.0));
        let rows = vec![
            row("earth", "full", "draft", 100.0, 0.01),
            row("earth", "full", "balanced", 1000.0, 0.001),
        ];
        let svg = error_vs_time_svg(&rows);
        // Time decades 100–1000 ms, error decades 0.1–1 %: the two points at opposite corners.
        assert!(
            svg.contains("<circle cx=\"70.0\" cy=\"30.0\" r=\"4\" fill=\"#1f77b4\"><title>earth full draft: 100 ms, 1.00 %"),
            "{svg}"
        );
        assert!(svg.contains("cx=\"480.0\" cy=\"370.0\""), "{svg}");
        assert!(!svg.contains("NaN"), "{svg}");
    }
}
