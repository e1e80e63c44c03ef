//! Body specs: a body as data, a TOML file beside an MJCF model at the default design.
//!
//! A spec names the design values, their bounds, and the MJCF attributes each one scales; the
//! start pose; the reward; and when an episode terminates. [`BodySpec`] is the file as written
//! (serde, unknown fields rejected); [`BodySpec::check`] turns it into a [`Body`] whose every
//! field was validated and whose model was compiled at the default design, or an
//! [`EnvError::Spec`] that names the file, the field and what it allows.
//!
//! ```toml
//! name = "my-robot"
//! [model]
//! file = "my-robot.xml"          # relative to this file
//! [[design]]
//! name = "thigh"
//! bounds = [0.5, 1.5]
//! scales = [{ geom = "thigh", attr = "size", index = 1 }, { body = "shin", attr = "pos" }]
//! [start]
//! pose = "stand"                 # or "rest" (planar bodies: laid at rest on the ground)
//! [reward]
//! forward = "linear"             # Gymnasium's; "clipped" is Luck et al.'s max(w·vx, 0)
//! ```
//!
//! A spec may start from another with `base = "other.toml"`: its tables are merged key by key
//! into the base's (arrays are replaced whole).

use crate::template::{Element, Template};
use crate::{DesignSpace, EnvError};
use mujoco_rs::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A body spec as written in its TOML file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodySpec {
    /// Name of the body in run directories and reports: lowercase letters, digits, `-`, `_`.
    pub name: String,
    /// The MJCF model at the default design.
    pub model: ModelSpec,
    /// The design values ξ, in order.
    pub design: Vec<ParamSpec>,
    /// Preset designs, the first designs of a run (default: the default design alone).
    #[serde(default)]
    pub presets: Vec<Vec<f32>>,
    /// How an episode starts.
    pub start: StartSpec,
    /// The reward of a step.
    pub reward: RewardSpec,
    /// When an episode ends in a terminal state (default: never).
    #[serde(default)]
    pub terminate: TerminateSpec,
    /// Control step and episode length.
    #[serde(default)]
    pub sim: SimSpec,
}

/// The model file and fixed edits to it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// MJCF file, relative to the spec that names it. Its root body must be a free joint or
    /// the planar triple slide x, slide z, hinge y; every other joint a limited hinge.
    pub file: String,
    /// Attributes replaced before any design scaling, e.g. other joint ranges.
    #[serde(default)]
    pub set: Vec<Target>,
}

/// One design value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamSpec {
    /// Name of the value (a limb), unique in the spec.
    pub name: String,
    /// `[lower, upper]`, with 0 < lower < upper: a scale factor.
    pub bounds: [f32; 2],
    /// The default design value, within the bounds.
    #[serde(default = "one")]
    pub default: f32,
    /// The attributes this value multiplies.
    pub scales: Vec<Target>,
}

fn one() -> f32 {
    1.0
}

/// An attribute of a named MJCF element: `{ geom = "thigh", attr = "size", index = 1 }`.
///
/// Exactly one of `geom`, `body`, `joint`, `motor` names the element. Scaled attributes:
/// geom `pos`, `size`, `fromto`, `mass`; body `pos`; joint `range`; motor `gear`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// A `<geom name=…>`.
    pub geom: Option<String>,
    /// A `<body name=…>`.
    pub body: Option<String>,
    /// A `<joint name=…>`.
    pub joint: Option<String>,
    /// A `<motor name=…>`.
    pub motor: Option<String>,
    /// The attribute.
    pub attr: String,
    /// In `scales`: only this component of the attribute (0-based; default: every one).
    pub index: Option<usize>,
    /// In `model.set`: the attribute's new text.
    pub value: Option<String>,
}

/// How an episode starts; every draw comes from the reset's seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "pose", rename_all = "kebab-case", deny_unknown_fields)]
pub enum StartSpec {
    /// The model's own pose, lifted so that its lowest point is `clearance` above the ground,
    /// plus uniform noise on every position and velocity (Gymnasium's reset).
    Stand {
        /// Half-width of the uniform noise on every qpos and qvel, ≥ 0.
        #[serde(default = "gym_noise")]
        noise: f64,
        /// Height (m) of the lowest point above the ground, ≥ 0.
        #[serde(default)]
        clearance: f64,
    },
    /// Planar bodies: joint angles uniform in ±`joint_angles` (clipped to the limits), then the
    /// body, rigid, laid on flat ground at the pitch where its centre of mass is lowest.
    Rest {
        /// Half-width (rad) of the joint-angle draw, ≥ 0.
        joint_angles: f64,
        /// Root height before the body is laid down (default 0). Only rounding depends on it;
        /// the cheetah keeps its reference's for bit-identical results.
        drop_height: Option<DropHeight>,
    },
}

