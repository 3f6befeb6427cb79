//! The Measure RPC end to end: the server on port 0, a client signing its
//! principal through an interceptor (as the gateway does), a mesh in the
//! request, and an in-memory map store receiving the annotation.

use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex};

use sim_client::Sign;
use sim_kit::CancellationToken;
use sim_kit::principal::{Principal, Role, Verifier};
use sim_proto::v1 as pb;
use sim_proto::v1::map_store_service_server::{MapStoreService, MapStoreServiceServer};
use sim_proto::v1::segmentation_service_client::SegmentationServiceClient;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;
use tonic::{Code, Request, Response, Status, Streaming};

const SECRET: &[u8] = b"segmentation-test-secret";

/// Only CreateAnnotation; it verifies the forwarded principal like the real store.
#[derive(Clone)]
struct FakeStore {
    verifier: Verifier,
    created: Arc<Mutex<Vec<(String, pb::CreateAnnotationRequest)>>>,
}

/// The rest of the trait, spelled as `async_trait` expands it (the attribute
/// does not see inside macro invocations).
macro_rules! unimplemented_rpcs {
    ($($method:ident: $req:ident => $resp:ident;)*) => {
        $(fn $method<'life0, 'async_trait>(
            &'life0 self,
            _r: Request<pb::$req>,
        ) -> Pin<Box<dyn Future<Output = Result<Response<pb::$resp>, Status>> + Send + 'async_trait>>
        where
            'life0: 'async_trait,
            Self: 'async_trait,
        {
            Box::pin(async { Err(Status::unimplemented(stringify!($method))) })
        })*
    };
}

#[tonic::async_trait]
impl MapStoreService for FakeStore {
    type DownloadMapAssetStream = futures::stream::Empty<Result<pb::DownloadMapAssetResponse, Status>>;
    type DownloadInspectionExportStream = futures::stream::Empty<Result<pb::DownloadInspectionExportResponse, Status>>;

    async fn create_annotation(
        &self,
        r: Request<pb::CreateAnnotationRequest>,
    ) -> Result<Response<pb::Annotation>, Status> {
        let p = self.verifier.principal(&r)?;
        let req = r.into_inner();
        let a = pb::Annotation {
            name: format!("{}/annotations/a1", req.parent),
            author: p.subject.clone(),
            version: 1,
            ..req.annotation.clone().unwrap_or_default()
        };
        self.created.lock().unwrap_or_else(|e| e.into_inner()).push((p.subject, req));
        Ok(Response::new(a))
    }
    async fn upload_map_asset(
        &self,
        _r: Request<Streaming<pb::UploadMapAssetRequest>>,
    ) -> Result<Response<pb::MapAsset>, Status> {
        Err(Status::unimplemented("upload"))
    }
    async fn download_map_asset(
        &self,
        _r: Request<pb::DownloadMapAssetRequest>,
    ) -> Result<Response<Self::DownloadMapAssetStream>, Status> {
        Err(Status::unimplemented("download"))
    }
    async fn download_inspection_export(
        &self,
        _r: Request<pb::DownloadInspectionExportRequest>,
    ) -> Result<Response<Self::DownloadInspectionExportStream>, Status> {
        Err(Status::unimplemented("export"))
    }
    unimplemented_rpcs! {
        create_site: CreateSiteRequest => Site; get_site: GetSiteRequest => Site;
        list_sites: ListSitesRequest => ListSitesResponse; update_site: UpdateSiteRequest => Site;
        delete_site: DeleteSiteRequest => DeleteSiteResponse; create_structure: CreateStructureRequest => Structure;
        get_structure: GetStructureRequest => Structure; list_structures: ListStructuresRequest => ListStructuresResponse;
        update_structure: UpdateStructureRequest => Structure; delete_structure: DeleteStructureRequest => DeleteStructureResponse;
        create_element: CreateElementRequest => Element; get_element: GetElementRequest => Element;
        list_elements: ListElementsRequest => ListElementsResponse; delete_element: DeleteElementRequest => DeleteElementResponse;
        create_map: CreateMapRequest => Map; get_map: GetMapRequest => Map; list_maps: ListMapsRequest => ListMapsResponse;
        update_map: UpdateMapRequest => Map; delete_map: DeleteMapRequest => DeleteMapResponse;
        create_anchor_record: CreateAnchorRecordRequest => Anchor; get_anchor: GetAnchorRequest => Anchor;
        list_anchors: ListAnchorsRequest => ListAnchorsResponse; update_anchor: UpdateAnchorRequest => Anchor;
        delete_anchor: DeleteAnchorRequest => DeleteAnchorResponse; create_panorama: CreatePanoramaRequest => Panorama;
        get_panorama: GetPanoramaRequest => Panorama; list_panoramas: ListPanoramasRequest => ListPanoramasResponse;
        delete_panorama: DeletePanoramaRequest => DeletePanoramaResponse; create_inspection: CreateInspectionRequest => Inspection;
        get_inspection: GetInspectionRequest => Inspection; list_inspections: ListInspectionsRequest => ListInspectionsResponse;
        update_inspection: UpdateInspectionRequest => Inspection; delete_inspection: DeleteInspectionRequest => DeleteInspectionResponse;
        get_annotation: GetAnnotationRequest => Annotation; list_annotations: ListAnnotationsRequest => ListAnnotationsResponse;
        update_annotation: UpdateAnnotationRequest => Annotation; delete_annotation: DeleteAnnotationRequest => DeleteAnnotationResponse;
        create_alignment: CreateAlignmentRequest => Alignment; get_alignment: GetAlignmentRequest => Alignment;
        list_alignments: ListAlignmentsRequest => ListAlignmentsResponse;
        get_inspection_changes: GetInspectionChangesRequest => InspectionChanges;
        get_element_history: GetElementHistoryRequest => ElementHistory;
    }
}

