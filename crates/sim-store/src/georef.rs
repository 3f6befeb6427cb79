//! A map's place on Earth (`migrations/0003_map_georeference.sql`): the
//! origin of a local east-north-up frame in WGS 84 and `T_map^enu`.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use sim_geometry::NamedTransform;
use sqlx::Row;
use sqlx::postgres::PgRow;

use crate::error::{Error, Result};
use crate::pose::PgQuery;

/// The frame name georeferences map into.
pub const ENU: &str = "enu";

/// Where a map is: `map_to_enu` maps points of the map frame into the ENU
/// frame at (`latitude`, `longitude`, `height` above the ellipsoid).
#[derive(Debug, Clone, PartialEq)]
pub struct Georeference {
    pub latitude: f64,
    pub longitude: f64,
    pub height: f64,
    pub map_to_enu: NamedTransform,
}

/// The georeference columns, in bind order.
pub(crate) const GEO_COLS: &str =
    "geo_latitude, geo_longitude, geo_height, geo_qw, geo_qx, geo_qy, geo_qz, geo_tx, geo_ty, geo_tz";

/// `InvalidArgument` unless `g` maps the map frame `frame` into [`ENU`].
pub(crate) fn check(g: Option<&Georeference>, frame: &str) -> Result<()> {
    match g {
        Some(g) if g.map_to_enu.from_frame != frame => Err(Error::invalid(format!(
            "map.georeference.map_to_enu.from_frame: {:?} differs from map.frame {frame:?}",
            g.map_to_enu.from_frame
        ))),
        Some(g) if g.map_to_enu.to_frame != ENU => Err(Error::invalid(format!(
            "map.georeference.map_to_enu.to_frame: must be {ENU:?}, not {:?}",
            g.map_to_enu.to_frame
        ))),
        _ => Ok(()),
    }
}

/// Binds the ten columns of [`GEO_COLS`] (NULLs for `None`).
pub(crate) fn bind<'q>(mut q: PgQuery<'q>, g: Option<&Georeference>) -> PgQuery<'q> {
    let r = g.map(|g| *g.map_to_enu.iso.rotation.quaternion());
    let t = g.map(|g| g.map_to_enu.iso.translation.vector);
    let cols = [
        g.map(|g| g.latitude),
        g.map(|g| g.longitude),
        g.map(|g| g.height),
        r.map(|r| r.w),
        r.map(|r| r.i),
        r.map(|r| r.j),
        r.map(|r| r.k),
        t.map(|t| t.x),
        t.map(|t| t.y),
        t.map(|t| t.z),
    ];
    for c in cols {
        q = q.bind(c);
    }
    q
}

/// The georeference of a map row in frame `frame`, if set.
pub(crate) fn decode(row: &PgRow, frame: &str) -> Result<Option<Georeference>> {
    let f = |c: &str| row.try_get::<Option<f64>, _>(c);
    let Some(latitude) = f("geo_latitude")? else { return Ok(None) };
    let need = |c: &str| f(c)?.ok_or_else(|| Error::Corrupt(format!("map {c} is NULL")));
    let q = UnitQuaternion::new_unchecked(Quaternion::new(
        need("geo_qw")?,
        need("geo_qx")?,
        need("geo_qy")?,
        need("geo_qz")?,
    ));
    let t = Translation3::new(need("geo_tx")?, need("geo_ty")?, need("geo_tz")?);
    Ok(Some(Georeference {
        latitude,
        longitude: need("geo_longitude")?,
        height: need("geo_height")?,
        map_to_enu: NamedTransform {
            from_frame: frame.to_string(),
            to_frame: ENU.into(),
            iso: Isometry3::from_parts(t, q),
        },
    }))
}
