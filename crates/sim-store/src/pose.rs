//! Rigid poses as stored: frame names, unit quaternion (w, x, y, z) and
//! translation, in columns `{prefix}from_frame`, `{prefix}qw`, ... `{prefix}tz`.

use sqlx::Row;
use sqlx::postgres::PgRow;

/// A stored rigid transform `T_from^to` (p_to = R p_from + t).
#[derive(Debug, Clone, PartialEq)]
pub struct Pose {
    pub from_frame: String,
    pub to_frame: String,
    /// Quaternion (w, x, y, z), unit norm.
    pub rotation: [f64; 4],
    /// Translation (x, y, z), metres.
    pub translation: [f64; 3],
}

impl Pose {
    /// Identity from `from_frame` to `to_frame`.
    pub fn identity(from_frame: &str, to_frame: &str) -> Pose {
        Pose {
            from_frame: from_frame.into(),
            to_frame: to_frame.into(),
            rotation: [1.0, 0.0, 0.0, 0.0],
            translation: [0.0; 3],
        }
    }

    /// Reads the pose columns with `prefix` from `row`.
    pub(crate) fn read(row: &PgRow, prefix: &str) -> Result<Pose, sqlx::Error> {
        let f = |c: &str| row.try_get::<f64, _>(format!("{prefix}{c}").as_str());
        Ok(Pose {
            from_frame: row.try_get(format!("{prefix}from_frame").as_str())?,
            to_frame: row.try_get(format!("{prefix}to_frame").as_str())?,
            rotation: [f("qw")?, f("qx")?, f("qy")?, f("qz")?],
            translation: [f("tx")?, f("ty")?, f("tz")?],
        })
    }

    /// Reads nullable pose columns; `None` when the frame column is NULL.
    pub(crate) fn read_opt(row: &PgRow, prefix: &str) -> Result<Option<Pose>, sqlx::Error> {
        let from: Option<String> = row.try_get(format!("{prefix}from_frame").as_str())?;
        if from.is_none() {
            return Ok(None);
        }
        Pose::read(row, prefix).map(Some)
    }
}
