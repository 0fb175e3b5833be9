//! The command line as a user runs it: `skyserve render` and `skyserve radiance`.

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_skyserve"))
}

fn out_dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("skyserve-cli-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn render(file: &str, extra: &[&str]) -> PathBuf {
    let path = out_dir().join(file);
    let status = bin()
        .args([
            "render",
            "--quality",
            "draft",
            "--width",
            "128",
            "--sun-zenith-deg",
            "60",
        ])
        .args(extra)
        .arg("-o")
        .arg(&path)
        .status()
        .expect("run skyserve");
    assert!(status.success(), "render {file} failed");
    path
}

fn check_pixels(w: u32, h: u32, px: impl Iterator<Item = f32>) {
    assert_eq!((w, h), (128, 64));
    let mut n = 0;
    for v in px {
        assert!(v.is_finite() && v >= 0.0, "pixel value {v}");
        n += 1;
    }
    assert_eq!(n, 128 * 64 * 3);
}

#[test]
fn render_writes_exr_hdr_and_png_that_read_back() {
    let exr = render("sky.exr", &[]);
    let img = image_exr(&exr);
    check_pixels(img.0, img.1, img.2.into_iter());

    let hdr = render("sky.hdr", &["--units", "radiance"]);
    let img = image::open(&hdr).expect("decode hdr").to_rgb32f();
    check_pixels(img.width(), img.height(), img.into_raw().into_iter());

    let png = render("sky.png", &["--exposure", "2e-4"]);
    let img = image::open(&png).expect("decode png").to_rgb8();
    assert_eq!((img.width(), img.height()), (128, 64));
    // The zenith row is blue-ish, the bottom row (the ground) is not black.
    let top = img.get_pixel(64, 0);
    assert!(top[2] > top[0], "zenith {top:?}");
    assert!(img.get_pixel(64, 63).0.iter().any(|&c| c > 0));
}

/// Reads an EXR's first RGB layer with the exr crate.
fn image_exr(path: &PathBuf) -> (u32, u32, Vec<f32>) {
    use exr::prelude::*;
    let image = read_first_rgba_layer_from_file(
        path,
        |res, _| vec![0.0f32; res.width() * res.height() * 3],
        |buf: &mut Vec<f32>, pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            let i = (pos.y() * 128 + pos.x()) * 3;
            buf[i] = r;
            buf[i + 1] = g;
            buf[i + 2] = b;
        },
    )
    .expect("decode exr");
    let size = image.layer_data.size;
    (
        size.width() as u32,
        size.height() as u32,
        image.layer_data.channel_data.pixels,
    )
}

#[test]
fn render_refuses_bad_arguments_with_a_message() {
    let out = bin()
        .args([
            "render",
            "--preset",
            "venus",
            "--sun-zenith-deg",
            "45",
            "-o",
        ])
        .arg(out_dir().join("x.exr"))
        .output()
        .expect("run");
    assert!(!out.status.success());
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(msg.contains("atmosphere.preset"), "{msg}");
    let out = bin()
        .args(["render", "--sun-zenith-deg", "45", "-o"])
        .arg(out_dir().join("x.tiff"))
        .output()
        .expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains(".exr"));
}

#[test]
fn radiance_reads_stdin_and_answers_json() {
    let mut child = bin()
        .arg("radiance")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn");
    let req = r#"{"atmosphere": {"preset": "earth"}, "observer": {"altitude_m": 0},
        "sun": {"zenith_deg": 30, "azimuth_deg": 90},
        "views": [{"zenith_deg": 0, "azimuth_deg": 0}, {"zenith_deg": 85, "azimuth_deg": 90}],
        "units": "luminance", "quality": "draft", "include_sun_disc": false}"#;
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(req.as_bytes())
        .expect("write");
    let out = child.wait_with_output().expect("wait");
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json answer");
    let rows = v["radiance"].as_array().expect("radiance array");
    assert_eq!(rows.len(), 2);
    // A clear daytime zenith has a luminance of a few thousand cd/m².
    let y = |row: &serde_json::Value| {
        let c: Vec<f64> = row
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
    };
    let zenith = y(&rows[0]);
    assert!((1000.0..20000.0).contains(&zenith), "zenith Y = {zenith}");
    assert!(
        y(&rows[1]) > zenith,
        "towards the sun near the horizon is brighter"
    );
    // Every order is in: computed one by one, or orders ≥ 3 as the scene plan's series.
    let orders = &v["orders"];
    assert!(v["orders_computed"].as_u64().unwrap() >= 2, "{orders}");
    assert!(orders["tail_rel"].as_f64().unwrap() > 0.0, "{orders}");
    assert!(v["plan"]["built"].as_array().is_some());
    assert!(v["timing_ms"]["precompute"].as_f64().unwrap() > 0.0);
}

fn help(args: &[&str]) -> String {
    let out = bin().args(args).output().expect("run");
    assert!(out.status.success(), "{args:?}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn help_lists_the_allowed_values_and_an_example() {
    let render = help(&["render", "--help"]);
    for needle in [
        "--sun-zenith-deg",
        "[0, 180]",
        "--sun-azimuth-deg",
        "clockwise from north",
        "[default: 0]",
        "--altitude-m",
        "[possible values: draft, balanced, high]",
        "[possible values: radiance, luminance]",
        "cd/m²",
        "--max-orders",
        "--tolerance",
        "even, at least 8",
    ] {
        assert!(
            render.contains(needle),
            "render --help lacks {needle:?}:\n{render}"
        );
    }
    // The sun zenith is required, as in GET /v1/envmap.
    let out = bin()
        .args(["render", "-o"])
        .arg(out_dir().join("y.exr"))
        .output()
        .expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--sun-zenith-deg"));

    let radiance = help(&["radiance", "--help"]);
    for needle in [
        "Example",
        "\"sun\": {\"zenith_deg\"",
        "\"views\"",
        "| skyserve radiance",
    ] {
        assert!(
            radiance.contains(needle),
            "radiance --help lacks {needle:?}:\n{radiance}"
        );
    }
    let serve = help(&["serve", "--help"]);
    for needle in ["--request-timeout", "50ms", "--cors-origin"] {
        assert!(
            serve.contains(needle),
            "serve --help lacks {needle:?}:\n{serve}"
        );
    }
}

#[test]
fn render_takes_the_order_options_of_the_http_api() {
    let single = render("single.hdr", &["--units", "radiance", "--max-orders", "1"]);
    let all = render("all.hdr", &["--units", "radiance"]);
    let a = image::open(&single).expect("decode").to_rgb32f();
    let b = image::open(&all).expect("decode").to_rgb32f();
    // Single scattering alone is darker than every order summed.
    let sum = |img: &image::Rgb32FImage| img.pixels().map(|p| p.0[2] as f64).sum::<f64>();
    assert!(sum(&a) < sum(&b), "{} vs {}", sum(&a), sum(&b));
    let out = bin()
        .args(["render", "--sun-zenith-deg", "45", "--tolerance", "2", "-o"])
        .arg(out_dir().join("z.exr"))
        .output()
        .expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("tolerance"));
}
