//! Repository tests against a real PostgreSQL + PostGIS (see `sim_store::testing`).

use sim_kit::Role;
use sim_kit::names::{SiteName, StructureName};
use sim_store::sites::{NewSite, SitePatch};
use sim_store::structures::NewStructure;
use sim_store::testing::TestDb;
use sim_store::{Error, PageRequest};

#[tokio::test]
async fn tokens_pagination_idempotency_conflict_cascade() {
    let db = TestDb::create().await.expect("test database");
    let s = &db.store;

    // Tokens: only the hash is stored; lookup by hash; list; delete.
    let (tok, secret) = s.create_token("robot 1", Role::Robot, &["site-a".to_string()]).await.expect("token");
    assert!(secret.starts_with("simt_"));
    let stored: String = sqlx::query_scalar("SELECT token_hash FROM api_tokens WHERE id = $1")
        .bind(&tok.id)
        .fetch_one(&s.pool)
        .await
        .expect("hash");
    assert_eq!(stored, sim_kit::principal::hash_token(&secret));
    assert_ne!(stored, secret);
    let found = s.find_token_by_hash(&sim_kit::principal::hash_token(&secret)).await.expect("find").expect("present");
    assert_eq!(found, tok);
    assert!(s.find_token_by_hash("nope").await.expect("find").is_none());
    s.create_token("admin", Role::Admin, &["*".to_string()]).await.expect("token");
    let page = s.list_tokens(&PageRequest::new(1, "")).await.expect("list");
    assert_eq!(page.items.len(), 1);
    let page2 = s.list_tokens(&PageRequest::new(1, page.next_page_token)).await.expect("list");
    assert_eq!(page2.items[0].display_name, "admin");
    s.delete_token(&tok.id).await.expect("delete");
    assert!(matches!(s.delete_token(&tok.id).await, Err(Error::NotFound { .. })));

    // Idempotent create and pagination (7 rows, pages of 3).
    let (a, b) = (SiteName::new("a").expect("name"), SiteName::new("b").expect("name"));
    s.create_site(&a, &NewSite::default(), Some("r")).await.expect("site");
    let again = s.create_site(&b, &NewSite::default(), Some("r")).await.expect("retry");
    assert_eq!(again.name, a);
    let missing = s.get_site(&b).await;
    assert!(matches!(&missing, Err(Error::NotFound { kind: "site", name }) if name == "sites/b"), "{missing:?}");
    let st = |i: i32| a.structure(format!("st{i}")).expect("name");
    for i in 0..7 {
        s.create_structure(&st(i), &NewStructure::default(), Some(&format!("r{i}"))).await.expect("structure");
    }
    let dup = s.create_structure(&st(0), &NewStructure::default(), None).await;
    assert!(matches!(dup, Err(Error::AlreadyExists { .. })), "{dup:?}");
    let mut ids = Vec::new();
    let mut req = PageRequest::new(3, "");
    loop {
        let p = s.list_structures(&a, &req).await.expect("page");
        ids.extend(p.items.into_iter().map(|r| r.name.structure().to_string()));
        if p.next_page_token.is_empty() {
            break;
        }
        req = PageRequest::new(3, p.next_page_token);
    }
    assert_eq!(ids, (0..7).map(|i| format!("st{i}")).collect::<Vec<_>>());

    // Optimistic concurrency.
    let patch = SitePatch { display_name: Some("A".into()), ..Default::default() };
    let v2 = s.update_site(&a, &patch, 1).await.expect("update");
    assert_eq!(v2.version, 2);
    assert!(matches!(s.update_site(&a, &patch, 1).await, Err(Error::Conflict { current_version: 2 })));
    assert!(matches!(s.delete_site(&a, 1).await, Err(Error::Conflict { current_version: 2 })));

    // Cascade.
    s.delete_site(&a, 2).await.expect("delete");
    assert!(matches!(s.get_structure(&st(0)).await, Err(Error::NotFound { .. })));
    let other: StructureName = b.structure("st0").expect("name");
    assert!(matches!(s.delete_structure(&other, 0).await, Err(Error::NotFound { .. })));
    let left: i64 = sqlx::query_scalar("SELECT count(*) FROM structures").fetch_one(&s.pool).await.expect("count");
    assert_eq!(left, 0);

    db.drop_db().await.expect("drop");
}

/// Poses are stored as `NamedTransform`s in the columns of the schema
/// (frames, w x y z, translation) and read back bit for bit; references to
/// another site are refused.
#[tokio::test]
async fn poses_round_trip_exactly_and_references_stay_in_their_site() {
    use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
    use sim_store::NamedTransform;
    use sim_store::alignments::{NewAlignment, ObservationRow};
    use sim_store::anchors::{NewAnchor, Pinhole};
    use sim_store::maps::NewMap;

    let db = TestDb::create().await.expect("test database");
    let s = &db.store;
    let site = SiteName::new("s").expect("name");
    s.create_site(&site, &NewSite::default(), None).await.expect("site");
    let map = site.map("m").expect("name");
    s.create_map(&map, &NewMap { frame: "m_r".into(), ..Default::default() }, None).await.expect("map");
    let q = UnitQuaternion::from_quaternion(Quaternion::new(0.3, -0.1, 0.7, 0.2));
    let pose = NamedTransform {
        from_frame: "c_r".into(),
        to_frame: "m_r".into(),
        iso: Isometry3::from_parts(Translation3::new(1.5, -2.25, 0.1), q),
    };
    let new = NewAnchor {
        pose: pose.clone(),
        camera: Pinhole { fx: 500.0, fy: 500.0, cx: 320.0, cy: 240.0, width: 640, height: 480, distortion: None },
        feature_type: 1,
        keypoint_count: 0,
        features: Vec::new(),
        global_descriptor: Vec::new(),
    };
    let anchor = map.anchor("a").expect("name");
    s.create_anchor(&anchor, &new, None).await.expect("anchor");
    let back = s.get_anchor(&anchor, false).await.expect("get");
    assert_eq!((back.name.clone(), back.pose.clone()), (anchor.clone(), pose.clone()));
    let cols: (f64, f64, f64, f64, f64) =
        sqlx::query_as("SELECT pose_qw, pose_qx, pose_qy, pose_qz, pose_tx FROM anchors WHERE id = 'a'")
            .fetch_one(&s.pool)
            .await
            .expect("columns");
    assert_eq!(cols, (q.w, q.i, q.j, q.k, 1.5));

    let alignment = NewAlignment {
        map: map.clone(),
        device_id: "d".into(),
        transform: NamedTransform { from_frame: "m_q".into(), ..pose.clone() },
        query_local_pose: None,
        observations: vec![ObservationRow { anchor: anchor.clone(), query_in_anchor: pose.clone(), inlier_count: 3 }],
        inlier_count: 3,
        reprojection_rms_px: 0.5,
    };
    let al = s.create_alignment(&site.alignment("al").expect("name"), &alignment, None).await.expect("alignment");
    assert_eq!((al.query_local_pose, &al.observations[0].query_in_anchor), (None, &pose));
    assert_eq!(al.observations[0].anchor, anchor);
    let elsewhere = SiteName::new("t").expect("name").alignment("al").expect("name");
    let refused = s.create_alignment(&elsewhere, &alignment, None).await;
    assert!(matches!(&refused, Err(Error::InvalidArgument(m)) if m.contains("must be in site")), "{refused:?}");

    db.drop_db().await.expect("drop");
}
