//! Map frame -> WGS 84 for georeferenced maps: the map's `T_map^enu` into the
//! local east-north-up frame at the map's origin, ENU -> ECEF (rotation by
//! the origin's latitude and longitude), ECEF -> geodetic (Bowring's
//! iteration; sub-millimetre within a few km of the surface).

use nalgebra::{Point3, Vector3};
use sim_kit::convert::NamedTransform;

/// WGS 84 semi-major axis, metres.
const A: f64 = 6_378_137.0;
/// WGS 84 flattening.
const F: f64 = 1.0 / 298.257_223_563;

/// A map placed on Earth.
#[derive(Debug, Clone)]
pub(crate) struct Georef {
    /// Origin latitude, longitude (degrees) and ellipsoidal height (m).
    pub(crate) lat: f64,
    pub(crate) lon: f64,
    pub(crate) height: f64,
    /// T_map^enu.
    pub(crate) map_to_enu: NamedTransform,
}

fn e2() -> f64 {
    F * (2.0 - F)
}

/// ECEF of geodetic `(lat, lon)` in radians and height `h`.
fn ecef(lat: f64, lon: f64, h: f64) -> Vector3<f64> {
    let n = A / (1.0 - e2() * lat.sin().powi(2)).sqrt();
    Vector3::new((n + h) * lat.cos() * lon.cos(), (n + h) * lat.cos() * lon.sin(), (n * (1.0 - e2()) + h) * lat.sin())
}

/// Geodetic `(lat, lon)` in radians and height of ECEF `p`.
fn geodetic(p: &Vector3<f64>) -> (f64, f64, f64) {
    let lon = p.y.atan2(p.x);
    let r = p.x.hypot(p.y);
    let mut lat = p.z.atan2(r * (1.0 - e2()));
    let mut h = 0.0;
    for _ in 0..6 {
        let n = A / (1.0 - e2() * lat.sin().powi(2)).sqrt();
        h = r / lat.cos() - n;
        lat = p.z.atan2(r * (1.0 - e2() * n / (n + h)));
    }
    (lat, lon, h)
}

impl Georef {
    /// `[longitude, latitude, height]` (degrees, degrees, metres) of map point `p`.
    pub(crate) fn to_wgs84(&self, p: [f64; 3]) -> [f64; 3] {
        let enu = self.map_to_enu.iso.transform_point(&Point3::new(p[0], p[1], p[2]));
        let (lat0, lon0) = (self.lat.to_radians(), self.lon.to_radians());
        let (sl, cl, sp, cp) = (lon0.sin(), lon0.cos(), lat0.sin(), lat0.cos());
        // Columns: east, north, up in ECEF.
        let e = Vector3::new(-sl, cl, 0.0);
        let n = Vector3::new(-sp * cl, -sp * sl, cp);
        let u = Vector3::new(cp * cl, cp * sl, sp);
        let x = ecef(lat0, lon0, self.height) + e * enu.x + n * enu.y + u * enu.z;
        let (lat, lon, h) = geodetic(&x);
        [lon.to_degrees(), lat.to_degrees(), h]
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Isometry3;

    use super::*;

    fn georef(yaw_deg: f64) -> Georef {
        let iso = Isometry3::new(Vector3::zeros(), Vector3::z() * yaw_deg.to_radians());
        Georef {
            lat: 43.4723,
            lon: -80.5449,
            height: 330.0,
            map_to_enu: NamedTransform { from_frame: "m_r".into(), to_frame: "enu".into(), iso },
        }
    }

    #[test]
    fn origin_maps_to_the_origin_and_metres_to_degrees() {
        let g = georef(0.0);
        let [lon, lat, h] = g.to_wgs84([0.0, 0.0, 0.0]);
        assert!((lon + 80.5449).abs() < 1e-9 && (lat - 43.4723).abs() < 1e-9 && (h - 330.0).abs() < 1e-6);
        // 100 m north: one degree of latitude is ~111.1 km at 43.5°.
        let [_, lat_n, _] = g.to_wgs84([0.0, 100.0, 0.0]);
        let m_per_deg = 111_132.954 - 559.822 * (2.0 * 43.4723f64.to_radians()).cos();
        assert!(((lat_n - lat) * m_per_deg - 100.0).abs() < 0.05, "{}", (lat_n - lat) * m_per_deg);
        // 10 m up keeps the position and adds the height.
        let [lon_u, lat_u, h_u] = g.to_wgs84([0.0, 0.0, 10.0]);
        assert!((lon_u - lon).abs() < 1e-9 && (lat_u - lat).abs() < 1e-9 && (h_u - 340.0).abs() < 1e-6);
    }

    #[test]
    fn the_map_rotation_is_applied() {
        // Map x axis rotated 90° counter-clockwise = north.
        let g = georef(90.0);
        let [lon, lat, _] = g.to_wgs84([50.0, 0.0, 0.0]);
        assert!((lon + 80.5449).abs() < 1e-7, "{lon}");
        assert!(lat > 43.4723 + 4e-4 && lat < 43.4723 + 5e-4, "{lat}");
    }
}
