//! Where the design search went (section 7's tables): each chosen design's distance to the
//! designs its run had trained on before, designs chosen again, and corners of the design
//! space. A learned Q extrapolates worst where it has seen no data; an argmax that keeps
//! landing on a corner, or on a design it has already tried, shows it.

use super::Ctx;
use crate::group::Method;
use crate::page::{Item, Table, num};
use crate::stats::median;
use coadapt::{DesignKind, DesignRecord};
use coadapt_env::{DesignSpace, EnvKind};

/// A chosen design this close to an earlier one (normalised distance) is the same design again.
pub const REPEAT: f64 = 0.01;
/// A coordinate this close to a bound (share of its range) is at the bound.
const AT_BOUND: f64 = 0.01;

/// One chosen (non-preset) design and where it lies relative to what its run had seen.
#[derive(Clone, Debug, PartialEq)]
pub struct Choice {
    /// Its position in the run (0-based).
    pub index: usize,
    /// Exploration or exploitation.
    pub kind: DesignKind,
    /// Distance to the nearest earlier design: Euclidean in coordinates scaled to [0, 1] by
    /// the bounds, divided by √dim (0: the same design, 1: opposite corners).
    pub nearest: f64,
    /// The position of that nearest earlier design.
    pub nearest_index: usize,
    /// Whether every coordinate is at one of its bounds.
    pub corner: bool,
}

/// Every chosen design of `designs` (in run order), measured against the designs before it.
pub fn choices(designs: &[DesignRecord], space: &DesignSpace) -> Vec<Choice> {
    let unit: Vec<Vec<f64>> = designs.iter().map(|d| to_unit(&d.xi, space)).collect();
    designs
        .iter()
        .enumerate()
        .filter(|(i, d)| *i > 0 && d.kind != DesignKind::Preset)
        .map(|(i, d)| {
            let (nearest_index, nearest) =
                (0..i).map(|j| (j, distance(&unit[i], &unit[j]))).min_by(|a, b| a.1.total_cmp(&b.1)).expect("an earlier design");
            let corner = unit[i].iter().all(|u| u.min(1.0 - u) <= AT_BOUND);
            Choice { index: d.index, kind: d.kind, nearest, nearest_index: designs[nearest_index].index, corner }
        })
        .collect()
}

fn to_unit(xi: &[f32], space: &DesignSpace) -> Vec<f64> {
    xi.iter()
        .zip(space.lower().iter().zip(space.upper()))
        .map(|(&x, (&lo, &hi))| if hi > lo { f64::from(x - lo) / f64::from(hi - lo) } else { 0.0 })
        .collect()
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    let sum: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    (sum / a.len().max(1) as f64).sqrt()
}

/// Per body: one row per method and kind of choice, then every repeat.
pub fn tables(ctx: &Ctx<'_>) -> Vec<Item> {
    ctx.envs().into_iter().flat_map(|env| env_tables(ctx, &env)).map(Item::Table).collect()
}

