//! The atmosphere boundary: every validation rule names its field; canonical keys.

use skyserve::atmosphere::{Atmosphere, AtmosphereParams, AtmosphereSpec, preset};
use skyserve::render::request::RadianceRequest;

fn earth() -> AtmosphereParams {
    preset("earth-rgb").expect("earth-rgb preset")
}

/// Applies `f` to Earth's parameters and expects a rejection naming `field`.
fn rejects(field: &str, f: impl FnOnce(&mut AtmosphereParams)) {
    let mut p = earth();
    f(&mut p);
    match Atmosphere::new(&p) {
        Ok(_) => panic!("accepted an atmosphere with a bad {field}"),
        Err(e) => assert!(
            e.field.starts_with(field),
            "expected the error to name {field}, got {e}"
        ),
    }
}

#[test]
fn every_rule_names_its_field() {
    rejects("bottom_radius_m", |p| p.bottom_radius_m = f64::NAN);
    rejects("bottom_radius_m", |p| p.bottom_radius_m = -1.0);
    rejects("top_radius_m", |p| p.top_radius_m = f64::INFINITY);
    rejects("top_radius_m", |p| p.top_radius_m = p.bottom_radius_m);
    rejects("top_radius_m", |p| p.top_radius_m = p.bottom_radius_m - 1.0);
    rejects("wavelengths_nm", |p| p.wavelengths_nm = vec![]);
    rejects("wavelengths_nm[0]", |p| p.wavelengths_nm[0] = 900.0);
    rejects("wavelengths_nm[2]", |p| p.wavelengths_nm[2] = 300.0);
    rejects("wavelengths_nm[1]", |p| p.wavelengths_nm[1] = 680.0);
    rejects("solar_irradiance", |p| {
        p.solar_irradiance.pop().map(|_| ()).unwrap_or(())
    });
    rejects("solar_irradiance[1]", |p| p.solar_irradiance[1] = -0.1);
    rejects("sun_angular_radius_rad", |p| {
        p.sun_angular_radius_rad = f64::NAN
    });
    rejects("ground_albedo[0]", |p| p.ground_albedo[0] = 1.5);
    rejects("ground_albedo", |p| p.ground_albedo = vec![0.1; 4]);
    rejects("rayleigh.scattering_per_m[2]", |p| {
        p.rayleigh.as_mut().unwrap().scattering_per_m[2] = -1e-6
    });
    rejects("rayleigh.scattering_per_m", |p| {
        p.rayleigh.as_mut().unwrap().scattering_per_m = vec![1e-6; 2]
    });
    rejects("rayleigh.scale_height_m", |p| {
        p.rayleigh.as_mut().unwrap().scale_height_m = 0.0
    });
    rejects("mie.g", |p| p.mie.as_mut().unwrap().g = 1.0);
    rejects("mie.g", |p| p.mie.as_mut().unwrap().g = -1.0);
    rejects("mie.g", |p| p.mie.as_mut().unwrap().g = f64::NAN);
    rejects("mie.scattering_per_m[0]", |p| {
        p.mie.as_mut().unwrap().scattering_per_m[0] = 1e-3
    });
    rejects("mie.extinction_per_m[1]", |p| {
        p.mie.as_mut().unwrap().extinction_per_m[1] = f64::INFINITY
    });
    rejects("ozone.absorption_per_m[0]", |p| {
        p.ozone.as_mut().unwrap().absorption_per_m[0] = -1.0
    });
    rejects("ozone.half_width_m", |p| {
        p.ozone.as_mut().unwrap().half_width_m = -5.0
    });
}

#[test]
fn unknown_preset_and_malformed_objects_are_answered() {
    let e = Atmosphere::from_spec(&AtmosphereSpec::Preset {
        preset: "venus".into(),
    })
    .unwrap_err();
    assert_eq!(e.field, "atmosphere.preset");
    assert!(e.rule.contains("earth"), "lists the known presets: {e}");
    // A wrong type inside a full object names the field.
    let err = serde_json::from_str::<RadianceRequest>(
        r#"{"atmosphere": {"bottom_radius_m": "big"}, "sun": {"zenith_deg": 0}, "views": []}"#,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("atmosphere"), "{err}");
    // Unknown fields are refused rather than ignored.
    let err = serde_json::from_str::<RadianceRequest>(
        r#"{"sun": {"zenith_deg": 0}, "views": [], "colour": 1}"#,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("colour"), "{err}");
}

#[test]
fn request_angles_are_checked() {
    let req: RadianceRequest = serde_json::from_str(
        r#"{"sun": {"zenith_deg": 30}, "views": [{"zenith_deg": 0}, {"zenith_deg": 181}]}"#,
    )
    .unwrap();
    let e = req.validate().unwrap_err();
    assert_eq!(e.field, "views[1].zenith_deg");
    let req: RadianceRequest = serde_json::from_str(
        r#"{"sun": {"zenith_deg": 30}, "observer": {"altitude_m": -1}, "views": [{"zenith_deg": 0}]}"#,
    )
    .unwrap();
    assert_eq!(req.validate().unwrap_err().field, "observer.altitude_m");
}

#[test]
fn the_same_atmosphere_has_the_same_key() {
    let a = Atmosphere::from_spec(&AtmosphereSpec::Preset {
        preset: "earth-rgb".into(),
    })
    .unwrap();
    // The issue's full object, written differently (integers, exponents) is the same Earth.
    let text = r#"{"bottom_radius_m": 6360000, "top_radius_m": 6.42e6,
        "wavelengths_nm": [680, 550, 440], "solar_irradiance": [1.474, 1.8504, 1.91198],
        "sun_angular_radius_rad": 0.004675, "ground_albedo": [0.1, 0.1, 0.1],
        "rayleigh": {"scattering_per_m": [5.802e-6, 13.558e-6, 33.1e-6], "scale_height_m": 8000},
        "mie": {"scattering_per_m": [3.996e-6, 3.996e-6, 3.996e-6],
                "extinction_per_m": [4.44e-6, 4.44e-6, 4.44e-6], "scale_height_m": 1200, "g": 0.8},
        "ozone": {"absorption_per_m": [0.65e-6, 1.881e-6, 0.085e-6],
                  "peak_altitude_m": 25000, "half_width_m": 15000}}"#;
    let spec: AtmosphereSpec = serde_json::from_str(text).unwrap();
    let b = Atmosphere::from_spec(&spec).unwrap();
    assert_eq!(a.key(), b.key());
    // A medium with all coefficients zero is the same atmosphere as one without it.
    let mut p = earth();
    p.ozone.as_mut().unwrap().absorption_per_m = vec![0.0, -0.0, 0.0];
    let mut q = earth();
    q.ozone = None;
    assert_eq!(
        Atmosphere::new(&p).unwrap().key(),
        Atmosphere::new(&q).unwrap().key()
    );
    // Different atmospheres never share a key, however close.
    let mut r = earth();
    r.ground_albedo[0] = f64::from_bits(0.1f64.to_bits() + 1);
    assert_ne!(
        Atmosphere::new(&r).unwrap().key(),
        Atmosphere::new(&earth()).unwrap().key()
    );
}
