//! Criterion benchmarks of the hot paths: `cargo bench`.
//!
//! Transmittance table, single scattering at the full set's grid, one scattering order (density + integral), a radiance lookup, a
//! cold map's scene build, aerial-perspective segments, a 1024×512 bake from a warm LUT set,
//! EXR and HDR encoding. Small (`draft`) tables keep each benchmark short where they can;
//! `skyserve bench` measures whole builds at every quality level.

use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;
use skyserve::atmosphere::{Atmosphere, preset};
use skyserve::bake::bake_equirect;
use skyserve::bake::encode::{ExrCompression, ExrOptions, encode_exr, encode_exr_with, encode_hdr};
use skyserve::bench::aerial::segment_sequence;
use skyserve::geometry::direction_from_angles;
use skyserve::lut::aerial::{SegmentLight, SegmentScratch};
use skyserve::lut::coords::Rays;
use skyserve::lut::medium::{GroupCoefficients, Media};
use skyserve::lut::multiple::{
    Directions, Field, GatherParts, GroundIrradiance, GroupOrder, OrderContext, density, scattering,
};
use skyserve::lut::single;
use skyserve::lut::transmittance::ColumnTable;
use skyserve::lut::{Domain, LutOptions, LutSet, Quality, mu_s_min};
use skyserve::render::request::{RadianceRequest, Scene};
use skyserve::render::units::Units;
use skyserve::render::{RadianceParts, radiance};
use std::hint::black_box;
use std::sync::Arc;

fn earth() -> Arc<Atmosphere> {
    Arc::new(Atmosphere::new(&preset("earth").expect("earth")).expect("valid"))
}

