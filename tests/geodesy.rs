//! Local NED ↔ WGS-84 within 1 cm over 10 km.

use marine_sitl::math::geodesy::{geodetic_to_ecef, GeoPoint, LocalFrame};
use nalgebra::Vector3;

const HOMES: [GeoPoint; 4] = [
    GeoPoint {
        lat_deg: 63.4389,
        lon_deg: 10.3990,
        alt_m: 0.0,
    },
    GeoPoint {
        lat_deg: -33.86,
        lon_deg: 151.21,
        alt_m: 12.0,
    },
    GeoPoint {
        lat_deg: 0.0,
        lon_deg: -179.99,
        alt_m: 0.0,
    },
    GeoPoint {
        lat_deg: 78.2,
        lon_deg: 15.6,
        alt_m: -3.0,
    },
];

#[test]
fn round_trip_within_a_centimetre_over_ten_kilometres() {
    for home in HOMES {
        let f = LocalFrame::new(home);
        for ned in [
            Vector3::new(10_000.0, 0.0, 0.0),
            Vector3::new(0.0, 10_000.0, 0.0),
            Vector3::new(-7_071.0, 7_071.0, 50.0),
            Vector3::new(3_000.0, -9_000.0, -100.0),
        ] {
            let geo = f.ned_to_geo(&ned);
            let back = f.geo_to_ned(&geo);
            assert!((back - ned).norm() < 0.01, "{home:?} {ned:?} → {back:?}");
            // Independent check: the ECEF distance between home and the point equals |ned|.
            let chord = (geodetic_to_ecef(&geo) - geodetic_to_ecef(&home)).norm();
            assert!((chord - ned.norm()).abs() < 0.01);
        }
    }
}

#[test]
fn north_and_east_move_latitude_and_longitude_by_the_earth_radii() {
    // Meridian radius M and prime-vertical radius N at the home latitude (WGS-84).
    let home = HOMES[0];
    let (a, f) = (6_378_137.0_f64, 1.0 / 298.257_223_563);
    let e2 = f * (2.0 - f);
    let s = home.lat_deg.to_radians().sin();
    let m = a * (1.0 - e2) / (1.0 - e2 * s * s).powf(1.5);
    let n = a / (1.0 - e2 * s * s).sqrt();
    let frame = LocalFrame::new(home);
    let d = 100.0;
    let north = frame.ned_to_geo(&Vector3::new(d, 0.0, 0.0));
    let east = frame.ned_to_geo(&Vector3::new(0.0, d, 0.0));
    let dlat = (north.lat_deg - home.lat_deg).to_radians() * m;
    let dlon = (east.lon_deg - home.lon_deg).to_radians() * n * home.lat_deg.to_radians().cos();
    assert!((dlat - d).abs() < 1e-3, "{dlat}");
    assert!((dlon - d).abs() < 1e-3, "{dlon}");
    // Down is down: 10 m down is 10 m lower (plus the tiny curvature drop of a tangent plane).
    let down = frame.ned_to_geo(&Vector3::new(0.0, 0.0, 10.0));
    assert!((down.alt_m - (home.alt_m - 10.0)).abs() < 1e-6);
}
