//! The stored form of a LUT set (`lut::stored`): a set read back is the set written, bit for
//! bit, for every kind of set; a blob that fails any check is refused. No Redis needed.

use glam::DVec3;
use skyserve::atmosphere::{Atmosphere, preset};
use skyserve::geometry::direction_from_angles;
use skyserve::lut::skyview::Components;
use skyserve::lut::stored::{self, StoredError};
use skyserve::lut::{Domain, LutKey, LutOptions, LutSet, Quality};
use skyserve::render::{RadianceParts, radiance};
use std::sync::Arc;

fn atmosphere(name: &str) -> Arc<Atmosphere> {
    Arc::new(Atmosphere::new(&preset(name).expect("preset")).expect("valid preset"))
}

fn draft() -> LutOptions {
    LutOptions {
        quality: Quality::Draft,
        ..Default::default()
    }
}

fn dir(zenith_deg: f64, azimuth_deg: f64) -> DVec3 {
    DVec3::from_array(direction_from_angles(
        zenith_deg.to_radians(),
        azimuth_deg.to_radians(),
    ))
}

/// Views from the zenith to the nadir, toward and away from the sun, the horizon band.
fn views() -> Vec<DVec3> {
    [
        (0.0, 0.0),
        (30.0, 90.0),
        (60.0, 200.0),
        (85.0, 90.0),
        (89.5, 270.0),
        (90.5, 45.0),
        (120.0, 90.0),
        (180.0, 0.0),
    ]
    .into_iter()
    .map(|(z, a)| dir(z, a))
    .collect()
}

/// Builds the set, writes it, reads it back, and checks the two are the same set: the same
/// bytes when written again (every stored field equal, bit for bit), the same media, and the
/// same answers — radiance with and without the sun's disc, and the raw components — bit for
/// bit, from the given observer radii.
fn round_trip(name: &str, options: LutOptions, domain: Domain, radii: &[f64], sun: DVec3) {
    round_trip_of(name, atmosphere(name), options, domain, radii, sun);
}

fn round_trip_of(
    name: &str,
    a: Arc<Atmosphere>,
    options: LutOptions,
    domain: Domain,
    radii: &[f64],
    sun: DVec3,
) {
    let key = LutKey::new(&a, &options, &domain);
    let set = LutSet::build_domain(Arc::clone(&a), options, domain);
    let blob = stored::write(&set, &key);
    let back = stored::read(&blob, Arc::clone(&a), options, &key)
        .unwrap_or_else(|e| panic!("{name} {domain:?}: refused its own blob: {e}"));
    assert_eq!(
        stored::write(&back, &key),
        blob,
        "{name} {domain:?}: rewritten"
    );
    assert_eq!(format!("{:?}", back.media), format!("{:?}", set.media));
    assert_eq!(back.bytes(), set.bytes());
    assert_eq!(back.plan, set.plan);
    assert_eq!(back.orders, set.orders);
    assert_eq!(back.domain, set.domain);
    assert_eq!(back.shell, set.shell);
    let mut ca = vec![Components::default(); set.groups.len()];
    let mut cb = ca.clone();
    for &r in radii {
        for view in views() {
            for sun_disc in [false, true] {
                let parts = RadianceParts { sun_disc };
                let x = radiance(&set, r, view, sun, parts);
                let y = radiance(&back, r, view, sun, parts);
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&x), bits(&y), "{name} {domain:?} r {r} view {view}");
            }
            set.components(r, view, sun, &mut ca);
            back.components(r, view, sun, &mut cb);
            assert_eq!(format!("{ca:?}"), format!("{cb:?}"), "{name} components");
        }
    }
}

#[test]
fn full_sets_read_back_bit_for_bit() {
    let sun = dir(50.0, 90.0);
    for name in ["earth", "earth-hazy", "rayleigh-only", "earth-spectral"] {
        let rb = atmosphere(name).bottom_radius;
        round_trip(
            name,
            draft(),
            Domain::Full,
            &[rb, rb + 2000.0, rb + 4e5],
            sun,
        );
    }
    // Single scattering only: no multiple-scattering table.
    let single = LutOptions {
        max_orders: Some(1),
        ..draft()
    };
    let rb = atmosphere("earth").bottom_radius;
    round_trip("earth", single, Domain::Full, &[rb + 10.0], sun);
    // An optically thick sky, whose altitude rows are placed by optical depth: full set and
    // scene.
    let mut p = preset("earth-rgb").expect("preset");
    if let Some(r) = p.rayleigh.as_mut() {
        r.scattering_per_m.iter_mut().for_each(|v| *v *= 10.0);
    }
    let thick = Arc::new(Atmosphere::new(&p).expect("valid"));
    let set = LutSet::build(Arc::clone(&thick), draft());
    assert!(set.shell.rows_by_depth().is_some(), "{:?}", set.plan);
    let radii = [rb, rb + 2000.0, rb + 4e5];
    round_trip_of(
        "rayleigh ×10",
        Arc::clone(&thick),
        draft(),
        Domain::Full,
        &radii,
        sun,
    );
    let scene = Domain::Scene {
        observer_radius: rb + 2.0,
        mu_s: sun.y,
        ground_views: true,
    };
    round_trip_of("rayleigh ×10", thick, draft(), scene, &[rb + 2.0], sun);
    // A haze whose forward lobe is optically thick: the lobe's own texels and segments.
    let mut p = preset("earth-rgb").expect("preset");
    if let Some(m) = p.mie.as_mut() {
        m.scattering_per_m = vec![2.0 / m.scale_height_m; 3];
        m.extinction_per_m = m.scattering_per_m.clone();
        m.g = 0.7;
    }
    let haze = Arc::new(Atmosphere::new(&p).expect("valid"));
    let set = LutSet::build(Arc::clone(&haze), draft());
    assert!(
        set.plan.has_built("optically thick forward lobe"),
        "{:?}",
        set.plan
    );
    round_trip_of("haze τ 2", haze, draft(), Domain::Full, &radii, sun);
}

