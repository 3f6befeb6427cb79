//! gRPC surface of the localization service.

use sim_kit::principal::Verifier;
use sim_proto::v1 as pb;
use sim_proto::v1::localization_service_server::LocalizationService;
use tonic::{Request, Response, Status};

use crate::validate;
use crate::Error;

/// The localization service.
#[derive(Debug, Clone)]
pub struct Localization {
    verifier: Verifier,
    max_bytes: usize,
}

impl Localization {
    pub fn new(verifier: Verifier, max_bytes: usize) -> Self {
        Self { verifier, max_bytes }
    }
}

#[tonic::async_trait]
impl LocalizationService for Localization {
    #[tracing::instrument(name = "localization.anchor.create", skip_all)]
    async fn create_anchor(&self, req: Request<pb::CreateAnchorRequest>) -> Result<Response<pb::Anchor>, Status> {
        let p = self.verifier.principal(&req)?;
        let site = validate::create_anchor(req.get_ref(), self.max_bytes)?;
        p.require_site(&site)?;
        Err(Error::Unimplemented("anchor creation from images (feature extraction + 3D points)").into())
    }

    #[tracing::instrument(name = "localization.anchor.batch_create", skip_all)]
    async fn batch_create_anchors(
        &self,
        req: Request<pb::BatchCreateAnchorsRequest>,
    ) -> Result<Response<pb::BatchCreateAnchorsResponse>, Status> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let (site, _) = validate::map_name("parent", &r.parent)?;
        p.require_site(&site)?;
        if r.frames.is_empty() {
            return Err(Status::invalid_argument("frames: at least one frame is required"));
        }
        Err(Error::Unimplemented("batch anchor creation from a mapping run").into())
    }

    #[tracing::instrument(name = "localization.ssl.localize", skip_all)]
    async fn localize(&self, req: Request<pb::LocalizeRequest>) -> Result<Response<pb::LocalizeResponse>, Status> {
        let p = self.verifier.principal(&req)?;
        let site = validate::localize(req.get_ref(), self.max_bytes)?;
        p.require_site(&site)?;
        Err(Error::Unimplemented("single-shot localization (SSL, Eq. 4.3)").into())
    }

    #[tracing::instrument(name = "localization.msl.localize_rig", skip_all)]
    async fn localize_rig(&self, req: Request<pb::LocalizeRigRequest>) -> Result<Response<pb::LocalizeResponse>, Status> {
        let p = self.verifier.principal(&req)?;
        let site = validate::localize_rig(req.get_ref(), self.max_bytes)?;
        p.require_site(&site)?;
        Err(Error::Unimplemented("multi-shot rig localization (MSL, Eq. 5.3)").into())
    }

    #[tracing::instrument(name = "localization.msl.localize_panorama", skip_all)]
    async fn localize_panorama(
        &self,
        req: Request<pb::LocalizePanoramaRequest>,
    ) -> Result<Response<pb::LocalizePanoramaResponse>, Status> {
        let p = self.verifier.principal(&req)?;
        let site = validate::localize_panorama(req.get_ref(), self.max_bytes)?;
        p.require_site(&site)?;
        Err(Error::Unimplemented("panorama localization (cubemap MSL, §5.3.1)").into())
    }

    #[tracing::instrument(name = "localization.anchor.update_reference_poses", skip_all)]
    async fn update_reference_poses(
        &self,
        req: Request<pb::UpdateReferencePosesRequest>,
    ) -> Result<Response<pb::UpdateReferencePosesResponse>, Status> {
        let p = self.verifier.principal(&req)?;
        let site = validate::update_reference_poses(req.get_ref())?;
        p.require_site(&site)?;
        Err(Error::Unimplemented("alignment recomputation after loop closure (§4.3)").into())
    }
}
