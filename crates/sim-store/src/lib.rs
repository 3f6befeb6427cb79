//! Map store on PostgreSQL + PostGIS and the object store for large assets.
