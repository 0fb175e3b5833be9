//! A small hand-written SVG plot of error against precompute time (log–log), one point per
//! quality level and atmosphere family: the figure of docs/accuracy.md.

use super::BenchRow;

const W: f64 = 640.0;
const H: f64 = 420.0;
const LEFT: f64 = 70.0;
const RIGHT: f64 = 160.0;
const TOP: f64 = 30.0;
const BOTTOM: f64 = 50.0;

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
    let x = |t: f64| LEFT + (t.log10() - t0) / (t1 - t0) * (W - LEFT - RIGHT);
    let y = |e: f64| H - BOTTOM - (e.log10() - e0) / (e1 - e0) * (H - TOP - BOTTOM);
    let colours = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e"];
    let mut families: Vec<String> = points
        .iter()
        .map(|p| format!("{} ({})", p.0, p.1))
        .collect();
    families.sort();
    families.dedup();
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{W}\" height=\"{H}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    );
    // Axes and decades.
    for d in (t0 as i32)..=(t1 as i32) {
        let xv = x(10f64.powi(d));
        s += &format!(
            "<line x1=\"{xv:.1}\" y1=\"{TOP}\" x2=\"{xv:.1}\" y2=\"{:.1}\" stroke=\"#ddd\"/>\n<text x=\"{xv:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>\n",
            H - BOTTOM,
            H - BOTTOM + 16.0,
            fmt_decade(d)
        );
    }
    for d in (e0 as i32)..=(e1 as i32) {
        let yv = y(10f64.powi(d));
        s += &format!(
            "<line x1=\"{LEFT}\" y1=\"{yv:.1}\" x2=\"{:.1}\" y2=\"{yv:.1}\" stroke=\"#ddd\"/>\n<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>\n",
            W - RIGHT,
            LEFT - 6.0,
            yv + 4.0,
            fmt_decade(d)
        );
    }
    s += &format!(
        "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">cold precompute, ms (2 cores)</text>\n",
        (LEFT + W - RIGHT) / 2.0,
        H - 12.0
    );
    s += &format!(
        "<text x=\"16\" y=\"{:.1}\" transform=\"rotate(-90 16 {:.1})\" text-anchor=\"middle\">sky luminance RMS error, % (median scene)</text>\n",
        (TOP + H - BOTTOM) / 2.0,
        (TOP + H - BOTTOM) / 2.0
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
        let ly = TOP + 16.0 * i as f64;
        s += &format!(
            "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"10\" height=\"10\" fill=\"{c}\"/><text x=\"{:.1}\" y=\"{:.1}\">{fam}</text>\n",
            W - RIGHT + 12.0,
            ly,
            W - RIGHT + 26.0,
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