fn bench(c: &mut Criterion) {
    let atm = earth();
    let draft = LutSet::build(
        atm.clone(),
        LutOptions {
            quality: Quality::Draft,
            ..Default::default()
        },
    );
    let shell = draft.shell;
    let media = Media::new(&atm);
    let spec = Quality::Balanced.spec();

    c.bench_function("transmittance table 256×64 (balanced)", |b| {
        b.iter(|| ColumnTable::build(shell, &media, 256, 64, spec.transmittance_steps))
    });

    let groups = GroupCoefficients::groups(&atm);
    // The full set's order 1: 32 × 128 × 64 × 4 cells, 40 segments per ray, every channel
    // group (the draft set's sun tables; the grid and segments are `balanced`'s).
    let suns: Vec<_> = groups
        .iter()
        .zip(&draft.groups)
        .map(|(g, gl)| (g, &gl.sun))
        .collect();
    c.bench_function(
        "single scattering, every channel group (balanced grid)",
        |b| b.iter(|| single::build_groups(&shell, &media, &suns, spec.single, spec.single_steps)),
    );
    let directions = Directions::new(spec.directions.0, spec.directions.1);
    let hemisphere = Directions::hemisphere(spec.hemisphere.0, spec.hemisphere.1);
    let rays = Rays::new(&shell, &spec.multiple);
    let ctx = OrderContext {
        shell: &shell,
        media: &media,
        columns: &draft.columns,
        grid: spec.multiple,
        rays: &rays,
        steps: spec.multiple_steps,
        linear_source: false,
        directions: &directions,
        hemisphere: &hemisphere,
        lobe: None,
        lobe_steps: spec.multiple_steps,
        geometric_mu_s: false,
    };
    c.bench_function(
        "one scattering order, every channel group (density + integral, balanced grid)",
        |b| {
            b.iter(|| {
                let parts: Vec<GroupOrder> = groups
                    .iter()
                    .zip(&draft.groups)
                    .map(|(g, gl)| GroupOrder {
                        group: g,
                        field: Field::Single {
                            rayleigh: gl.single.rayleigh.as_ref(),
                            mie: gl.single.mie.as_ref(),
                            g: atm.mie_g,
                        },
                        ground: GroundIrradiance::Direct(&gl.sun, g.solar_irradiance),
                    })
                    .collect();
                let j = density(&ctx, &parts);
                let pairs: Vec<_> = groups.iter().zip(&j).map(|(g, j)| (g, &j.smooth)).collect();
                // A fresh order: no sun parts kept from an earlier one.
                scattering(&ctx, &pairs, &mut GatherParts::default())
            })
        },
    );

    let sun = DVec3::new(0.5, 0.866, 0.0);
    let view = DVec3::new(0.0, 0.3, -0.954).normalize();
    let parts = RadianceParts { sun_disc: false };
    c.bench_function("radiance lookup (one view, 4-D tables)", |b| {
        b.iter(|| {
            radiance(
                &draft,
                black_box(atm.bottom_radius + 10.0),
                black_box(view),
                sun,
                parts,
            )
        })
    });

    let scene = Scene {
        atmosphere: atm.clone(),
        observer_radius: atm.bottom_radius,
        sun,
        options: draft.options,
        units: Units::Luminance,
        sun_disc: false,
    };
    c.bench_function("bake 1024×512 (warm full set)", |b| {
        b.iter(|| bake_equirect(&draft, &scene, 1024))
    });
    // A cold map's first stage: the scene set of one observer and sun at `balanced` (transfer
    // series and sky-view table), at a day sun and at the low sun whose rays reach twilight.
    for zenith_deg in [45.0f64, 80.0] {
        let z = zenith_deg.to_radians();
        let domain = Domain::Scene {
            observer_radius: atm.bottom_radius + 2.0,
            mu_s: z.cos(),
            ground_views: true,
        };
        c.bench_function(
            &format!("scene build (balanced, sun {zenith_deg}°)"),
            |b| b.iter(|| LutSet::build_domain(atm.clone(), LutOptions::default(), domain)),
        );
    }
    // Aerial perspective: 1000 segments of every direction and of 100 m to 200 km through the
    // warm full set (what `POST /v1/segments` computes per segment).
    let segment_list: Vec<(DVec3, f64)> = segment_sequence(1000)
        .map(|(zenith_deg, azimuth_deg, distance_m)| {
            let view = direction_from_angles(zenith_deg.to_radians(), azimuth_deg.to_radians());
            (DVec3::from_array(view), distance_m)
        })
        .collect();
    c.bench_function("1000 segments (warm full set, draft)", |b| {
        let mut scratch = SegmentScratch::default();
        let mut out = vec![SegmentLight::default(); draft.groups.len()];
        b.iter(|| {
            for &(view, distance) in &segment_list {
                let r = atm.bottom_radius + 2.0;
                black_box(draft.segment(r, (view, sun), distance, &mut scratch, &mut out));
            }
        })
    });
    // A scene set at `balanced`, as a cold map builds it: the bake reads its sky-view table.
    let scene_set = LutSet::build_domain(
        atm.clone(),
        LutOptions::default(),
        Domain::Scene {
            observer_radius: atm.bottom_radius,
            mu_s: sun.y,
            ground_views: true,
        },
    );
    let balanced = Scene {
        options: scene_set.options,
        ..scene.clone()
    };
    c.bench_function("bake 1024×512 (warm scene set, balanced)", |b| {
        b.iter(|| bake_equirect(&scene_set, &balanced, 1024))
    });
    let map = bake_equirect(&draft, &scene, 1024);
    c.bench_function("encode EXR 1024×512", |b| b.iter(|| encode_exr(&map)));
    for (name, compression, half) in [
        ("zip", ExrCompression::Zip, false),
        ("piz", ExrCompression::Piz, false),
        ("half", ExrCompression::None, true),
        ("half piz", ExrCompression::Piz, true),
    ] {
        let options = ExrOptions { compression, half };
        c.bench_function(&format!("encode EXR 1024×512 {name}"), |b| {
            b.iter(|| encode_exr_with(&map, options))
        });
    }
    c.bench_function("encode HDR 1024×512", |b| b.iter(|| encode_hdr(&map)));
    let _ = mu_s_min(&atm);

    // Reading a request body: the server's reading (a JSON value held to the schema, then the
    // request type) against serde's direct one, on the load test's 16-view radiance body.
    let views: Vec<String> = (0..16)
        .map(|i| {
            format!(
                r#"{{"zenith_deg": {:.1}, "azimuth_deg": {:.1}}}"#,
                5.0 + 5.5 * i as f64,
                22.5 * i as f64
            )
        })
        .collect();
    let body = format!(
        r#"{{"atmosphere": {{"preset": "earth"}}, "sun": {{"zenith_deg": 60, "azimuth_deg": 90}}, "views": [{}], "units": "luminance"}}"#,
        views.join(", ")
    );
    c.bench_function("parse radiance body (server reading)", |b| {
        b.iter(|| {
            skyserve::server::extract::parse_json::<RadianceRequest>(black_box(body.as_bytes()))
                .map(|_| ())
        })
    });
    c.bench_function("parse radiance body (serde direct)", |b| {
        b.iter(|| serde_json::from_slice::<RadianceRequest>(black_box(body.as_bytes())).map(|_| ()))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
