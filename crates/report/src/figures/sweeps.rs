//! Section 3: parameter sweeps found among the runs by their config differences. A sweep is a
//! set of runs whose configs (seed, name and checkpointing aside) differ in exactly one field.
//! Dropout-rate sweeps are drawn as the reward on the presets per rate (the seed's Fig. 4.5);
//! every other sweep (passes U, target updates, …) as the change in reward per design against
//! the baseline (Fig. 4.7).

use super::Ctx;
use crate::ReportError;
use crate::chart::{Chart, Dash, PALETTE, Shape};
use crate::load::{RewardPick, RunData};
use crate::page::{Item, run_list, slug};
use crate::stats::{mean_std, mean_std_by_position};
use coadapt::Config;
use coadapt_env::EnvKind;
use std::collections::{BTreeMap, BTreeSet};

/// Config fields that never make a sweep: they differ between seeds and names of one setting.
fn ignored(key: &str) -> bool {
    key == "seed" || key == "name" || key.starts_with("checkpoint.")
}

/// True for a field that is a dropout rate (`….p`, `….dropout`, `dropout_p`, …).
pub fn is_dropout_rate(key: &str) -> bool {
    let last = key.rsplit('.').next().unwrap_or(key);
    last == "p" || last.contains("dropout")
}

/// The config as `dotted.key -> value`, without the ignored fields.
pub fn flatten(cfg: &Config) -> BTreeMap<String, String> {
    fn walk(prefix: &str, value: &toml::Value, out: &mut BTreeMap<String, String>) {
        match value {
            toml::Value::Table(table) => {
                for (key, v) in table {
                    let path = if prefix.is_empty() { key.clone() } else { format!("{prefix}.{key}") };
                    walk(&path, v, out);
                }
            }
            // Config floats are f32: write them as the f32 they were, not as the widened f64.
            toml::Value::Float(x) if !ignored(prefix) && f64::from(*x as f32) == *x => {
                out.insert(prefix.to_string(), (*x as f32).to_string());
            }
            other if !ignored(prefix) => {
                out.insert(prefix.to_string(), other.to_string());
            }
            _ => {}
        }
    }
    let mut out = BTreeMap::new();
    if let Ok(value) = toml::Value::try_from(cfg) {
        walk("", &value, &mut out);
    }
    out
}

/// One value of a swept field and the runs (seeds) that have it.
#[derive(Clone, Debug)]
pub struct SweepPoint<'a> {
    /// The value as written in the config ("(absent)" where a config lacks the field).
    pub value: String,
    /// Its runs.
    pub runs: Vec<&'a RunData>,
}

/// Runs that differ in one config field only.
#[derive(Clone, Debug)]
pub struct Sweep<'a> {
    /// The body.
    pub env: EnvKind,
    /// The dotted field.
    pub key: String,
    /// Its values, numerically sorted where they are numbers.
    pub points: Vec<SweepPoint<'a>>,
}

/// Every single-field sweep among `runs` (those with a config).
pub fn find_sweeps<'a>(runs: impl IntoIterator<Item = &'a RunData>) -> Vec<Sweep<'a>> {
    // Runs with identical settings (seeds of one setting) form a class.
    let mut classes: Vec<(EnvKind, BTreeMap<String, String>, Vec<&'a RunData>)> = Vec::new();
    for run in runs {
        let Some(cfg) = &run.config else { continue };
        let flat = flatten(cfg);
        match classes.iter_mut().find(|(env, f, _)| *env == cfg.env && *f == flat) {
            Some(class) => class.2.push(run),
            None => classes.push((cfg.env.clone(), flat, vec![run])),
        }
    }
    let keys: BTreeSet<&String> = classes.iter().flat_map(|(_, f, _)| f.keys()).collect();
    let mut sweeps = Vec::new();
    for key in keys {
        // Classes equal in every field but `key` form one sweep over it.
        let mut groups: BTreeMap<(String, BTreeMap<&String, &String>), Vec<SweepPoint<'a>>> = BTreeMap::new();
        for (env, flat, class_runs) in &classes {
            let rest: BTreeMap<&String, &String> = flat.iter().filter(|(k, _)| *k != key).collect();
            let value = flat.get(key).cloned().unwrap_or_else(|| "(absent)".into());
            groups.entry((env.name().to_string(), rest)).or_default().push(SweepPoint { value, runs: class_runs.clone() });
        }
        for ((env, _), mut points) in groups {
            if points.len() < 2 {
                continue;
            }
            points.sort_by(|a, b| match (a.value.parse::<f64>(), b.value.parse::<f64>()) {
                (Ok(x), Ok(y)) => x.total_cmp(&y),
                _ => a.value.cmp(&b.value),
            });
            let env = env.parse().expect("written from an EnvKind");
            sweeps.push(Sweep { env, key: key.clone(), points });
        }
    }
    sweeps
}

