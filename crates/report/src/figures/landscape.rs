//! Section 5: μ(ξ) and σ(ξ) maps (the seed's Fig. 4.11/4.12) on the plane that best fits a
//! run's visited designs (PCA), computed by the run's final population networks (its newest
//! readable checkpoint) through the method's uncertainty source, with the design trajectory.
//!
//! Start states: [`ReportOptions::map_states`](crate::ReportOptions::map_states) of them (the
//! seed's 256 by default), drawn with a fixed seed from the checkpoint's start states, i.e. the
//! first states of the run's own training episodes, as the design search itself does. Only the
//! checkpoint's networks and `start_states.bin` are read, never its buffers.

use super::Ctx;
use crate::ReportError;
use crate::chart::{Cell, Chart, ColorScale, EXPLOIT, EXPLORE, PRESET, Shape, contour, grid};
use crate::load::RunData;
use crate::page::{Item, slug};
use crate::pca::Plane;
use crate::stats::finite_range;
use coadapt::DesignKind;
use coadapt_nn::Matrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Grid points per side of a map.
pub const GRID: usize = 36;
/// Seed of the start-state draw and of any sampling the source does.
const SEED: u64 = 0x3a95;
/// Contour lines per map.
const LEVELS: usize = 7;

/// μ and σ over a grid on a plane, and the visited designs on it.
pub struct Landscape {
    /// Grid coordinates along the first axis.
    pub us: Vec<f64>,
    /// Along the second axis.
    pub vs: Vec<f64>,
    /// μ at `(us[i], vs[j])` as `mu[j][i]`; `None` outside the design bounds.
    pub mu: Vec<Vec<Option<f64>>>,
    /// σ, laid out as `mu`.
    pub sigma: Vec<Vec<Option<f64>>>,
    /// The plane.
    pub plane: Plane,
    /// The visited designs on the plane, in order, with their kinds.
    pub trajectory: Vec<([f64; 2], DesignKind)>,
    /// Training episode of the checkpoint the networks came from.
    pub checkpoint_episode: u64,
    /// The source's name.
    pub source: &'static str,
    /// Start states used.
    pub states: usize,
}

/// Why a map could not be made for a run.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// The run has no config.
    #[error("no readable config.toml")]
    NoConfig,
    /// The config does not validate (with this build).
    #[error("config.toml: {0}")]
    Config(String),
    /// Fewer than two designs: no plane.
    #[error("{0} design(s) visited: a plane needs two")]
    TooFewDesigns(usize),
    /// No checkpoint could be read.
    #[error("no readable checkpoint: {0}")]
    NoCheckpoint(String),
    /// The networks do not fit the source.
    #[error("{0}")]
    Source(String),
    /// Asked for maps over no start states.
    #[error("map_states = 0: must be at least 1")]
    NoStates,
}

/// The map of one run, each point averaged over `states` start states.
pub fn landscape(run: &RunData, states: usize) -> Result<Landscape, MapError> {
    if states == 0 {
        return Err(MapError::NoStates);
    }
    let cfg = run.config.clone().ok_or(MapError::NoConfig)?.check().map_err(|e| MapError::Config(e.to_string()))?;
    let designs: Vec<Vec<f64>> = run.designs.iter().map(|d| d.xi.iter().map(|&x| f64::from(x)).collect()).collect();
    let plane = Plane::fit(&designs).ok_or(MapError::TooFewDesigns(designs.len()))?;
    // The run's own reader: the newest checkpoint whose checksums hold, read only.
    let networks = coadapt::checkpoint::read_latest(&run.dir, &cfg)
        .map_err(|e| MapError::NoCheckpoint(e.to_string()))?
        .ok_or_else(|| MapError::NoCheckpoint("checkpoints/ holds none".into()))?;
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    let mut start = Matrix::default();
    networks.start_states.sample_into(states, &mut rng, &mut start).map_err(|e| MapError::NoCheckpoint(e.to_string()))?;
    let mut source = coadapt::uncertainty_source(&cfg, &networks.pop, &networks.critics).map_err(|e| MapError::Source(e.to_string()))?;

    let trajectory: Vec<([f64; 2], DesignKind)> = designs.iter().zip(&run.designs).map(|(x, d)| (plane.project(x), d.kind)).collect();
    let (us, vs) = grid_axes(&trajectory);
    let space = cfg.env().design_space();
    let inside = |xi: &[f64]| {
        xi.iter().zip(space.lower().iter().zip(space.upper())).all(|(&x, (&l, &u))| x >= f64::from(l) - 1e-6 && x <= f64::from(u) + 1e-6)
    };
    let points: Vec<(usize, usize, Vec<f64>)> = (0..GRID)
        .flat_map(|j| (0..GRID).map(move |i| (i, j)))
        .map(|(i, j)| (i, j, plane.lift([us[i], vs[j]])))
        .filter(|(_, _, xi)| inside(xi))
        .collect();
    let candidates =
        Matrix::from_vec(points.len(), space.dim(), points.iter().flat_map(|(_, _, xi)| xi.iter().map(|&x| x as f32)).collect());
    let (mut mu_out, mut sigma_out) = (Vec::new(), Vec::new());
    if !points.is_empty() {
        source.estimate(&candidates, &start, &mut rng, &mut mu_out, &mut sigma_out);
    }
    let (mut mu, mut sigma) = (vec![vec![None; GRID]; GRID], vec![vec![None; GRID]; GRID]);
    for (k, (i, j, _)) in points.iter().enumerate() {
        mu[*j][*i] = Some(f64::from(mu_out[k]));
        sigma[*j][*i] = Some(f64::from(sigma_out[k]));
    }
    let checkpoint_episode = networks.global_episode;
    Ok(Landscape { us, vs, mu, sigma, plane, trajectory, checkpoint_episode, source: source.name(), states: start.rows })
}