fn gym_noise() -> f64 {
    5e-3
}

/// `factor` × the largest sum, over `chains`, of the named capsules' half-lengths.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DropHeight {
    /// Multiplier, > 0.
    pub factor: f64,
    /// Lists of capsule geom names.
    pub chains: Vec<Vec<String>>,
}

/// The form of the forward-velocity term.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Forward {
    /// Gymnasium's: weight × (x after − x before) / dt; the healthy bonus only while healthy.
    #[default]
    Linear,
    /// Luck et al.'s: max(weight × root x-velocity, 0), and nothing at all on an unhealthy step.
    Clipped,
}

/// The reward of a step: forward term − `ctrl_cost`·|a|² + `healthy_bonus` while healthy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardSpec {
    /// The forward term's form.
    #[serde(default)]
    pub forward: Forward,
    /// Weight of the forward velocity, finite.
    #[serde(default = "one_f64")]
    pub forward_weight: f64,
    /// Weight of the squared action norm, ≥ 0.
    #[serde(default)]
    pub ctrl_cost: f64,
    /// Reward for every healthy step, finite.
    #[serde(default)]
    pub healthy_bonus: f64,
}

fn one_f64() -> f64 {
    1.0
}

/// Healthy ranges; leaving one ends the episode as terminated. Absent fields are not checked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TerminateSpec {
    /// Torso height range (m), open interval.
    pub z: Option<[f64; 2]>,
    /// Planar bodies: pitch range (rad), open interval.
    pub pitch: Option<[f64; 2]>,
    /// Every position but the root's (x, z or x, y, z) and every velocity must stay below this
    /// in size (Gymnasium's `healthy_state_range`).
    pub state_max: Option<f64>,
    /// Scale the height range by the design's standing height over the default's.
    #[serde(default)]
    pub scale_z: bool,
}

impl TerminateSpec {
    fn any(&self) -> bool {
        self.z.is_some() || self.pitch.is_some() || self.state_max.is_some()
    }
}

/// Control step and episode length.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSpec {
    /// MuJoCo substeps per control step, 1..=100 (the substep is the model's timestep).
    pub frame_skip: usize,
    /// Steps after which an episode is truncated, 1..=100000.
    pub episode_steps: usize,
}

impl Default for SimSpec {
    fn default() -> Self {
        Self { frame_skip: 4, episode_steps: 1000 }
    }
}

/// How the model's root moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Root {
    /// Slide x, slide z, hinge y: qpos 0..3.
    Planar,
    /// A free joint: position then quaternion, qpos 0..7, qvel 0..6.
    Free,
}

impl Root {
    /// MuJoCo joints the root takes (the first non-root joint's index).
    pub fn joints(self) -> usize {
        match self {
            Root::Planar => 3,
            Root::Free => 1,
        }
    }

    /// qpos entries of the root.
    pub fn nq(self) -> usize {
        match self {
            Root::Planar => 3,
            Root::Free => 7,
        }
    }

    /// qvel entries of the root.
    pub fn nv(self) -> usize {
        match self {
            Root::Planar => 3,
            Root::Free => 6,
        }
    }

    /// qpos index of the torso height.
    pub fn z(self) -> usize {
        match self {
            Root::Planar => 1,
            Root::Free => 2,
        }
    }

    /// Observation values describing the root (see [`crate::BodyEnv`]).
    pub fn obs(self) -> usize {
        match self {
            Root::Planar => 5,
            Root::Free => 11,
        }
    }
}

/// A validated body: everything a [`crate::BodyEnv`] needs, shared between envs.
#[derive(Debug)]
pub struct Body {
    /// The spec it came from, with `base` merged in.
    pub spec: BodySpec,
    /// Where it came from: a built-in name or the spec's path.
    pub source: String,
    pub(crate) template: Template,
    pub(crate) space: DesignSpace,
    pub(crate) presets: Vec<Vec<f32>>,
    /// The root's kind.
    pub root: Root,
    /// Actuated (hinge) joints after the root, in model order.
    pub joints: usize,
    /// Actuators.
    pub actuators: usize,
    pub(crate) timestep: f64,
    /// Standing height of the default design (for `terminate.scale_z`).
    pub(crate) default_height: f64,
}

impl Body {
    /// The body's name.
    pub fn name(&self) -> &str {
        &self.spec.name
    }

    /// Names, bounds and default of ξ.
    pub fn design_space(&self) -> &DesignSpace {
        &self.space
    }

    /// The preset designs, default first unless the spec says otherwise.
    pub fn presets(&self) -> &[Vec<f32>] {
        &self.presets
    }

    /// Steps after which an episode is truncated.
    pub fn episode_steps(&self) -> usize {
        self.spec.sim.episode_steps
    }

