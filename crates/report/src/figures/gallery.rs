//! Section 7: every visited design drawn by the env's renderer (the seed's Fig. 4.14), and an
//! animation of each method's best design driven by its saved best policy (deterministic
//! action tanh(mean)).

use super::Ctx;
use crate::ReportError;
use crate::group::Method;
use crate::load::RunData;
use crate::page::{Figure, Gallery, Item, num, slug};
use coadapt::rundir::BestDesign;
use coadapt_env::render::{frame_svg, rollout_gif, rollout_svg};
use coadapt_env::{Env, EnvKind, rollout};
use coadapt_nn::Matrix;
use coadapt_sac::{Policy, PolicySample};

/// Reset seed of every drawing and of the animation's episode.
const RESET_SEED: u64 = 0;

/// Section 7: a gallery per run, then an animation per method.
pub fn items(ctx: &Ctx<'_>) -> Result<Vec<Item>, ReportError> {
    let mut items = Vec::new();
    for run in ctx.usable_runs() {
        items.push(gallery(ctx, run)?);
    }
    for method in &ctx.methods {
        items.push(animation(ctx, method)?);
    }
    Ok(items)
}

fn gallery(ctx: &Ctx<'_>, run: &RunData) -> Result<Item, ReportError> {
    let env_kind = &run.config.as_ref().expect("usable runs have a config").env;
    let mut env = env_kind.build();
    let mut pictures = Vec::new();
    let mut skipped = Vec::new();
    for d in &run.designs {
        if let Err(e) = env.set_design(&d.xi) {
            skipped.push(format!("design {}: {e}", d.index + 1));
            continue;
        }
        env.reset(RESET_SEED);
        let reward = ctx.reward.of(d);
        let title = format!("design {} ({}), reward {}", d.index + 1, d.kind.as_str(), num(reward));
        let name = format!("gallery/{}/design-{:03}.svg", slug(&run.label), d.index + 1);
        let file = ctx.out.file(&name, frame_svg(&env.frame(), &title).as_bytes())?;
        let xi: Vec<String> = d.xi.iter().map(|x| format!("{x:.2}")).collect();
        pictures.push((file, format!("{title}; ξ = [{}]", xi.join(", "))));
    }
    if pictures.is_empty() {
        return Ok(Item::NotAvailable(format!("{}: no design to draw{}", run.label, problems(&skipped))));
    }
    Ok(Item::Gallery(Gallery {
        title: format!("Visited designs — {}", run.label),
        caption: format!(
            "Every design of run {} in the order it was evaluated, drawn by the env's renderer at rest after a reset \
             (seed {RESET_SEED}), with its kind and its {} evaluation return.{}",
            run.label,
            ctx.reward.word(),
            problems(&skipped)
        ),
        pictures,
    }))
}

fn problems(skipped: &[String]) -> String {
    if skipped.is_empty() { String::new() } else { format!(" Not drawn: {}.", skipped.join("; ")) }
}

/// The method's run with the best saved policy, by what `best/` was kept by (the run's score).
fn best_run<'a>(method: &Method<'a>) -> Option<&'a RunData> {
    method
        .runs
        .iter()
        .filter_map(|r| Some((*r, r.best.as_ref()?.score())))
        .filter(|(r, _)| r.path("best/policy.safetensors").is_file())
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(run, _)| run)
}

/// How `best/`'s policy was saved, for a caption.
fn saved_when(best: &BestDesign) -> String {
    match best.median_return {
        None => format!("the policy saved when it reached evaluation return {}", num(f64::from(best.eval_return))),
        Some(median) => format!(
            "its final policy, saved when its training ended with the run's highest median evaluation return, {}",
            num(f64::from(median))
        ),
    }
}

fn animation(ctx: &Ctx<'_>, method: &Method<'_>) -> Result<Item, ReportError> {
    let Some(run) = best_run(method) else {
        return Ok(Item::NotAvailable(format!("{}: no run has best/design.json and best/policy.safetensors", method.label)));
    };
    let cfg = run.config.as_ref().expect("a method's runs have a config");
    let played = match play(&cfg.env, &run.path("best/policy.safetensors"), cfg.designs.steps_per_episode) {
        Ok(r) => r,
        Err(why) => {
            return Ok(Item::NotAvailable(format!("{}: animation of {} not available: {why}", method.label, run.label)));
        }
    };
    let stem = format!("best-{}", slug(&method.label));
    let gif = rollout_gif(&played).map_err(|e| ReportError::Render(e.to_string()))?;
    let svg = rollout_svg(&played).map_err(|e| ReportError::Render(e.to_string()))?;
    let files = vec![ctx.out.file(&format!("{stem}.gif"), &gif)?, ctx.out.file(&format!("{stem}.svg"), svg.as_bytes())?];
    let xi: Vec<String> = played.design.iter().map(|x| format!("{x:.2}")).collect();
    let best = run.best.as_ref().expect("best_run checked it");
    Ok(Item::Figure(Figure {
        title: format!("Best design in motion — {}", method.label),
        caption: format!(
            "The best design of method {} (run {}, design {}, ξ = [{}]), driven by {} (best/policy.safetensors), \
             acting deterministically (tanh of the mean), for one episode \
             of {} steps from a reset with seed {RESET_SEED}: distance {:.2} m, return {} (another start state than the \
             evaluation's, so another return). GIF shown; an animated SVG is linked.",
            method.label,
            if run.is_complete() { run.label.clone() } else { format!("{}, a partial run", run.label) },
            best.index + 1,
            xi.join(", "),
            saved_when(best),
            played.steps(),
            played.distance(),
            num(f64::from(played.episode_return))
        ),
        files,
    }))
}

/// One deterministic episode of the saved policy on the design saved with it.
fn play(kind: &EnvKind, policy_path: &std::path::Path, steps: usize) -> Result<coadapt_env::Rollout, String> {
    let (policy, xi) = Policy::load(policy_path).map_err(|e| e.to_string())?;
    let mut env: Box<dyn Env> = kind.build_with(&xi).map_err(|e| e.to_string())?;
    if policy.obs_dim() != env.obs_dim() || policy.act_dim() != env.action_dim() {
        return Err(format!(
            "the policy takes {} → {} values, the env {} → {}",
            policy.obs_dim(),
            policy.act_dim(),
            env.obs_dim(),
            env.action_dim()
        ));
    }
    let (mut obs, mut actions, mut scratch) = (Matrix::default(), Matrix::default(), PolicySample::default());
    rollout(env.as_mut(), RESET_SEED, steps, |o, a| {
        obs.resize(1, o.len());
        obs.data.copy_from_slice(o);
        policy.deterministic(&obs, &mut actions, &mut scratch);
        a.copy_from_slice(&actions.data);
    })
    .map_err(|e| e.to_string())
}
