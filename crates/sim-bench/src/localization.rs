//! `sim-bench localization` (not built yet).

/// Arguments of `sim-bench localization`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Extra arguments.
    #[arg(trailing_var_arg = true)]
    pub rest: Vec<String>,
}

pub async fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("sim-bench localization is not built yet")
}
