//! What each command does: one call (or all pages of a List), then a table
//! or `--json`.

use std::path::PathBuf;

use futures::StreamExt;
use sim_proto::v1 as pb;
use tokio::io::AsyncWriteExt;

use crate::cli::*;
use crate::client::{Clients, connect};
use crate::exit::CliError;
use crate::json;
use crate::table::{num, print, short};

/// Most pages a List reads.
const MAX_PAGES: usize = 10_000;

pub async fn run(args: Cli) -> Result<(), CliError> {
    let settings = crate::config::resolve(args.endpoint, args.token, args.config).map_err(CliError::Usage)?;
    let mut c = connect(&settings).await?;
    let j = args.json;
    match args.command {
        Command::Whoami => {
            let w = c.admin.who_am_i(pb::WhoAmIRequest {}).await?.into_inner();
            if j {
                json::print(&serde_json::json!({"subject": w.subject, "role": json::role(w.role), "sites": w.sites}));
            } else {
                println!("{} ({}) sites: {}", w.subject, json::role(w.role), w.sites.join(","));
            }
        }
        Command::Sites(cmd) => sites(&mut c, cmd, j).await?,
        Command::Structures(cmd) => structures(&mut c, cmd, j).await?,
        Command::Maps(cmd) => maps(&mut c, cmd, j).await?,
        Command::Inspections(cmd) => inspections(&mut c, cmd, j).await?,
        Command::Annotations(AnnotationsCmd::List(a)) => list_annotations(&mut c, a, j).await?,
        Command::Annotations(AnnotationsCmd::Get { name }) => {
            let a = c.map_store.get_annotation(pb::GetAnnotationRequest { name }).await?.into_inner();
            if j { json::print(&json::annotation(&a)) } else { annotation_table(&[a]) }
        }
        Command::Annotations(AnnotationsCmd::Create(a)) => {
            let a = create_annotation(&mut c, a).await?;
            if j { json::print(&json::annotation(&a)) } else { annotation_table(&[a]) }
        }
        Command::Compare(a) => compare(&mut c, a, j).await?,
        Command::History { element } => history(&mut c, element, j).await?,
        Command::Export(a) => export(&mut c, a, j).await?,
        Command::Tokens(cmd) => tokens(&mut c, cmd, j).await?,
    }
    Ok(())
}

fn time(t: Option<&prost_types::Timestamp>) -> String {
    json::time(t).as_str().unwrap_or("").to_string()
}

fn parse_time(field: &str, s: &str) -> Result<prost_types::Timestamp, CliError> {
    let t = chrono::DateTime::parse_from_rfc3339(s)
        .map_err(|e| CliError::Usage(format!("{field}: {s:?} is not an RFC 3339 time ({e})")))?;
    Ok(prost_types::Timestamp { seconds: t.timestamp(), nanos: i32::try_from(t.timestamp_subsec_nanos()).unwrap_or(0) })
}