/// Section 3.
pub fn figures(ctx: &Ctx<'_>) -> Result<(Vec<Item>, Vec<Item>), ReportError> {
    let sweeps = find_sweeps(ctx.usable_runs());
    let (mut dropout, mut others) = (Vec::new(), Vec::new());
    for sweep in &sweeps {
        if is_dropout_rate(&sweep.key) {
            dropout.extend(presets_per_rate(ctx, sweep)?);
        } else {
            others.push(drop_against_baseline(ctx, sweep)?);
        }
    }
    Ok((dropout, others))
}

fn sweep_runs(sweep: &Sweep<'_>) -> String {
    sweep
        .points
        .iter()
        .map(|p| format!("{} = {}: {}", sweep.key, p.value, run_list(p.runs.iter().map(|r| r.label.as_str()))))
        .collect::<Vec<_>>()
        .join("; ")
}

/// Fig. 4.5: the reward on each preset design against the dropout rate.
fn presets_per_rate(ctx: &Ctx<'_>, sweep: &Sweep<'_>) -> Result<Option<Item>, ReportError> {
    let presets = sweep.points.iter().flat_map(|p| &p.runs).filter_map(|r| r.config.as_ref()).map(|c| c.designs.presets).min().unwrap_or(0);
    if presets == 0 {
        return Ok(None);
    }
    let numeric = sweep.points.iter().all(|p| p.value.parse::<f64>().is_ok());
    let x_of = |k: usize, p: &SweepPoint<'_>| if numeric { p.value.parse().expect("checked numeric") } else { k as f64 };
    let mut chart = Chart::new(format!("Reward on the presets per {}", sweep.key), 860.0, 420.0).labels(
        if numeric { sweep.key.clone() } else { format!("{} (values in the caption)", sweep.key) },
        format!("{} reward of the preset", ctx.reward.word()),
    );
    for preset in 0..presets {
        let color = PALETTE[preset % PALETTE.len()];
        let stats: Vec<[f64; 3]> = preset_stats(sweep, preset, ctx.reward)
            .into_iter()
            .enumerate()
            .filter_map(|(k, s)| s.map(|(m, s)| [x_of(k, &sweep.points[k]), m, s]))
            .collect();
        chart.error_bars(stats.iter().map(|s| [s[0], s[1] - s[2], s[1] + s[2]]).collect(), color);
        chart.line(stats.iter().map(|s| [s[0], s[1]]).collect(), color, 1.8, Dash::Solid);
        chart.points(stats.iter().map(|s| [s[0], s[1]]).collect(), color, Shape::Circle, 3.0);
        chart.legend(format!("preset {}", preset + 1), color, Dash::Solid, Some(Shape::Circle));
    }
    let caption = format!(
        "Mean {} evaluation return (±1 std over seeds) on each of the first {presets} preset designs, for each value of \
         {} ({}), as the seed's Fig. 4.5. Runs: {}.",
        ctx.reward.word(),
        sweep.key,
        sweep
            .points
            .iter()
            .enumerate()
            .map(|(k, p)| if numeric { p.value.clone() } else { format!("{k} = {}", p.value) })
            .collect::<Vec<_>>()
            .join(", "),
        sweep_runs(sweep)
    );
    let stem = format!("sweep-presets-{}-{}", slug(sweep.env.name()), slug(&sweep.key));
    Ok(Some(Item::Figure(ctx.out.chart(&stem, &chart.to_svg(), format!("Dropout-rate sweep on the presets — {}", sweep.key), caption)?)))
}

