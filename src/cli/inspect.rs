//! `snowkey inspect`.

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Remaining arguments (placeholder until this command lands).
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub rest: Vec<String>,
}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`snowkey inspect` is not available in this build yet")
}
