//! Rigid transforms as stored: frame names, unit quaternion (w, x, y, z) and
//! translation, in columns `{prefix}from_frame`, `{prefix}to_frame`,
//! `{prefix}qw`, ... `{prefix}tz`. The Rust type is the workspace's one untyped
//! transform, [`NamedTransform`] (`p_to = T p_from`).

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use sim_geometry::NamedTransform;
use sqlx::Row;
use sqlx::postgres::{PgArguments, PgRow};
use sqlx::query::Query;

/// A query whose parameters are being bound.
pub(crate) type PgQuery<'q> = Query<'q, sqlx::Postgres, PgArguments>;

/// Binds the nine columns of `t` in order: from_frame, to_frame, qw, qx, qy,
/// qz, tx, ty, tz (NULLs for `None`). The quaternion is bound as held
/// (already unit), so a stored pose reads back bit for bit.
pub(crate) fn bind<'q>(mut q: PgQuery<'q>, t: Option<&NamedTransform>) -> PgQuery<'q> {
    q = q.bind(t.map(|t| t.from_frame.clone())).bind(t.map(|t| t.to_frame.clone()));
    let r = t.map(|t| *t.iso.rotation.quaternion());
    let v = t.map(|t| t.iso.translation.vector);
    for c in [r.map(|r| r.w), r.map(|r| r.i), r.map(|r| r.j), r.map(|r| r.k)] {
        q = q.bind(c);
    }
    for c in [v.map(|v| v.x), v.map(|v| v.y), v.map(|v| v.z)] {
        q = q.bind(c);
    }
    q
}

/// Reads the transform columns with `prefix` from `row`.
pub(crate) fn read(row: &PgRow, prefix: &str) -> Result<NamedTransform, sqlx::Error> {
    let f = |c: &str| row.try_get::<f64, _>(format!("{prefix}{c}").as_str());
    // Stored only after validation as a unit quaternion: taken as is, not
    // renormalised, so it reads back exactly as written.
    let q = UnitQuaternion::new_unchecked(Quaternion::new(f("qw")?, f("qx")?, f("qy")?, f("qz")?));
    Ok(NamedTransform {
        from_frame: row.try_get(format!("{prefix}from_frame").as_str())?,
        to_frame: row.try_get(format!("{prefix}to_frame").as_str())?,
        iso: Isometry3::from_parts(Translation3::new(f("tx")?, f("ty")?, f("tz")?), q),
    })
}

/// Reads nullable transform columns; `None` when the frame column is NULL.
pub(crate) fn read_opt(row: &PgRow, prefix: &str) -> Result<Option<NamedTransform>, sqlx::Error> {
    let from: Option<String> = row.try_get(format!("{prefix}from_frame").as_str())?;
    if from.is_none() {
        return Ok(None);
    }
    read(row, prefix).map(Some)
}