/// Mean and std over seeds of the reward on preset `preset`, for each value of the sweep.
pub fn preset_stats(sweep: &Sweep<'_>, preset: usize, pick: RewardPick) -> Vec<Option<(f64, f64)>> {
    let on_preset = |r: &&RunData| r.rewards(pick).get(preset).copied().unwrap_or(f64::NAN);
    sweep.points.iter().map(|p| mean_std(&p.runs.iter().map(on_preset).collect::<Vec<_>>())).collect()
}

/// Mean reward per design of `runs` minus that of `reference` (NaN where either has none).
pub fn reward_change(runs: &[&RunData], reference: &[Option<f64>], pick: RewardPick) -> Vec<f64> {
    mean_rewards(runs, pick).iter().zip(reference).map(|(v, r)| v.zip(*r).map_or(f64::NAN, |(v, r)| v - r)).collect()
}

/// Mean reward per design over runs.
fn mean_rewards(runs: &[&RunData], pick: RewardPick) -> Vec<Option<f64>> {
    let series: Vec<Vec<f64>> = runs.iter().map(|r| r.rewards(pick)).collect();
    mean_std_by_position(&series).into_iter().map(|s| s.map(|(m, _, _)| m)).collect()
}

/// Fig. 4.7: reward per design of each value minus that of the baseline.
fn drop_against_baseline(ctx: &Ctx<'_>, sweep: &Sweep<'_>) -> Result<Item, ReportError> {
    let baseline: Vec<&RunData> =
        ctx.methods_of(&sweep.env).iter().filter(|m| m.name == "baseline").flat_map(|m| m.runs.iter().copied()).collect();
    let (reference, reference_name) = if baseline.is_empty() {
        let first = &sweep.points[0];
        (first.runs.clone(), format!("the runs with {} = {} (no run named \"baseline\" on {})", sweep.key, first.value, sweep.env))
    } else {
        let labels = run_list(baseline.iter().map(|r| r.label.as_str()));
        (baseline, format!("the baseline ({labels})"))
    };
    let reference = mean_rewards(&reference, ctx.reward);
    let mut chart = Chart::new(format!("Change in reward against the baseline per {}", sweep.key), 860.0, 420.0)
        .labels("design evaluation", "reward − baseline reward")
        .integer_x();
    chart.hline(0.0, "#444", Dash::Dashed);
    for (k, point) in sweep.points.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let diff: Vec<[f64; 2]> =
            reward_change(&point.runs, &reference, ctx.reward).into_iter().enumerate().map(|(i, d)| [i as f64 + 1.0, d]).collect();
        chart.line(diff.clone(), color, 1.8, Dash::Solid);
        chart.points(diff, color, Shape::Circle, 2.5);
        chart.legend(format!("{} = {}", sweep.key, point.value), color, Dash::Solid, Some(Shape::Circle));
    }
    let caption = format!(
        "Mean {} reward per design (over seeds) of each value of {} minus the mean reward of {reference_name} at the same \
         design; below 0 the setting loses reward, as the seed's Fig. 4.7. Runs: {}.",
        ctx.reward.word(),
        sweep.key,
        sweep_runs(sweep)
    );
    let stem = format!("sweep-drop-{}-{}", slug(sweep.env.name()), slug(&sweep.key));
    let title = format!("Sweep of {} against the baseline — {}", sweep.key, sweep.env);
    Ok(Item::Figure(ctx.out.chart(&stem, &chart.to_svg(), title, caption)?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figures::with_rewards;
    use crate::load::RunData;

    fn run(label: &str, edit: impl FnOnce(&mut Config)) -> RunData {
        with_rewards(label, edit, &[])
    }

    #[test]
    fn a_one_field_difference_is_a_sweep_and_seeds_are_not() {
        let runs = vec![
            run("tau-a/0", |c| c.sac.tau = 0.005),
            run("tau-a/1", |c| {
                c.sac.tau = 0.005;
                c.seed = 1;
            }),
            run("tau-b/0", |c| {
                c.sac.tau = 0.01;
                c.name = "other".into();
            }),
            run("tau-c/0", |c| c.sac.tau = 0.02),
            // Two fields differ from every other run: in no sweep.
            run("odd/0", |c| {
                c.sac.tau = 0.05;
                c.sac.alpha = 0.2;
            }),
        ];
        let sweeps = find_sweeps(&runs);
        assert_eq!(sweeps.len(), 1, "{:?}", sweeps.iter().map(|s| &s.key).collect::<Vec<_>>());
        let sweep = &sweeps[0];
        assert_eq!(sweep.key, "sac.tau");
        let values: Vec<&str> = sweep.points.iter().map(|p| p.value.as_str()).collect();
        assert_eq!(values, ["0.005", "0.01", "0.02"]);
        assert_eq!(sweep.points[0].runs.len(), 2, "two seeds of one setting");
        assert!(!is_dropout_rate(&sweep.key));
    }

    /// The Fig. 4.7 curve is the per-design mean over the variant's seeds minus the baseline's.
    #[test]
    fn reward_change_is_variant_mean_minus_baseline_mean() {
        let runs = vec![
            with_rewards("base/0", |_| {}, &[1.0, 2.0, 3.0]),
            with_rewards("base/1", |c| c.seed = 1, &[3.0, 2.0, 1.0]),
            with_rewards("tau/0", |c| c.sac.tau = 0.02, &[2.0, 2.0, 5.0]),
            with_rewards("tau/1", |c| (c.sac.tau, c.seed) = (0.02, 1), &[4.0, 4.0]),
        ];
        let sweeps = find_sweeps(&runs);
        assert_eq!(sweeps.len(), 1);
        let reference = mean_rewards(&sweeps[0].points[0].runs, RewardPick::Best);
        assert_eq!(reference, [Some(2.0), Some(2.0), Some(2.0)]);
        let change = reward_change(&sweeps[0].points[1].runs, &reference, RewardPick::Best);
        assert_eq!(change, [1.0, 1.0, 3.0], "design 3 rests on the one seed that reached it");
        let final_change =
            reward_change(&sweeps[0].points[1].runs, &mean_rewards(&sweeps[0].points[0].runs, RewardPick::Final), RewardPick::Final);
        assert_eq!(final_change, [0.5, 0.5, 1.5]);
    }

    /// Fig. 4.5 reads each preset's reward per value; its figure is written and parses.
    #[test]
    fn dropout_sweep_reads_each_presets_reward_and_draws_it() {
        let runs = vec![
            with_rewards("p0.1/0", |c| c.designs.presets = 2, &[4.0, 6.0, 1.0]),
            with_rewards("p0.1/1", |c| (c.designs.presets, c.seed) = (2, 1), &[2.0, 6.0, 1.0]),
            with_rewards("p0.3/0", |c| c.designs.presets = 2, &[1.0, 3.0, 1.0]),
        ];
        let points = vec![
            SweepPoint { value: "0.1".into(), runs: vec![&runs[0], &runs[1]] },
            SweepPoint { value: "0.3".into(), runs: vec![&runs[2]] },
        ];
        let sweep = Sweep { env: EnvKind::HalfCheetah, key: "sac.dropout.p".into(), points };
        let first = preset_stats(&sweep, 0, RewardPick::Best);
        assert_eq!(first[0], Some((3.0, 2f64.sqrt())));
        assert_eq!(first[1], Some((1.0, 0.0)));
        assert_eq!(preset_stats(&sweep, 1, RewardPick::Best), [Some((6.0, 0.0)), Some((3.0, 0.0))]);

        let tmp = tempfile::tempdir().unwrap();
        let out = crate::page::Writer::new(tmp.path()).unwrap();
        let opts = crate::ReportOptions::default();
        let ctx = Ctx { runs: &runs, methods: crate::group::methods(&runs), opts: &opts, reward: crate::RewardPick::Best, out: &out };
        let Some(Item::Figure(figure)) = presets_per_rate(&ctx, &sweep).unwrap() else { panic!("no figure") };
        assert!(figure.caption.contains("sac.dropout.p = 0.1: p0.1/0, p0.1/1"), "{}", figure.caption);
        let svg = std::fs::read_to_string(tmp.path().join(&figure.files[0])).unwrap();
        crate::png::svg_to_png(&svg).unwrap();
        assert_eq!(svg.matches("<polyline").count(), 2, "one line per preset");
    }

    #[test]
    fn dropout_rate_fields_are_recognised() {
        assert!(is_dropout_rate("sac.dropout.p"));
        assert!(is_dropout_rate("method.q-prime.dropout"));
        assert!(!is_dropout_rate("method.q-prime.passes"));
        assert!(!is_dropout_rate("sac.tau"));
    }
}
