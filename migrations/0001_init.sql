-- SIM map store schema (sim.v1.MapStoreService) on PostgreSQL + PostGIS.
--
-- Conventions:
--   * Natural composite keys: every row is keyed by the ids of its resource name
--     (`sites/{site_id}/maps/{map_id}/anchors/{id}` -> (site_id, map_id, id)).
--   * Every table has version (starts at 1, +1 per change), create_time, update_time.
--   * `request_id` (nullable) makes creates idempotent: unique per parent.
--   * Children are deleted with their parent (ON DELETE CASCADE): deleting a site
--     deletes all of its content. Optional references (inspection.map,
--     annotation.element) are cleared (ON DELETE SET NULL) instead.
--   * Poses are stored as explicit columns: frames, quaternion (w,x,y,z), translation.
--   * Map-frame geometry uses SRID 0 (a local metric frame) and n-D GiST indexes.

CREATE EXTENSION IF NOT EXISTS postgis;

CREATE TABLE sites (
    id            text PRIMARY KEY,
    display_name  text NOT NULL DEFAULT '',
    description   text NOT NULL DEFAULT '',
    location      geography(Point, 4326),
    request_id    text UNIQUE,
    version       bigint NOT NULL DEFAULT 1,
    create_time   timestamptz NOT NULL DEFAULT now(),
    update_time   timestamptz NOT NULL DEFAULT now()
);
CREATE INDEX sites_page ON sites (create_time, id);

CREATE TABLE structures (
    site_id        text NOT NULL REFERENCES sites (id) ON DELETE CASCADE,
    id             text NOT NULL,
    display_name   text NOT NULL DEFAULT '',
    structure_type text NOT NULL DEFAULT '',
    description    text NOT NULL DEFAULT '',
    request_id     text,
    version        bigint NOT NULL DEFAULT 1,
    create_time    timestamptz NOT NULL DEFAULT now(),
    update_time    timestamptz NOT NULL DEFAULT now(),
    PRIMARY KEY (site_id, id),
    UNIQUE (site_id, request_id)
);
CREATE INDEX structures_page ON structures (site_id, create_time, id);

CREATE TABLE elements (
    site_id      text NOT NULL,
    structure_id text NOT NULL,
    id           text NOT NULL,
    display_name text NOT NULL DEFAULT '',
    element_type text NOT NULL DEFAULT '',
    request_id   text,
    version      bigint NOT NULL DEFAULT 1,
    create_time  timestamptz NOT NULL DEFAULT now(),
    update_time  timestamptz NOT NULL DEFAULT now(),
    PRIMARY KEY (site_id, structure_id, id),
    UNIQUE (site_id, structure_id, request_id),
    FOREIGN KEY (site_id, structure_id) REFERENCES structures (site_id, id) ON DELETE CASCADE
);
CREATE INDEX elements_page ON elements (site_id, structure_id, create_time, id);

CREATE TABLE maps (
    site_id      text NOT NULL REFERENCES sites (id) ON DELETE CASCADE,
    id           text NOT NULL,
    display_name text NOT NULL DEFAULT '',
    kind         integer NOT NULL DEFAULT 0,
    frame        text NOT NULL,
    -- Bounds (min x,y,z / max x,y,z) in `frame`, when known.
    bounds_min   double precision[],
    bounds_max   double precision[],
    request_id   text,
    version      bigint NOT NULL DEFAULT 1,
    create_time  timestamptz NOT NULL DEFAULT now(),
    update_time  timestamptz NOT NULL DEFAULT now(),
    PRIMARY KEY (site_id, id),
    UNIQUE (site_id, request_id),
    CHECK (bounds_min IS NULL OR cardinality(bounds_min) = 3),
    CHECK (bounds_max IS NULL OR cardinality(bounds_max) = 3)
);
CREATE INDEX maps_page ON maps (site_id, create_time, id);

