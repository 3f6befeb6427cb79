-- Where a map is on Earth (sim.v1.Map.georeference): T_map^enu, from the
-- map frame into the local east-north-up frame whose origin is
-- (geo_latitude, geo_longitude) at geo_height above the WGS 84 ellipsoid.
-- All columns are set together or none is.

ALTER TABLE maps
    ADD COLUMN geo_latitude  double precision CHECK (geo_latitude BETWEEN -90 AND 90),
    ADD COLUMN geo_longitude double precision CHECK (geo_longitude BETWEEN -180 AND 180),
    ADD COLUMN geo_height    double precision,
    ADD COLUMN geo_qw double precision, ADD COLUMN geo_qx double precision,
    ADD COLUMN geo_qy double precision, ADD COLUMN geo_qz double precision,
    ADD COLUMN geo_tx double precision, ADD COLUMN geo_ty double precision, ADD COLUMN geo_tz double precision,
    ADD CONSTRAINT maps_georeference_complete CHECK (
        num_nulls(geo_latitude, geo_longitude, geo_height, geo_qw, geo_qx, geo_qy, geo_qz, geo_tx, geo_ty, geo_tz)
        IN (0, 10));