    /// Whether an episode can end in a terminal state.
    pub fn terminates(&self) -> bool {
        self.spec.terminate.any()
    }

    /// Simulated seconds per control step.
    pub fn dt(&self) -> f64 {
        self.timestep * self.spec.sim.frame_skip as f64
    }

    /// The MJCF model of design `xi`, as MuJoCo compiles it (`xi` is checked first).
    pub fn mjcf(&self, xi: &[f32]) -> Result<String, EnvError> {
        self.space.check(xi)?;
        Ok(self.template.render(xi))
    }

    /// Compiles the model of design `xi` (already checked).
    pub(crate) fn compile(&self, xi: &[f32]) -> Result<MjModel, EnvError> {
        MjModel::from_xml_string(&self.template.render(xi)).map_err(|e| EnvError::Compile(e.to_string()))
    }
}

/// Reads the files a spec names: from disk, or from the shipped bodies compiled in.
pub trait SpecFiles {
    /// The text of `file`, a path as the spec wrote it relative to `dir`.
    fn read(&self, dir: &Path, file: &str) -> Result<String, String>;
}

/// Files on disk.
pub struct Disk;

impl SpecFiles for Disk {
    fn read(&self, dir: &Path, file: &str) -> Result<String, String> {
        let path = dir.join(file);
        std::fs::read_to_string(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))
    }
}

impl BodySpec {
    /// Reads a spec file from disk and validates it.
    pub fn load(path: &Path) -> Result<Arc<Body>, EnvError> {
        let dir = path.parent().unwrap_or(Path::new("."));
        let file = path.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
        Self::load_from(&Disk, dir, &file, &path.display().to_string())
    }

    /// Reads spec `file` in `dir` through `files`, merges its bases, and validates it;
    /// `source` names it in errors.
    pub fn load_from(files: &dyn SpecFiles, dir: &Path, file: &str, source: &str) -> Result<Arc<Body>, EnvError> {
        let err = |field: &str, reason: String| EnvError::Spec { file: source.into(), field: field.into(), reason };
        let text = files.read(dir, file).map_err(|reason| EnvError::SpecRead { file: source.into(), reason })?;
        let (value, model_dir) = merged_toml(files, dir, file, &text, 0).map_err(|(field, reason)| err(&field, reason))?;
        let spec: BodySpec = serde_path_to_error::deserialize(toml::Value::Table(value)).map_err(|e| {
            let field = e.path().to_string();
            err(if field == "." { "(spec)" } else { &field }, e.into_inner().message().to_string())
        })?;
        let model = files.read(&model_dir, &spec.model.file).map_err(|reason| err("model.file", reason))?;
        spec.check(model, source).map(Arc::new)
    }

    /// Validates the spec against its model's text; errors name the field.
    pub fn check(self, model: String, source: &str) -> Result<Body, EnvError> {
        crate::spec_check::check(self, model, source)
    }
}

/// The TOML `text` of spec `file` with its `base` chain merged in, and the directory its
/// `model.file` is relative to.
fn merged_toml(
    files: &dyn SpecFiles,
    dir: &Path,
    file: &str,
    text: &str,
    depth: usize,
) -> Result<(toml::Table, PathBuf), (String, String)> {
    if depth > 8 {
        return Err(("base".into(), "more than 8 bases deep (a cycle?)".into()));
    }
    let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| (format!("(TOML syntax, {file})"), e.message().to_string()))?;
    let own_model = table.get("model").and_then(|m| m.get("file")).is_some();
    let here = dir.join(Path::new(file).parent().unwrap_or(Path::new("")));
    let Some(base) = table.remove("base") else { return Ok((table, here)) };
    let base = base.as_str().ok_or(("base".to_string(), "must be a file name (a string)".to_string()))?.to_string();
    let base_text = files.read(&here, &base).map_err(|e| ("base".to_string(), e))?;
    let (mut merged, base_dir) = merged_toml(files, &here, &base, &base_text, depth + 1)?;
    coadapt_params::merge_tables(&mut merged, &table);
    Ok((merged, if own_model { here } else { base_dir }))
}

impl Target {
    /// The element this target names, or why it does not name exactly one.
    pub(crate) fn element(&self) -> Result<Element<'_>, String> {
        let named: Vec<Element<'_>> = [("geom", &self.geom), ("body", &self.body), ("joint", &self.joint), ("motor", &self.motor)]
            .into_iter()
            .filter_map(|(tag, name)| name.as_deref().map(|name| Element { tag, name }))
            .collect();
        match named.as_slice() {
            [one] => Ok(*one),
            [] => Err("names no element: give one of geom, body, joint, motor".into()),
            _ => Err("names several elements: give exactly one of geom, body, joint, motor".into()),
        }
    }
}