CREATE TABLE map_assets (
    site_id      text NOT NULL,
    map_id       text NOT NULL,
    id           text NOT NULL,
    media_type   text NOT NULL DEFAULT '',
    size_bytes   bigint NOT NULL CHECK (size_bytes >= 0),
    sha256       text NOT NULL CHECK (sha256 ~ '^[0-9a-f]{64}$'),
    -- Key of the bytes in the object store.
    object_key   text NOT NULL UNIQUE,
    request_id   text,
    version      bigint NOT NULL DEFAULT 1,
    create_time  timestamptz NOT NULL DEFAULT now(),
    update_time  timestamptz NOT NULL DEFAULT now(),
    PRIMARY KEY (site_id, map_id, id),
    UNIQUE (site_id, map_id, request_id),
    FOREIGN KEY (site_id, map_id) REFERENCES maps (site_id, id) ON DELETE CASCADE
);

CREATE TABLE anchors (
    site_id        text NOT NULL,
    map_id         text NOT NULL,
    id             text NOT NULL,
    -- T_cr^mr.
    pose_from_frame text NOT NULL,
    pose_to_frame   text NOT NULL,
    pose_qw double precision NOT NULL, pose_qx double precision NOT NULL,
    pose_qy double precision NOT NULL, pose_qz double precision NOT NULL,
    pose_tx double precision NOT NULL, pose_ty double precision NOT NULL,
    pose_tz double precision NOT NULL,
    -- Camera centre in the map frame (= the pose translation), for spatial queries.
    position       geometry(PointZ, 0) NOT NULL CHECK (ST_SRID(position) = 0),
    -- Pinhole intrinsics.
    fx double precision NOT NULL, fy double precision NOT NULL,
    cx double precision NOT NULL, cy double precision NOT NULL,
    width integer NOT NULL, height integer NOT NULL,
    -- OpenCV distortion (k1, k2, p1, p2, k3); NULL when absent.
    distortion     double precision[] CHECK (distortion IS NULL OR cardinality(distortion) = 5),
    feature_type   integer NOT NULL DEFAULT 0,
    keypoint_count integer NOT NULL DEFAULT 0,
    features       bytea NOT NULL DEFAULT '\x',
    global_descriptor real[] NOT NULL DEFAULT '{}',
    request_id     text,
    version        bigint NOT NULL DEFAULT 1,
    create_time    timestamptz NOT NULL DEFAULT now(),
    update_time    timestamptz NOT NULL DEFAULT now(),
    PRIMARY KEY (site_id, map_id, id),
    UNIQUE (site_id, map_id, request_id),
    FOREIGN KEY (site_id, map_id) REFERENCES maps (site_id, id) ON DELETE CASCADE
);
CREATE INDEX anchors_page ON anchors (site_id, map_id, create_time, id);
CREATE INDEX anchors_position ON anchors USING gist (position gist_geometry_ops_nd);

CREATE TABLE panoramas (
    site_id        text NOT NULL,
    map_id         text NOT NULL,
    id             text NOT NULL,
    -- T_pano^mr.
    pose_from_frame text NOT NULL,
    pose_to_frame   text NOT NULL,
    pose_qw double precision NOT NULL, pose_qx double precision NOT NULL,
    pose_qy double precision NOT NULL, pose_qz double precision NOT NULL,
    pose_tx double precision NOT NULL, pose_ty double precision NOT NULL,
    pose_tz double precision NOT NULL,
    position       geometry(PointZ, 0) NOT NULL CHECK (ST_SRID(position) = 0),
    width          integer NOT NULL DEFAULT 0,
    height         integer NOT NULL DEFAULT 0,
    image_asset    text NOT NULL DEFAULT '',
    inlier_count   integer NOT NULL DEFAULT 0,
    capture_time   timestamptz,
    request_id     text,
    version        bigint NOT NULL DEFAULT 1,
    create_time    timestamptz NOT NULL DEFAULT now(),
    update_time    timestamptz NOT NULL DEFAULT now(),
    PRIMARY KEY (site_id, map_id, id),
    UNIQUE (site_id, map_id, request_id),
    FOREIGN KEY (site_id, map_id) REFERENCES maps (site_id, id) ON DELETE CASCADE
);
CREATE INDEX panoramas_page ON panoramas (site_id, map_id, create_time, id);
CREATE INDEX panoramas_position ON panoramas USING gist (position gist_geometry_ops_nd);

