//! `sim-bench session` (not built yet).

/// Arguments of `sim-bench session`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Extra arguments.
    #[arg(trailing_var_arg = true)]
    pub rest: Vec<String>,
}

pub async fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("sim-bench session is not built yet")
}