fn floats(field: &str, s: &str, n: usize) -> Result<Vec<f64>, CliError> {
    let v: Result<Vec<f64>, _> = s.split(',').map(|x| x.trim().parse::<f64>()).collect();
    match v {
        Ok(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(v),
        _ => Err(CliError::Usage(format!("{field}: expected {n} comma-separated numbers, got {s:?}"))),
    }
}

/// Reads every page of a List call.
macro_rules! all_pages {
    ($client:expr, $method:ident, $req:expr, $items:ident, $limit:expr) => {{
        let mut req = $req;
        let mut out = Vec::new();
        for _ in 0..MAX_PAGES {
            let resp = $client.$method(req.clone()).await?.into_inner();
            out.extend(resp.$items);
            if resp.next_page_token.is_empty() || out.len() >= $limit {
                break;
            }
            req.page_token = resp.next_page_token;
        }
        out.truncate($limit);
        out
    }};
}

async fn sites(c: &mut Clients, cmd: SitesCmd, j: bool) -> Result<(), CliError> {
    let m = &mut c.map_store;
    let out = match cmd {
        SitesCmd::List => {
            all_pages!(m, list_sites, pb::ListSitesRequest { page_size: 1000, ..Default::default() }, sites, usize::MAX)
        }
        SitesCmd::Get { name } => vec![m.get_site(pb::GetSiteRequest { name }).await?.into_inner()],
        SitesCmd::Create { id, display_name, location } => {
            let location = match location {
                Some(l) => {
                    let v = floats("--location", &l, 2)?;
                    Some(pb::LatLng { latitude: v[0], longitude: v[1] })
                }
                None => None,
            };
            let site = pb::Site { display_name, location, ..Default::default() };
            let req = pb::CreateSiteRequest { site: Some(site), site_id: id, request_id: String::new() };
            vec![m.create_site(req).await?.into_inner()]
        }
    };
    if j {
        json::print(&serde_json::Value::Array(out.iter().map(json::site).collect()));
    } else {
        let rows = out
            .iter()
            .map(|s| vec![s.name.clone(), s.display_name.clone(), time(s.create_time.as_ref())])
            .collect::<Vec<_>>();
        print(&["NAME", "DISPLAY NAME", "CREATED"], &rows);
    }
    Ok(())
}

async fn structures(c: &mut Clients, cmd: StructuresCmd, j: bool) -> Result<(), CliError> {
    let m = &mut c.map_store;
    let elements = match cmd {
        StructuresCmd::Elements { structure } => {
            let req = pb::ListElementsRequest { parent: structure, page_size: 1000, ..Default::default() };
            all_pages!(m, list_elements, req, elements, usize::MAX)
        }
        StructuresCmd::AddElement { structure, id, element_type } => {
            let e = pb::Element { element_type, ..Default::default() };
            let req = pb::CreateElementRequest {
                parent: structure,
                element: Some(e),
                element_id: id,
                request_id: String::new(),
            };
            vec![m.create_element(req).await?.into_inner()]
        }
        StructuresCmd::List { site } => {
            let req = pb::ListStructuresRequest { parent: site, page_size: 1000, ..Default::default() };
            let out = all_pages!(m, list_structures, req, structures, usize::MAX);
            structure_out(&out, j);
            return Ok(());
        }
        StructuresCmd::Create { site, id, display_name, structure_type } => {
            let s = pb::Structure { display_name, structure_type, ..Default::default() };
            let req = pb::CreateStructureRequest {
                parent: site,
                structure: Some(s),
                structure_id: id,
                request_id: String::new(),
            };
            structure_out(&[m.create_structure(req).await?.into_inner()], j);
            return Ok(());
        }
    };
    if j {
        json::print(&serde_json::Value::Array(elements.iter().map(json::element).collect()));
    } else {
        let rows = elements.iter().map(|e| vec![e.name.clone(), e.element_type.clone()]).collect::<Vec<_>>();
        print(&["NAME", "TYPE"], &rows);
    }
    Ok(())
}

fn structure_out(out: &[pb::Structure], j: bool) {
    if j {
        json::print(&serde_json::Value::Array(out.iter().map(json::structure).collect()));
    } else {
        let rows = out
            .iter()
            .map(|s| vec![s.name.clone(), s.structure_type.clone(), s.display_name.clone()])
            .collect::<Vec<_>>();
        print(&["NAME", "TYPE", "DISPLAY NAME"], &rows);
    }
}

async fn maps(c: &mut Clients, cmd: MapsCmd, j: bool) -> Result<(), CliError> {
    let m = &mut c.map_store;
    let out = match cmd {
        MapsCmd::List { site } => {
            let req = pb::ListMapsRequest { parent: site, page_size: 1000, ..Default::default() };
            all_pages!(m, list_maps, req, maps, usize::MAX)
        }
        MapsCmd::Get { name } => vec![m.get_map(pb::GetMapRequest { name }).await?.into_inner()],
        MapsCmd::Create { site, id, frame, kind, display_name } => {
            let kind = match kind {
                MapKindArg::PointCloud => pb::MapKind::PointCloud,
                MapKindArg::Mesh => pb::MapKind::Mesh,
            };
            let map = pb::Map { frame, kind: kind as i32, display_name, ..Default::default() };
            let req = pb::CreateMapRequest { parent: site, map: Some(map), map_id: id, request_id: String::new() };
            vec![m.create_map(req).await?.into_inner()]
        }
        MapsCmd::Upload { map, file, asset_id, media_type, quiet } => {
            let (a, sent) = crate::upload::upload(m, &map, &file, asset_id, media_type, quiet || j).await?;
            if j {
                json::print(
                    &serde_json::json!({"name": a.name, "size_bytes": a.size_bytes, "sha256": a.sha256, "sent": sent}),
                );
            } else {
                let how = if sent { "uploaded" } else { "already stored" };
                println!("{how} {} ({} bytes, sha256 {})", a.name, a.size_bytes, a.sha256);
            }
            return Ok(());
        }
        MapsCmd::Download { asset, output } => {
            let mut s = m.download_map_asset(pb::DownloadMapAssetRequest { name: asset }).await?.into_inner();
            let n = write_stream(&output, async || s.next().await.map(|r| r.map(|m| m.chunk))).await?;
            if !j {
                println!("wrote {} ({n} bytes)", output.display());
            }
            return Ok(());
        }
    };
    if j {
        json::print(&serde_json::Value::Array(out.iter().map(json::map).collect()));
    } else {
        let rows = out
            .iter()
            .map(|m| {
                let assets =
                    m.assets.iter().map(|a| format!("{} ({} B)", short(&a.name), a.size_bytes)).collect::<Vec<_>>();
                vec![
                    m.name.clone(),
                    m.frame.clone(),
                    if m.georeference.is_some() { "yes".into() } else { "no".into() },
                    assets.join(", "),
                ]
            })
            .collect::<Vec<_>>();
        print(&["NAME", "FRAME", "GEOREFERENCED", "ASSETS"], &rows);
    }
    Ok(())
}

/// Writes chunks from `next` into `path` (via a temporary file, renamed at
/// the end, so a failed download leaves no partial file).
async fn write_stream<F>(path: &PathBuf, mut next: F) -> Result<u64, CliError>
where
    F: AsyncFnMut() -> Option<Result<Vec<u8>, tonic::Status>>,
{
    let tmp = path.with_extension("part");
    let mut f = tokio::fs::File::create(&tmp).await.map_err(|e| CliError::Local(format!("{}: {e}", tmp.display())))?;
    let mut n = 0u64;
    while let Some(chunk) = next().await {
        let chunk = match chunk {
            Ok(c) => c,
            Err(s) => {
                drop(f);
                let _ = tokio::fs::remove_file(&tmp).await;
                return Err(s.into());
            }
        };
        n += chunk.len() as u64;
        f.write_all(&chunk).await?;
    }
    f.flush().await?;
    drop(f);
    tokio::fs::rename(&tmp, path).await?;
    Ok(n)
}

async fn inspections(c: &mut Clients, cmd: InspectionsCmd, j: bool) -> Result<(), CliError> {
    let m = &mut c.map_store;
    let out = match cmd {
        InspectionsCmd::List { site, structure } => {
            let req = pb::ListInspectionsRequest {
                parent: site,
                structure: structure.unwrap_or_default(),
                page_size: 1000,
                ..Default::default()
            };
            all_pages!(m, list_inspections, req, inspections, usize::MAX)
        }
        InspectionsCmd::Get { name } => vec![m.get_inspection(pb::GetInspectionRequest { name }).await?.into_inner()],
        InspectionsCmd::Create { site, id, structure, map, display_name, start } => {
            let start_time = start.map(|s| parse_time("--start", &s)).transpose()?;
            let i = pb::Inspection {
                structure,
                map: map.unwrap_or_default(),
                display_name,
                start_time,
                ..Default::default()
            };
            let req = pb::CreateInspectionRequest {
                parent: site,
                inspection: Some(i),
                inspection_id: id,
                request_id: String::new(),
            };
            vec![m.create_inspection(req).await?.into_inner()]
        }
    };
    if j {
        json::print(&serde_json::Value::Array(out.iter().map(json::inspection).collect()));
    } else {
        let rows = out
            .iter()
            .map(|i| vec![i.name.clone(), short(&i.structure), time(i.start_time.as_ref()), i.display_name.clone()])
            .collect::<Vec<_>>();
        print(&["NAME", "STRUCTURE", "STARTED", "DISPLAY NAME"], &rows);
    }
    Ok(())
}

fn defect_type(s: &str) -> Result<i32, CliError> {
    let name = format!("DEFECT_TYPE_{}", s.trim().to_ascii_uppercase().replace('-', "_"));
    match pb::DefectType::from_str_name(&name) {
        Some(t) if t != pb::DefectType::Unspecified => Ok(t as i32),
        _ => Err(CliError::Usage(format!("--type: unknown defect type {s:?}"))),
    }
}

async fn list_annotations(c: &mut Clients, a: ListAnnotationsArgs, j: bool) -> Result<(), CliError> {
    let defect_types = a.types.iter().map(|t| defect_type(t)).collect::<Result<Vec<_>, _>>()?;
    let create_time_range = match (&a.created_after, &a.created_before) {
        (None, None) => None,
        (from, until) => Some(pb::TimeRange {
            start_time: from.as_deref().map(|s| parse_time("--created-after", s)).transpose()?,
            end_time: until.as_deref().map(|s| parse_time("--created-before", s)).transpose()?,
        }),
    };
    let within_radius = match (&a.near, a.radius) {
        (Some(n), Some(r)) => {
            let v = floats("--near", n, 3)?;
            Some(pb::RadiusFilter { center: Some(pb::Vector3 { x: v[0], y: v[1], z: v[2] }), radius_m: r })
        }
        _ => None,
    };
    let within_box = match &a.within_box {
        Some(b) => {
            let v = floats("--box", b, 6)?;
            Some(pb::Box3 {
                frame: a.frame.clone(),
                min: Some(pb::Vector3 { x: v[0], y: v[1], z: v[2] }),
                max: Some(pb::Vector3 { x: v[3], y: v[4], z: v[5] }),
            })
        }
        None => None,
    };
    let req = pb::ListAnnotationsRequest {
        parent: a.parent,
        page_size: 1000,
        page_token: String::new(),
        structure: a.structure.unwrap_or_default(),
        element: a.element.unwrap_or_default(),
        defect_types,
        create_time_range,
        within_radius,
        within_box,
    };
    let m = &mut c.map_store;
    let out = all_pages!(m, list_annotations, req, annotations, a.limit.unwrap_or(usize::MAX));
    if j {
        json::print(&serde_json::Value::Array(out.iter().map(json::annotation).collect()));
    } else {
        annotation_table(&out);
    }
    Ok(())
}

async fn create_annotation(c: &mut Clients, a: CreateAnnotationArgs) -> Result<pb::Annotation, CliError> {
    use pb::annotation::Geometry;
    let geometry = match (&a.point, &a.boundary) {
        (Some(p), _) => {
            let v = floats("--point", p, 3)?;
            Some(Geometry::Point(pb::Vector3 { x: v[0], y: v[1], z: v[2] }))
        }
        (None, Some(b)) => {
            let points = b
                .split(';')
                .map(|p| floats("--boundary", p, 3).map(|v| pb::Vector3 { x: v[0], y: v[1], z: v[2] }))
                .collect::<Result<Vec<_>, _>>()?;
            Some(Geometry::Boundary(pb::Polygon3 {
                frame: a.frame.clone(),
                exterior: Some(pb::Ring3 { points }),
                holes: vec![],
            }))
        }
        (None, None) => None,
    };
    let ann = pb::Annotation {
        element: a.element.unwrap_or_default(),
        defect_type: defect_type(&a.defect_type)?,
        geometry,
        area_m2: a.area,
        length_m: a.length,
        max_width_mm: a.width_mm,
        condition_state: a.cs,
        notes: a.notes,
        ..Default::default()
    };
    let req = pb::CreateAnnotationRequest {
        parent: a.inspection,
        annotation: Some(ann),
        annotation_id: a.id.unwrap_or_default(),
        request_id: String::new(),
    };
    Ok(c.map_store.create_annotation(req).await?.into_inner())
}

fn annotation_table(out: &[pb::Annotation]) {
    let rows = out
        .iter()
        .map(|a| {
            vec![
                a.name.clone(),
                json::defect(a.defect_type),
                short(&a.element),
                a.condition_state.to_string(),
                num(a.area_m2),
                num(a.length_m),
                num(a.max_width_mm),
                time(a.create_time.as_ref()),
            ]
        })
        .collect::<Vec<_>>();
    print(&["NAME", "TYPE", "ELEMENT", "CS", "AREA_M2", "LENGTH_M", "WIDTH_MM", "CREATED"], &rows);
}

async fn compare(c: &mut Clients, a: CompareArgs, j: bool) -> Result<(), CliError> {
    let t = pb::ChangeThresholds {
        max_distance_m: a.max_distance.unwrap_or(0.0),
        min_overlap: a.min_overlap.unwrap_or(0.0),
        size_tolerance: a.size_tolerance.unwrap_or(0.0),
    };
    let req = pb::GetInspectionChangesRequest {
        inspection: a.inspection,
        baseline: a.baseline.unwrap_or_default(),
        thresholds: Some(t),
    };
    let r = c.map_store.get_inspection_changes(req).await?.into_inner();
    if j {
        json::print(&json::changes(&r));
        return Ok(());
    }
    println!(
        "{} since {}: {} new, {} grown, {} shrunk, {} unchanged, {} no longer seen",
        r.inspection, r.baseline, r.new_count, r.grown_count, r.shrunk_count, r.unchanged_count, r.no_longer_seen_count
    );
    let rows = r
        .changes
        .iter()
        .filter(|d| a.all || d.kind() != pb::ChangeKind::Unchanged)
        .map(|d| {
            let (b, n) = (d.baseline.unwrap_or_default(), d.current.unwrap_or_default());
            vec![
                json::change(d.kind),
                json::defect(d.defect_type),
                short(&d.element),
                short(&d.baseline_annotation),
                short(&d.annotation),
                format!("{} -> {}", num(b.area_m2), num(n.area_m2)),
                format!("{} -> {}", num(b.length_m), num(n.length_m)),
                format!("{} -> {}", b.condition_state, n.condition_state),
            ]
        })
        .collect::<Vec<_>>();
    print(&["CHANGE", "TYPE", "ELEMENT", "WAS", "NOW", "AREA_M2", "LENGTH_M", "CS"], &rows);
    Ok(())
}

async fn history(c: &mut Clients, element: String, j: bool) -> Result<(), CliError> {
    let h = c.map_store.get_element_history(pb::GetElementHistoryRequest { element }).await?.into_inner();
    if j {
        json::print(&json::history(&h));
        return Ok(());
    }
    let rows = h
        .inspections
        .iter()
        .map(|i| {
            vec![
                short(&i.inspection),
                time(i.start_time.as_ref()),
                i.defect_count.to_string(),
                i.worst_condition_state.to_string(),
                num(i.total_area_m2),
                num(i.total_length_m),
                num(i.max_width_mm),
            ]
        })
        .collect::<Vec<_>>();
    print(&["INSPECTION", "STARTED", "DEFECTS", "WORST_CS", "AREA_M2", "LENGTH_M", "MAX_WIDTH_MM"], &rows);
    Ok(())
}

async fn export(c: &mut Clients, a: ExportArgs, j: bool) -> Result<(), CliError> {
    let format = match a.format {
        FormatArg::Geojson => pb::ExportFormat::Geojson,
        FormatArg::Csv => pb::ExportFormat::CsvDefects,
        FormatArg::ConditionCsv => pb::ExportFormat::CsvCondition,
        FormatArg::Bcf => pb::ExportFormat::Bcf,
        FormatArg::Html => pb::ExportFormat::Html,
    };
    let req = pb::DownloadInspectionExportRequest { inspection: a.inspection, format: format as i32 };
    let mut s = c.map_store.download_inspection_export(req).await?.into_inner();
    // The first message names the file.
    let first = match s.next().await {
        Some(m) => m?,
        None => return Err(CliError::Local("the server sent no data".into())),
    };
    let path = a.output.unwrap_or_else(|| PathBuf::from(&first.file_name));
    let mut head = Some(first.chunk);
    let n = write_stream(&path, async || match head.take() {
        Some(c) => Some(Ok(c)),
        None => s.next().await.map(|r| r.map(|m| m.chunk)),
    })
    .await?;
    if j {
        json::print(
            &serde_json::json!({"file": path.display().to_string(), "bytes": n, "media_type": first.media_type}),
        );
    } else {
        println!("wrote {} ({n} bytes, {})", path.display(), first.media_type);
    }
    Ok(())
}

async fn tokens(c: &mut Clients, cmd: TokensCmd, j: bool) -> Result<(), CliError> {
    let a = &mut c.admin;
    match cmd {
        TokensCmd::List => {
            let out = all_pages!(
                a,
                list_tokens,
                pb::ListTokensRequest { page_size: 1000, ..Default::default() },
                tokens,
                usize::MAX
            );
            if j {
                json::print(&serde_json::Value::Array(out.iter().map(json::token).collect()));
            } else {
                let rows = out
                    .iter()
                    .map(|t| vec![t.name.clone(), json::role(t.role), t.sites.join(","), t.display_name.clone()])
                    .collect::<Vec<_>>();
                print(&["NAME", "ROLE", "SITES", "DISPLAY NAME"], &rows);
            }
        }
        TokensCmd::Create { role, sites, display_name } => {
            let role = match role {
                RoleArg::Inspector => pb::Role::Inspector,
                RoleArg::RemoteExpert => pb::Role::RemoteExpert,
                RoleArg::Robot => pb::Role::Robot,
                RoleArg::AssetManager => pb::Role::AssetManager,
                RoleArg::Admin => pb::Role::Admin,
            };
            let token = pb::Token { display_name, role: role as i32, sites, ..Default::default() };
            let r = a.create_token(pb::CreateTokenRequest { token: Some(token) }).await?.into_inner();
            let t = r.token.unwrap_or_default();
            if j {
                let mut v = json::token(&t);
                v["secret"] = serde_json::Value::String(r.secret);
                json::print(&v);
            } else {
                println!("{} ({})\nsecret: {}\n(shown once; store it now)", t.name, json::role(t.role), r.secret);
            }
        }
        TokensCmd::Delete { name } => {
            a.delete_token(pb::DeleteTokenRequest { name: name.clone() }).await?;
            if j {
                json::print(&serde_json::json!({"deleted": name}));
            } else {
                println!("deleted {name}");
            }
        }
    }
    Ok(())
}