fn env_tables(ctx: &Ctx<'_>, env: &EnvKind) -> Vec<Table> {
    let space = env.design_space();
    let methods = ctx.methods_of(env);
    let per_run: Vec<(&Method<'_>, &str, Vec<Choice>)> =
        methods.iter().flat_map(|m| m.runs.iter().map(|r| (*m, r.label.as_str(), choices(&r.designs, &space)))).collect();
    let mut rows = Vec::new();
    for m in &methods {
        for kind in [DesignKind::Exploit, DesignKind::Explore] {
            let of_kind: Vec<&Choice> =
                per_run.iter().filter(|(rm, _, _)| rm.name == m.name).flat_map(|(_, _, c)| c).filter(|c| c.kind == kind).collect();
            if !of_kind.is_empty() {
                rows.push(summary_row(&m.label, kind, &of_kind));
            }
        }
    }
    if rows.is_empty() {
        return Vec::new();
    }
    let mut tables = vec![Table {
        title: format!("Chosen designs: repeats, corners and distance to the designs seen — {env}"),
        caption: format!(
            "Per method and kind of choice, over all its runs: how many designs were chosen, how many lie within {} of \
             an earlier design of the same run (the same design chosen again), how many sit at a corner of the design \
             space (every coordinate within {:.0} % of a bound), and the distance to the nearest earlier design of the run \
             (median [min, max]; Euclidean in coordinates scaled to [0, 1] by the bounds, over √dim: 0 is the same \
             design, 1 the opposite corner).",
            num(REPEAT),
            100.0 * AT_BOUND
        ),
        header: ["method", "kind", "chosen", "repeats", "corners", "distance to nearest seen"].map(String::from).to_vec(),
        rows,
    }];
    let repeats: Vec<Vec<String>> =
        per_run.iter().flat_map(|(_, run, cs)| cs.iter().filter(|c| c.nearest < REPEAT).map(move |c| repeat_row(run, c))).collect();
    if !repeats.is_empty() {
        tables.push(Table {
            title: format!("Designs chosen again — {env}"),
            caption: "Every chosen design within the repeat distance of an earlier design of its run, numbered from 1 as in \
                      designs.csv."
                .into(),
            header: ["run", "design", "kind", "same as design", "distance", "corner"].map(String::from).to_vec(),
            rows: repeats,
        });
    }
    tables
}

fn summary_row(label: &str, kind: DesignKind, choices: &[&Choice]) -> Vec<String> {
    let distances: Vec<f64> = choices.iter().map(|c| c.nearest).collect();
    let (lo, hi) = distances.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &d| (lo.min(d), hi.max(d)));
    let count = |f: &dyn Fn(&Choice) -> bool| choices.iter().filter(|c| f(c)).count();
    vec![
        label.to_string(),
        kind.as_str().to_string(),
        choices.len().to_string(),
        count(&|c| c.nearest < REPEAT).to_string(),
        count(&|c| c.corner).to_string(),
        format!("{} [{}, {}]", median(&distances).map_or("–".into(), num), num(lo), num(hi)),
    ]
}

fn repeat_row(run: &str, c: &Choice) -> Vec<String> {
    let corner = if c.corner { "yes" } else { "no" };
    vec![
        run.to_string(),
        (c.index + 1).to_string(),
        c.kind.as_str().to_string(),
        (c.nearest_index + 1).to_string(),
        num(c.nearest),
        corner.into(),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(index: usize, kind: DesignKind, xi: &[f32]) -> DesignRecord {
        DesignRecord::new(index, kind, "", xi.to_vec())
    }

    /// On [0.8, 2]²: the all-2.0 corner chosen twice is a repeat of the first time, at
    /// distance 0 and a corner; a design halfway along one axis from the nearest preset lies
    /// 0.5 / √2 from it in scaled units.
    #[test]
    fn repeats_corners_and_distances_are_measured_against_earlier_designs() {
        let space = DesignSpace::uniform(&["a", "b"], 0.8, 2.0, 1.0).unwrap();
        let designs = [
            record(0, DesignKind::Preset, &[0.8, 0.8]),
            record(1, DesignKind::Exploit, &[2.0, 2.0]),
            record(2, DesignKind::Explore, &[1.4, 0.8]),
            record(3, DesignKind::Exploit, &[2.0, 2.0]),
        ];
        let c = choices(&designs, &space);
        assert_eq!(c.len(), 3, "presets are not choices");
        assert!(c[0].corner && (c[0].nearest - 1.0).abs() < 1e-6, "{:?}", c[0]);
        assert!(!c[1].corner && (c[1].nearest - 0.5 / 2f64.sqrt()).abs() < 1e-6 && c[1].nearest_index == 0, "{:?}", c[1]);
        assert_eq!((c[2].nearest, c[2].nearest_index, c[2].corner), (0.0, 1, true));
    }
}
