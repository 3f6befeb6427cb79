//! Repository tests against a real PostgreSQL + PostGIS (see `sim_store::testing`).

use sim_kit::Role;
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
    s.create_site("a", &NewSite::default(), Some("r")).await.expect("site");
    let again = s.create_site("b", &NewSite::default(), Some("r")).await.expect("retry");
    assert_eq!(again.id, "a");
    assert!(matches!(s.get_site("b").await, Err(Error::NotFound { .. })));
    for i in 0..7 {
        s.create_structure("a", &format!("st{i}"), &NewStructure::default(), Some(&format!("r{i}")))
            .await
            .expect("structure");
    }
    let dup = s.create_structure("a", "st0", &NewStructure::default(), None).await;
    assert!(matches!(dup, Err(Error::AlreadyExists { .. })), "{dup:?}");
    let mut ids = Vec::new();
    let mut req = PageRequest::new(3, "");
    loop {
        let p = s.list_structures("a", &req).await.expect("page");
        ids.extend(p.items.into_iter().map(|r| r.id));
        if p.next_page_token.is_empty() {
            break;
        }
        req = PageRequest::new(3, p.next_page_token);
    }
    assert_eq!(ids, (0..7).map(|i| format!("st{i}")).collect::<Vec<_>>());

    // Optimistic concurrency.
    let patch = SitePatch { display_name: Some("A".into()), ..Default::default() };
    let v2 = s.update_site("a", &patch, 1).await.expect("update");
    assert_eq!(v2.version, 2);
    assert!(matches!(s.update_site("a", &patch, 1).await, Err(Error::Conflict { current_version: 2 })));
    assert!(matches!(s.delete_site("a", 1).await, Err(Error::Conflict { current_version: 2 })));

    // Cascade.
    s.delete_site("a", 2).await.expect("delete");
    assert!(matches!(s.get_structure("a", "st0").await, Err(Error::NotFound { .. })));
    let left: i64 = sqlx::query_scalar("SELECT count(*) FROM structures").fetch_one(&s.pool).await.expect("count");
    assert_eq!(left, 0);

    db.drop_db().await.expect("drop");
}