/// Grid coordinates covering the trajectory with a 15 % margin, the same extent on both axes,
/// so that distances on the map are distances between designs.
fn grid_axes(trajectory: &[([f64; 2], DesignKind)]) -> (Vec<f64>, Vec<f64>) {
    let range = |k: usize| finite_range(trajectory.iter().map(|(p, _)| p[k])).unwrap_or((-1.0, 1.0));
    let (u, v) = (range(0), range(1));
    let half = 0.5 * 1.3 * (u.1 - u.0).max(v.1 - v.0).max(0.1);
    let axis = |(lo, hi): (f64, f64)| {
        let mid = 0.5 * (lo + hi);
        (0..GRID).map(|i| mid - half + 2.0 * half * i as f64 / (GRID - 1) as f64).collect::<Vec<f64>>()
    };
    (axis(u), axis(v))
}

/// Section 5: one figure (μ and σ side by side) per run.
pub fn figures(ctx: &Ctx<'_>) -> Result<Vec<Item>, ReportError> {
    let mut items = Vec::new();
    for run in ctx.usable_runs() {
        match landscape(run, ctx.opts.map_states) {
            Ok(map) => items.push(Item::Figure(map_figure(ctx, run, &map)?)),
            Err(why) => items.push(Item::NotAvailable(format!("{}: μ/σ maps not available: {why}", run.label))),
        }
    }
    Ok(items)
}

fn map_figure(ctx: &Ctx<'_>, run: &RunData, map: &Landscape) -> Result<crate::page::Figure, ReportError> {
    let mu_chart = map_chart(map, &map.mu, "μ(ξ): predicted return", "μ");
    let mut sigma_chart = map_chart(map, &map.sigma, "σ(ξ): its uncertainty", "σ");
    let flat = map.sigma.iter().flatten().flatten().all(|s| *s == 0.0);
    if flat {
        sigma_chart.note(format!("σ = 0 everywhere: the {} source has no uncertainty", map.source));
    }
    let svg = grid(&[mu_chart, sigma_chart], 2);
    let ckpt = format!("checkpoint at episode {}", map.checkpoint_episode);
    let caption = format!(
        "μ(ξ) and σ(ξ) of run {} as its final population networks ({ckpt}) predict them through the method's source \
         ({}), on the plane through the mean of its {} visited designs spanned by their two principal axes (PC1, PC2; \
         the plane holds {:.0} % of their variance). Each grid point is lifted back to a {}-D design; grey cells lie \
         outside the design bounds. Designs are drawn at their projection onto the plane, so one that lies off the \
         plane can sit on a grey cell. Each point averages over {} start states drawn with a fixed seed from the \
         checkpoint's start states (`coadapt report --map-states N`; the seed's maps used 256). \
         Arrows: the order the designs were visited (numbers: design evaluation), orange exploration, blue \
         exploitation, grey presets.{}",
        run.label,
        map.source,
        map.trajectory.len(),
        100.0 * map.plane.explained(),
        map.plane.mean.len(),
        map.states,
        if flat { " σ = 0 everywhere: this source has no uncertainty (the deterministic baseline), so the σ map is flat." } else { "" }
    );
    let title = format!("μ(ξ) and σ(ξ) maps — {}", run.label);
    ctx.out.chart(&format!("maps-{}", slug(&run.label)), &svg, title, caption)
}

fn map_chart(map: &Landscape, values: &[Vec<Option<f64>>], title: &str, bar: &str) -> Chart {
    let mut chart = Chart::new(title, 560.0, 470.0).labels("PC1", "PC2");
    let (du, dv) = (map.us[1] - map.us[0], map.vs[1] - map.vs[0]);
    let (lo, hi) = finite_range(values.iter().flatten().flatten().copied()).unwrap_or((0.0, 0.0));
    let cells = (0..GRID)
        .flat_map(|j| (0..GRID).map(move |i| (i, j)))
        .map(|(i, j)| Cell {
            rect: [map.us[i] - du / 2.0, map.us[i] + du / 2.0, map.vs[j] - dv / 2.0, map.vs[j] + dv / 2.0],
            value: values[j][i],
        })
        .collect();
    chart.cells(cells, ColorScale { lo, hi }, bar);
    if hi > lo {
        for k in 1..=LEVELS {
            let level = lo + (hi - lo) * k as f64 / (LEVELS + 1) as f64;
            chart.segments(contour(&map.us, &map.vs, values, level), "#ffffff", 0.8);
        }
    }
    for w in map.trajectory.windows(2) {
        chart.arrow(w[0].0, w[1].0, kind_color(w[1].1));
    }
    for (k, (p, kind)) in map.trajectory.iter().enumerate() {
        chart.points(vec![*p], kind_color(*kind), Shape::Circle, 3.5);
        chart.label(*p, (k + 1).to_string(), "#111");
    }
    chart
}

fn kind_color(kind: DesignKind) -> &'static str {
    match kind {
        DesignKind::Preset => PRESET,
        DesignKind::Explore => EXPLORE,
        DesignKind::Exploit => EXPLOIT,
    }
}
