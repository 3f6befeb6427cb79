//! `sim-bench segmentation` (not built yet).

/// Arguments of `sim-bench segmentation`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Extra arguments.
    #[arg(trailing_var_arg = true)]
    pub rest: Vec<String>,
}

pub async fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("sim-bench segmentation is not built yet")
}