type Client = SegmentationServiceClient<InterceptedService<Channel, Sign>>;

struct Harness {
    channel: Channel,
    store: FakeStore,
    shutdown: CancellationToken,
}

impl Harness {
    async fn start() -> Harness {
        let shutdown = CancellationToken::new();
        let store = FakeStore { verifier: Verifier::new(SECRET.to_vec()), created: Arc::default() };
        let (l, store_addr) = sim_kit::server::bind("127.0.0.1:0").await.expect("bind store");
        let store_server = sim_kit::server::SimServer::new("fake-map-store", sim_kit::ServeOptions::default())
            .add_service(MapStoreServiceServer::new(store.clone()));
        tokio::spawn(store_server.serve(l, shutdown.clone()));

        let config = sim_segmentation::Config { map_store_url: format!("http://{store_addr}"), ..Default::default() };
        let (l, addr) = sim_kit::server::bind("127.0.0.1:0").await.expect("bind");
        let server = sim_segmentation::build(&config, Verifier::new(SECRET.to_vec()));
        tokio::spawn(server.serve(l, shutdown.clone()));
        let channel = tonic::transport::Endpoint::from_shared(format!("http://{addr}")).expect("url").connect_lazy();
        Harness { channel, store, shutdown }
    }

    fn client(&self, sites: &[&str]) -> Client {
        let p = Principal {
            subject: "tokens/t1".into(),
            role: Role::Inspector,
            sites: sites.iter().map(|s| s.to_string()).collect(),
            issued_at: 0,
        };
        SegmentationServiceClient::with_interceptor(self.channel.clone(), Sign::new(p, SECRET))
    }
}

/// A 4 m x 4 m wall at z = 2 in frame "m_q", the camera at the origin looking along +z.
fn request() -> pb::MeasureRequest {
    let pt = |x: f64, y: f64| pb::Point2 { x, y };
    pb::MeasureRequest {
        // 100 px at 2 m with f = 500 px is 0.4 m: area 0.16 m². Point2 (270.5, 190.5)
        // is the centre of pixel (270, 190), OpenCV pixel (270, 190): 50 px left of cx.
        boundary: Some(pb::Polygon2 {
            points: vec![pt(270.5, 190.5), pt(370.5, 190.5), pt(370.5, 290.5), pt(270.5, 290.5)],
        }),
        camera: Some(pb::PinholeIntrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: 320.0,
            cy: 240.0,
            width: 640,
            height: 480,
            distortion: None,
        }),
        camera_pose: Some(sim_kit::convert::rigid_to_pb("c_q", "m_q", &nalgebra::Isometry3::identity())),
        surface: Some(pb::measure_request::Surface::Mesh(pb::Mesh {
            frame: "m_q".into(),
            vertices: vec![-2.0, -2.0, 2.0, 2.0, -2.0, 2.0, 2.0, 2.0, 2.0, -2.0, 2.0, 2.0],
            indices: vec![0, 1, 2, 0, 2, 3],
        })),
        kind: pb::MeasureKind::Area as i32,
        ..Default::default()
    }
}

