//! `coadapt presets`: the preset phase of several runs of one seed, trained once
//! (`coadapt::presets`); `coadapt sweep` runs it for each seed of its methods.

use crate::run_cmd::{CliError, stop_signal, watch_signals};
use coadapt::presets::{self, Shared};
use coadapt::progress::{RunProgress, View};
use coadapt::session::{self, Session};
use coadapt::{Config, RunError};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `coadapt presets`.
#[derive(clap::Args)]
pub struct PresetsArgs {
    /// A member's config file, repeated once per member, in the order of --out.
    #[arg(long = "config", required = true, num_args = 1)]
    configs: Vec<String>,
    /// A member's run directory (started or continued), one per --config.
    #[arg(long = "out", required = true, num_args = 1)]
    outs: Vec<PathBuf>,
    /// Plain lines instead of a progress bar.
    #[arg(long)]
    quiet: bool,
}

/// Trains the members' presets together; each member then continues alone with
/// `coadapt run --resume DIR`. Members that cannot share (other presets, other points) are left
/// as they are: exit code 0 either way, 128 + signal when stopped.
pub fn run(args: &PresetsArgs) -> Result<ExitCode, CliError> {
    if args.configs.len() != args.outs.len() {
        return Err(CliError::Usage(anyhow::anyhow!(
            "{} --config for {} --out: give one of each per member",
            args.configs.len(),
            args.outs.len()
        )));
    }
    let mut members = args.configs.iter().zip(&args.outs).map(|(c, out)| open_member(c, out)).collect::<Result<Vec<_>, _>>()?;
    watch_signals()?;
    let view = View::auto(args.quiet);
    let mut progress = RunProgress::new(&members[0], view, || stop_signal() != 0);
    let names = members.iter().map(|m| m.cfg.get().name.as_str()).collect::<Vec<_>>().join(", ");
    match presets::run_shared(&mut members, &mut progress) {
        Ok(Shared::Done) => println!("presets trained once for {names}; each continues alone"),
        Ok(Shared::NotShareable(why)) => println!("presets not shared ({why}): each run goes on alone"),
        Ok(Shared::Past(lead)) => println!("presets already trained ({lead} is past them): each run goes on from its checkpoint"),
        Ok(Shared::Parted(why)) => println!("presets shared up to the last checkpoint, then parted ({why}): each run goes on alone"),
        Err(e @ RunError::Interrupted { .. }) => {
            progress.finish();
            eprintln!("{e}");
            return Ok(ExitCode::from(128 + stop_signal() as u8));
        }
        Err(e) => return Err(e.into()),
    }
    progress.finish();
    Ok(ExitCode::SUCCESS)
}

/// The member run of config file `config` in `out`: started, or continued from its checkpoint.
fn open_member(config: &str, out: &Path) -> Result<Session, CliError> {
    let cfg = Config::load(config).map_err(|e| CliError::Usage(e.into()))?;
    Ok(if out.join("config.toml").exists() { session::resume(out, Some(cfg), false)? } else { session::start(cfg, out)? })
}