CREATE TABLE inspections (
    site_id      text NOT NULL REFERENCES sites (id) ON DELETE CASCADE,
    id           text NOT NULL,
    structure_id text NOT NULL,
    map_id       text,
    display_name text NOT NULL DEFAULT '',
    description  text NOT NULL DEFAULT '',
    state        integer NOT NULL DEFAULT 0,
    start_time   timestamptz,
    end_time     timestamptz,
    request_id   text,
    version      bigint NOT NULL DEFAULT 1,
    create_time  timestamptz NOT NULL DEFAULT now(),
    update_time  timestamptz NOT NULL DEFAULT now(),
    PRIMARY KEY (site_id, id),
    UNIQUE (site_id, request_id),
    CONSTRAINT inspections_structure_fkey FOREIGN KEY (site_id, structure_id)
        REFERENCES structures (site_id, id) ON DELETE CASCADE,
    CONSTRAINT inspections_map_fkey FOREIGN KEY (site_id, map_id)
        REFERENCES maps (site_id, id) ON DELETE SET NULL (map_id)
);
CREATE INDEX inspections_page ON inspections (site_id, create_time, id);
CREATE INDEX inspections_structure ON inspections (site_id, structure_id);

CREATE TABLE annotations (
    site_id       text NOT NULL,
    inspection_id text NOT NULL,
    id            text NOT NULL,
    element_structure_id text,
    element_id    text,
    defect_type   integer NOT NULL DEFAULT 0,
    -- 'boundary' (PolygonZ), 'point' (PointZ), 'box' (PolyhedralSurfaceZ of the
    -- box's six faces; exact min/max in box_min/box_max) or NULL (no geometry).
    geometry_kind text CHECK (geometry_kind IN ('boundary', 'point', 'box')),
    geometry_frame text NOT NULL DEFAULT '',
    geometry      geometry(GeometryZ, 0) CHECK (geometry IS NULL OR ST_SRID(geometry) = 0),
    box_min       double precision[],
    box_max       double precision[],
    area_m2       double precision NOT NULL DEFAULT 0,
    length_m      double precision NOT NULL DEFAULT 0,
    max_width_mm  double precision NOT NULL DEFAULT 0,
    condition_state integer NOT NULL DEFAULT 0 CHECK (condition_state BETWEEN 0 AND 4),
    notes         text NOT NULL DEFAULT '',
    author        text NOT NULL DEFAULT '',
    request_id    text,
    version       bigint NOT NULL DEFAULT 1,
    create_time   timestamptz NOT NULL DEFAULT now(),
    update_time   timestamptz NOT NULL DEFAULT now(),
    PRIMARY KEY (site_id, inspection_id, id),
    UNIQUE (site_id, inspection_id, request_id),
    CHECK ((geometry IS NULL) = (geometry_kind IS NULL)),
    CHECK ((element_id IS NULL) = (element_structure_id IS NULL)),
    FOREIGN KEY (site_id, inspection_id) REFERENCES inspections (site_id, id) ON DELETE CASCADE,
    CONSTRAINT annotations_element_fkey FOREIGN KEY (site_id, element_structure_id, element_id)
        REFERENCES elements (site_id, structure_id, id) ON DELETE SET NULL (element_structure_id, element_id)
);
CREATE INDEX annotations_page ON annotations (site_id, inspection_id, create_time, id);
CREATE INDEX annotations_site_page ON annotations (site_id, create_time, inspection_id, id);
CREATE INDEX annotations_element ON annotations (site_id, element_structure_id, element_id);
CREATE INDEX annotations_geometry ON annotations USING gist (geometry gist_geometry_ops_nd);

CREATE TABLE alignments (
    site_id      text NOT NULL REFERENCES sites (id) ON DELETE CASCADE,
    id           text NOT NULL,
    map_id       text NOT NULL,
    device_id    text NOT NULL DEFAULT '',
    -- T_mq^mr.
    t_from_frame text NOT NULL, t_to_frame text NOT NULL,
    t_qw double precision NOT NULL, t_qx double precision NOT NULL,
    t_qy double precision NOT NULL, t_qz double precision NOT NULL,
    t_tx double precision NOT NULL, t_ty double precision NOT NULL, t_tz double precision NOT NULL,
    -- T_cq^mq (optional).
    q_from_frame text, q_to_frame text,
    q_qw double precision, q_qx double precision, q_qy double precision, q_qz double precision,
    q_tx double precision, q_ty double precision, q_tz double precision,
    inlier_count integer NOT NULL DEFAULT 0,
    reprojection_rms_px double precision NOT NULL DEFAULT 0,
    request_id   text,
    version      bigint NOT NULL DEFAULT 1,
    create_time  timestamptz NOT NULL DEFAULT now(),
    update_time  timestamptz NOT NULL DEFAULT now(),
    PRIMARY KEY (site_id, id),
    UNIQUE (site_id, request_id),
    CONSTRAINT alignments_map_fkey FOREIGN KEY (site_id, map_id)
        REFERENCES maps (site_id, id) ON DELETE CASCADE
);
CREATE INDEX alignments_page ON alignments (site_id, create_time, id);

-- Which anchors an alignment used, so "alignments that used anchor X" is a query.
CREATE TABLE alignment_observations (
    site_id      text NOT NULL,
    alignment_id text NOT NULL,
    ordinal      integer NOT NULL,
    anchor_map_id text NOT NULL,
    anchor_id    text NOT NULL,
    -- T_cq^cr.
    from_frame text NOT NULL, to_frame text NOT NULL,
    qw double precision NOT NULL, qx double precision NOT NULL,
    qy double precision NOT NULL, qz double precision NOT NULL,
    tx double precision NOT NULL, ty double precision NOT NULL, tz double precision NOT NULL,
    inlier_count integer NOT NULL DEFAULT 0,
    version      bigint NOT NULL DEFAULT 1,
    create_time  timestamptz NOT NULL DEFAULT now(),
    update_time  timestamptz NOT NULL DEFAULT now(),
    PRIMARY KEY (site_id, alignment_id, ordinal),
    FOREIGN KEY (site_id, alignment_id) REFERENCES alignments (site_id, id) ON DELETE CASCADE,
    CONSTRAINT alignment_observations_anchor_fkey FOREIGN KEY (site_id, anchor_map_id, anchor_id)
        REFERENCES anchors (site_id, map_id, id) ON DELETE CASCADE
);
CREATE INDEX alignment_observations_anchor ON alignment_observations (site_id, anchor_map_id, anchor_id);

-- Gateway access tokens (sim.v1.AdminService). Only the SHA-256 of the secret is kept.
CREATE TABLE api_tokens (
    id           text PRIMARY KEY,
    display_name text NOT NULL DEFAULT '',
    role         text NOT NULL CHECK (role IN ('inspector', 'remote-expert', 'robot', 'asset-manager', 'admin')),
    sites        text[] NOT NULL DEFAULT '{}',
    token_hash   text NOT NULL UNIQUE,
    version      bigint NOT NULL DEFAULT 1,
    create_time  timestamptz NOT NULL DEFAULT now(),
    update_time  timestamptz NOT NULL DEFAULT now()
);
CREATE INDEX api_tokens_page ON api_tokens (create_time, id);