#[tokio::test]
async fn measure_over_grpc() {
    let h = Harness::start().await;
    let mut c = h.client(&["s1"]);
    let r = c.measure(request()).await.expect("measure").into_inner();
    assert!((r.area_m2 - 0.16).abs() < 1e-9, "{}", r.area_m2);
    assert!((r.perimeter_m - 1.6).abs() < 1e-9);
    assert!((r.working_distance_m - (4.0f64 + 0.04 + 0.04).sqrt()).abs() < 1e-9);
    assert!((r.gsd_mm_per_px - r.working_distance_m / 500.0 * 1e3).abs() < 1e-9);
    assert_eq!((r.rays_total, r.rays_missed), (4, 0));
    assert_eq!(r.surface_area_m2, None);
    let b = r.boundary.expect("boundary");
    assert_eq!(b.frame, "m_q");
    assert_eq!(b.exterior.expect("ring").points.len(), 4);
    let plane = r.plane.expect("plane");
    assert!((plane.normal.expect("n").z + 1.0).abs() < 1e-9 && (plane.offset + 2.0).abs() < 1e-9);
    assert!(r.annotation.is_none());
    h.shutdown.cancel();
}

#[tokio::test]
async fn typed_errors_over_grpc() {
    let h = Harness::start().await;
    let mut c = h.client(&["s1"]);
    // No principal: UNAUTHENTICATED.
    let mut anon = SegmentationServiceClient::with_interceptor(h.channel.clone(), Sign::anonymous());
    assert_eq!(anon.measure(request()).await.expect_err("anon").code(), Code::Unauthenticated);
    // The wall behind the camera: every ray misses.
    let mut r = request();
    if let Some(pb::measure_request::Surface::Mesh(m)) = &mut r.surface {
        for z in m.vertices.iter_mut().skip(2).step_by(3) {
            *z = -2.0;
        }
    }
    let e = c.measure(r).await.expect_err("all miss");
    assert_eq!(e.code(), Code::FailedPrecondition);
    assert!(e.message().contains("the surface does not cover the boundary"), "{}", e.message());
    // A stored map, but this fake store cannot serve GetMap: its status passes
    // through, prefixed (the real store is exercised in tests/tests/measure_map.rs).
    let mut r = request();
    r.surface = Some(pb::measure_request::Surface::Map("sites/s1/maps/m1".into()));
    let e = c.measure(r).await.expect_err("map");
    assert_eq!(e.code(), Code::Unimplemented);
    assert!(e.message().starts_with("map store: "), "{}", e.message());
    // Another site's map: PERMISSION_DENIED before anything else.
    let mut r = request();
    r.surface = Some(pb::measure_request::Surface::Map("sites/s2/maps/m1".into()));
    assert_eq!(c.measure(r).await.expect_err("site").code(), Code::PermissionDenied);
    // Mesh frame is not the pose's to_frame.
    let mut r = request();
    if let Some(pb::measure_request::Surface::Mesh(m)) = &mut r.surface {
        m.frame = "m_r".into();
    }
    assert_eq!(c.measure(r).await.expect_err("frame").code(), Code::InvalidArgument);
    // A crack without a mask.
    let mut r = request();
    r.kind = pb::MeasureKind::Crack as i32;
    assert_eq!(c.measure(r).await.expect_err("mask").code(), Code::InvalidArgument);
    h.shutdown.cancel();
}

#[tokio::test]
async fn measure_stores_the_annotation_as_the_caller() {
    let h = Harness::start().await;
    let mut c = h.client(&["s1"]);
    let mut r = request();
    r.annotation_parent = "sites/s1/inspections/i1".into();
    r.annotation =
        Some(pb::Annotation { notes: "spalling near bearing".into(), condition_state: 3, ..Default::default() });
    r.request_id = "req-42".into();
    let resp = c.measure(r).await.expect("measure").into_inner();
    let a = resp.annotation.expect("stored annotation");
    assert_eq!(a.name, "sites/s1/inspections/i1/annotations/a1");
    assert_eq!(a.author, "tokens/t1", "the caller's principal was forwarded");
    assert!((a.area_m2 - 0.16).abs() < 1e-9);
    assert_eq!((a.notes.as_str(), a.condition_state), ("spalling near bearing", 3));
    match a.geometry {
        Some(pb::annotation::Geometry::Boundary(p)) => {
            assert_eq!((p.frame.as_str(), p.exterior.map(|e| e.points.len())), ("m_q", Some(4)))
        }
        other => panic!("geometry {other:?}"),
    }
    let created = h.store.created.lock().unwrap_or_else(|e| e.into_inner()).clone();
    assert_eq!(created.len(), 1);
    assert_eq!((created[0].1.parent.as_str(), created[0].1.request_id.as_str()), ("sites/s1/inspections/i1", "req-42"));
    h.shutdown.cancel();
}

