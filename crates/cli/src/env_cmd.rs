//! `coadapt env show|rollout|check`: draw a body or write its MJCF, animate a policy rollout,
//! or check a body spec. Parsing only: the simulation, rollout, drawing and checks live in
//! `coadapt-env`.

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
    /// Draw one body at rest after reset (.svg or .png), or write its MJCF model (.xml) to
    /// simulate or build it elsewhere.
    Show {
        #[command(flatten)]
        body: BodyArgs,
        /// Output file: .svg, .png or .xml.
        #[arg(long, default_value = "body.svg")]
        out: PathBuf,
    },
    /// Validate a body spec: name any bad field (exit 2), then build the model at the default
    /// design, the centre and every corner of the design box, step each for 1000 random steps,
    /// and report any instability (exit 1).
    Check {
        /// The body: a spec file (`my-robot.toml`) or a shipped body's name.
        body: String,
        /// Seed of the resets and random actions.
        #[arg(long, default_value_t = 0)]
        seed: u64,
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
    /// Body: a shipped one (half-cheetah, half-cheetah-gym, walker2d, walker2d-luck, hopper,
    /// ant) or a path to a body spec (`my-robot.toml`).
    #[arg(long, default_value = "half-cheetah")]
    env: String,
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
    /// The body and the requested design; a bad spec names its field, a bad --design the limb
    /// and its bounds.
    fn design(&self) -> Result<(EnvKind, Vec<f32>)> {
        let kind: EnvKind = self.env.parse().context("invalid --env")?;
        let space = kind.design_space();
        let xi = match &self.design {
            Some(text) => space.parse(text).context("invalid --design")?,
            None => space.default_design().to_vec(),
        };
        Ok((kind, xi))
    }

    /// The env with the requested design.
    fn build(&self) -> Result<Box<dyn coadapt_env::Env>> {
        let (kind, xi) = self.design()?;
        Ok(kind.build_with(&xi)?)
    }
}

/// Runs `coadapt env …`.
pub fn run(args: &EnvArgs) -> Result<()> {
    match &args.command {
        EnvCommand::Show { body, out } if out.extension().is_some_and(|e| e == "xml") => {
            let (kind, xi) = body.design()?;
            coadapt::fsio::write_atomic(out, kind.mjcf(&xi)?.as_bytes())?;
            println!("wrote {}: the MJCF model of {kind} [{}]", out.display(), join(&xi));
        }
        EnvCommand::Show { body, out } => {
            let (kind, xi) = body.design()?;
            let mut env = kind.build_with(&xi)?;
            env.reset(body.seed);
            let title = format!("{kind} [{}]", join(&xi));
            render::save_frame(out, &env.frame(), &title)?;
            println!("wrote {}", out.display());
        }
        EnvCommand::Check { body, seed } => return check(body, *seed),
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

/// `coadapt env check`: the spec's errors exit 2 (from parsing), an unstable design exits 1.
fn check(body: &str, seed: u64) -> Result<()> {
    let kind: EnvKind = body.parse()?;
    let space = kind.design_space();
    println!(
        "{kind}: {} design values ({}), checking {} designs × {} random steps",
        space.dim(),
        space.names().join(", "),
        coadapt_env::check::designs(&kind).len(),
        coadapt_env::check::STEPS
    );
    let results = coadapt_env::check::check(&kind, seed)?;
    let unstable: Vec<_> = results.iter().filter(|r| r.instabilities > 0).collect();
    for r in &unstable {
        println!("  UNSTABLE {} [{}]: {} unstable episodes", r.label, join(&r.xi), r.instabilities);
    }
    let terminations: usize = results.iter().map(|r| r.terminations).sum();
    let returns: Vec<f64> = results.iter().map(|r| r.total_reward).collect();
    let (lo, hi) = returns.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    println!(
        "  {} designs stable; {terminations} terminations; reward per 1000 steps from {lo:.1} to {hi:.1}",
        results.len() - unstable.len()
    );
    if unstable.is_empty() {
        println!("ok: {kind} builds and steps at every checked design");
        Ok(())
    } else {
        anyhow::bail!("{kind}: {} of {} designs went unstable under random actions", unstable.len(), results.len())
    }
}

fn join(xi: &[f32]) -> String {
    xi.iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(",")
}
