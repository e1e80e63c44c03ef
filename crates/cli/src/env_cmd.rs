//! `coadapt env show|rollout`: draw a body, or animate a policy rollout. Parsing only: the
//! simulation, rollout and drawing live in `coadapt-env`.

use anyhow::{Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use coadapt_env::{EnvKind, random_policy, render, rollout};
use std::path::PathBuf;

/// Look at the design-parametrised bodies.
#[derive(Debug, Args)]
pub struct EnvArgs {
    #[command(subcommand)]
    command: EnvCommand,
}

#[derive(Debug, Subcommand)]
enum EnvCommand {
    /// Draw one body at rest after reset (.svg or .png).
    Show {
        #[command(flatten)]
        body: BodyArgs,
        /// Output file: .svg or .png.
        #[arg(long, default_value = "body.svg")]
        out: PathBuf,
    },
    /// Roll out a policy for one episode and write an animation (.svg, .gif) or a strobe
    /// picture (.png) with the ground and the distance covered.
    Rollout {
        #[command(flatten)]
        body: BodyArgs,
        /// Policy that chooses the actions.
        #[arg(long, value_enum, default_value_t = Policy::Random)]
        policy: Policy,
        /// Maximum number of steps (an episode that ends earlier stops there).
        #[arg(long, default_value_t = 1000)]
        steps: usize,
        /// Output file: .svg (animated), .gif (animated) or .png (strobe).
        #[arg(long, default_value = "rollout.svg")]
        out: PathBuf,
    },
}

/// Which body, with which design, from which seed.
#[derive(Debug, Args)]
struct BodyArgs {
    /// Body: half-cheetah or walker2d.
    #[arg(long, default_value = "half-cheetah")]
    env: EnvKind,
    /// Design ξ: comma-separated limb scale factors, e.g. 1,1,1,1,1,1 (default: all ones).
    #[arg(long)]
    design: Option<String>,
    /// Seed of the reset and of the random policy.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Policies available without a trained network.
#[derive(Debug, Clone, Copy, ValueEnum)]
enum Policy {
    /// Uniform random actions in [-1, 1].
    Random,
    /// All torques zero (the body's passive dynamics).
    Zero,
}

impl BodyArgs {
    /// The env with the requested design; a bad --design names the limb and its bounds.
    fn build(&self) -> Result<Box<dyn coadapt_env::Env>> {
        let space = self.env.design_space();
        let xi = match &self.design {
            Some(text) => space.parse(text).context("invalid --design")?,
            None => space.default_design().to_vec(),
        };
        Ok(self.env.build_with(&xi)?)
    }
}

/// Runs `coadapt env …`.
pub fn run(args: &EnvArgs) -> Result<()> {
    match &args.command {
        EnvCommand::Show { body, out } => {
            let mut env = body.build()?;
            env.reset(body.seed);
            let title = format!("{} [{}]", body.env, join(env.design()));
            render::save_frame(out, &env.frame(), &title)?;
            println!("wrote {}", out.display());
        }
        EnvCommand::Rollout { body, policy, steps, out } => {
            let mut env = body.build()?;
            let run = match policy {
                Policy::Random => rollout(env.as_mut(), body.seed, *steps, random_policy(body.seed))?,
                Policy::Zero => rollout(env.as_mut(), body.seed, *steps, |_, a| a.fill(0.0))?,
            };
            render::save_rollout(out, &run)?;
            let ended = if run.terminated { " (terminated: the body fell)" } else { "" };
            println!(
                "wrote {}: {} steps{ended}, distance {:.2} m, return {:.3}",
                out.display(),
                run.steps(),
                run.distance(),
                run.episode_return
            );
        }
    }
    Ok(())
}

fn join(xi: &[f32]) -> String {
    xi.iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(",")
}
