//! The man pages and shell completions, generated from the clap definitions the binary
//! parses with, so they cannot drift from it. `deploy/generate-assets` runs these at
//! packaging time; the .debs ship what they write.

use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct CompletionsArgs {
    /// The shell to complete in.
    #[arg(value_enum)]
    shell: clap_complete::Shell,
}

#[derive(Args)]
pub struct ManPagesArgs {
    /// Folder to write `sarpilot.1` and one `sarpilot-<command>.1` per subcommand into.
    dir: PathBuf,
}

/// Writes the completion script for `args.shell` to standard output.
pub fn completions(mut command: clap::Command, args: &CompletionsArgs) -> Result<()> {
    let name = command.get_name().to_string();
    clap_complete::generate(args.shell, &mut command, name, &mut std::io::stdout());
    Ok(())
}

/// Writes the man pages (section 1) of the command and each of its subcommands.
pub fn man_pages(command: clap::Command, args: &ManPagesArgs) -> Result<()> {
    std::fs::create_dir_all(&args.dir)
        .with_context(|| format!("cannot create {}", args.dir.display()))?;
    clap_mangen::generate_to(command, &args.dir)
        .with_context(|| format!("cannot write the man pages into {}", args.dir.display()))
}