#[test]
fn scene_altitude_and_transmittance_sets_read_back_bit_for_bit() {
    let sun = dir(50.0, 90.0);
    for name in ["earth", "earth-hazy"] {
        let rb = atmosphere(name).bottom_radius;
        for (observer_radius, ground_views) in [(rb + 2.0, true), (rb + 1500.0, false)] {
            let scene = Domain::Scene {
                observer_radius,
                mu_s: sun.y,
                ground_views,
            };
            round_trip(name, draft(), scene, &[observer_radius], sun);
        }
        let altitude = Domain::Altitude {
            observer_radius: rb + 100.0,
        };
        round_trip(name, draft(), altitude, &[rb + 100.0], sun);
    }
    // A scene seen from space gets the full set, its plan saying so.
    let rb = atmosphere("earth").bottom_radius;
    let from_space = Domain::Scene {
        observer_radius: rb + 2e5,
        mu_s: sun.y,
        ground_views: true,
    };
    round_trip("earth", draft(), from_space, &[rb + 2e5], sun);
    let a = atmosphere("earth");
    let key = LutKey::new(&a, &draft(), &Domain::Transmittance);
    let set = LutSet::build_domain(Arc::clone(&a), draft(), Domain::Transmittance);
    let blob = stored::write(&set, &key);
    let back = stored::read(&blob, a, draft(), &key).expect("transmittance set");
    assert_eq!(stored::write(&back, &key), blob);
}

#[test]
fn damaged_or_foreign_blobs_are_refused() {
    let a = atmosphere("rayleigh-only");
    let options = draft();
    let key = LutKey::new(&a, &options, &Domain::Full);
    let set = LutSet::build(Arc::clone(&a), options);
    let blob = stored::write(&set, &key);
    let read = |b: &[u8]| stored::read(b, Arc::clone(&a), options, &key).map(|_| ());
    assert_eq!(read(&blob), Ok(()));

    // Any byte flipped, in the header or anywhere in the tables: refused, never served.
    for at in [
        0,
        9,
        13,
        17,
        25,
        40,
        blob.len() / 3,
        blob.len() / 2,
        blob.len() - 1,
    ] {
        let mut b = blob.clone();
        b[at] ^= 0x10;
        assert!(
            read(&b).is_err(),
            "a flipped byte at {at} of {} passed",
            blob.len()
        );
    }
    let mut b = blob.clone();
    let mid = b.len() / 2;
    b[mid] ^= 1;
    assert!(matches!(read(&b), Err(StoredError::Checksum { .. })));

    // Truncated anywhere, or with bytes after it.
    for len in [0, 7, 31, 32, 100, blob.len() / 2, blob.len() - 1] {
        assert_eq!(
            read(&blob[..len]),
            Err(StoredError::Truncated),
            "length {len}"
        );
    }
    let mut longer = blob.clone();
    longer.push(0);
    assert_eq!(read(&longer), Err(StoredError::TrailingBytes));

    // Another layout version, another magic.
    let mut b = blob.clone();
    b[8..12].copy_from_slice(&(stored::FORMAT_VERSION + 1).to_le_bytes());
    assert_eq!(
        read(&b),
        Err(StoredError::Format(stored::FORMAT_VERSION + 1))
    );
    let mut b = blob.clone();
    b[..4].copy_from_slice(b"GIF8");
    assert_eq!(read(&b), Err(StoredError::BadMagic));

    // A whole, valid blob of another key (another quality, another atmosphere).
    let other = LutKey::new(
        &a,
        &LutOptions {
            quality: Quality::Balanced,
            ..options
        },
        &Domain::Full,
    );
    assert_eq!(
        stored::read(&blob, Arc::clone(&a), options, &other).map(|_| ()),
        Err(StoredError::WrongKey)
    );
    let earth = atmosphere("earth");
    let earth_key = LutKey::new(&earth, &options, &Domain::Full);
    assert_eq!(
        stored::read(&blob, earth, options, &earth_key).map(|_| ()),
        Err(StoredError::WrongKey)
    );
}