#[tokio::test]
async fn measure_casts_sub_pixel_boundaries_exactly() {
    let h = Harness::start().await;
    let mut c = h.client(&["s1"]);
    // Corners on the wall z = 2; OpenCV pixel u = cx + f x / z, sent as Point2 u + 0.5.
    let corners = [(-0.1234, -0.0987), (0.1111, -0.0987), (0.1111, 0.0765), (-0.1234, 0.0765)];
    let mut r = request();
    r.boundary = Some(pb::Polygon2 {
        points: corners
            .iter()
            .map(|&(x, y)| pb::Point2 { x: 320.0 + 500.0 * x / 2.0 + 0.5, y: 240.0 + 500.0 * y / 2.0 + 0.5 })
            .collect(),
    });
    let resp = c.measure(r).await.expect("measure").into_inner();
    let ring = resp.boundary.and_then(|b| b.exterior).expect("ring").points;
    for (p, &(x, y)) in ring.iter().zip(&corners) {
        let err = ((p.x - x).powi(2) + (p.y - y).powi(2) + (p.z - 2.0).powi(2)).sqrt();
        assert!(err < 1e-9, "{p:?} vs ({x}, {y}, 2): {err:.2e} m");
    }
    assert!(resp.flags.is_empty(), "{:?}: {}", resp.flags, resp.flag_detail);
    h.shutdown.cancel();
}

#[tokio::test]
async fn measure_flags_nonsense_and_withholds_the_annotation() {
    let h = Harness::start().await;
    let mut c = h.client(&["s1"]);
    let pt = |x: f64, y: f64| pb::Point2 { x, y };
    // A boundary over 90 % of a view filled by the wall: a spilled mask, not a defect.
    let mut r = request();
    r.boundary =
        Some(pb::Polygon2 { points: vec![pt(10.0, 10.0), pt(630.0, 10.0), pt(630.0, 470.0), pt(10.0, 470.0)] });
    r.annotation_parent = "sites/s1/inspections/i1".into();
    let resp = c.measure(r.clone()).await.expect("measure").into_inner();
    assert_eq!(resp.flags, vec![pb::MeasureFlag::CoversVisibleSurface as i32], "{}", resp.flag_detail);
    assert!(resp.flag_detail.contains("of the surface visible"), "{}", resp.flag_detail);
    assert!(resp.annotation_withheld && resp.annotation.is_none());
    assert!(h.store.created.lock().unwrap_or_else(|e| e.into_inner()).is_empty(), "nothing stored");
    // The caller insists: stored, still flagged.
    r.store_flagged = true;
    let resp = c.measure(r).await.expect("measure").into_inner();
    assert!(!resp.annotation_withheld && resp.annotation.is_some());
    assert_eq!(resp.flags, vec![pb::MeasureFlag::CoversVisibleSurface as i32]);
    assert_eq!(h.store.created.lock().unwrap_or_else(|e| e.into_inner()).len(), 1);
    // A boundary across a 1 m step (wall z = 2 left of x = 0, z = 3 right of it): not one surface.
    let mut r = request();
    r.surface = Some(pb::measure_request::Surface::Mesh(pb::Mesh {
        frame: "m_q".into(),
        vertices: vec![
            -2.0, -2.0, 2.0, 0.0, -2.0, 2.0, 0.0, 2.0, 2.0, -2.0, 2.0, 2.0, // left, z = 2
            0.0, -2.0, 3.0, 3.0, -2.0, 3.0, 3.0, 2.0, 3.0, 0.0, 2.0, 3.0, // right, z = 3
        ],
        indices: vec![0, 1, 2, 0, 2, 3, 4, 5, 6, 4, 6, 7],
    }));
    // The square's edges sampled every 10 px, so the step shows in the boundary.
    let mut ring = Vec::new();
    for k in 0..10 {
        ring.push(pt(270.5 + 10.0 * f64::from(k), 190.5));
    }
    for k in 0..10 {
        ring.push(pt(370.5, 190.5 + 10.0 * f64::from(k)));
    }
    for k in 0..10 {
        ring.push(pt(370.5 - 10.0 * f64::from(k), 290.5));
    }
    for k in 0..10 {
        ring.push(pt(270.5, 290.5 - 10.0 * f64::from(k)));
    }
    r.boundary = Some(pb::Polygon2 { points: ring });
    let resp = c.measure(r).await.expect("measure").into_inner();
    assert!(resp.flags.contains(&(pb::MeasureFlag::NotOneSurface as i32)), "{:?} {}", resp.flags, resp.flag_detail);
    // The plain 0.16 m² square is not flagged.
    let resp = c.measure(request()).await.expect("measure").into_inner();
    assert!(resp.flags.is_empty() && resp.flag_detail.is_empty(), "{:?} {}", resp.flags, resp.flag_detail);
    h.shutdown.cancel();
}
