//! gRPC surface of the segmentation service.

use sim_kit::principal::Verifier;
use sim_proto::v1 as pb;
use sim_proto::v1::segmentation_service_server::SegmentationService;
use tonic::{Request, Response, Status};

use crate::validate;
use crate::Error;

/// The segmentation service.
#[derive(Debug, Clone)]
pub struct Segmentation {
    verifier: Verifier,
    max_bytes: usize,
}

impl Segmentation {
    pub fn new(verifier: Verifier, max_bytes: usize) -> Self {
        Self { verifier, max_bytes }
    }
}

#[tonic::async_trait]
impl SegmentationService for Segmentation {
    #[tracing::instrument(name = "segmentation.segment.run", skip_all)]
    async fn segment(&self, req: Request<pb::SegmentRequest>) -> Result<Response<pb::SegmentResponse>, Status> {
        self.verifier.principal(&req)?;
        validate::segment(req.get_ref(), self.max_bytes)?;
        Err(Error::Unimplemented("seeded interactive segmentation").into())
    }

    #[tracing::instrument(name = "segmentation.measure.run", skip_all)]
    async fn measure(&self, req: Request<pb::MeasureRequest>) -> Result<Response<pb::MeasureResponse>, Status> {
        let p = self.verifier.principal(&req)?;
        if let Some(site) = validate::measure(req.get_ref())? {
            p.require_site(&site)?;
        }
        Err(Error::Unimplemented("ray-cast measurement (Algorithm 1, Eq. 3.1-3.5)").into())
    }
}
