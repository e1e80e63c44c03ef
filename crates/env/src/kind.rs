//! The env registry: the shipped bodies by name, or a body spec a user brings by path.

use crate::spec::{Body, BodySpec, SpecFiles};
use crate::{BodyEnv, DesignSpace, Env, EnvError};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::{Arc, OnceLock};

/// Which body to simulate: a shipped spec by name (`half-cheetah`, `walker2d`, …) or a spec
/// file by path (`path/to/body.toml`). Serialised as that name or path.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum EnvKind {
    /// HalfCheetah, ξ ∈ [0.8, 2.0]^6, never terminates: the seed's body (Luck et al.'s joint
    /// ranges and reward), `bodies/half-cheetah.toml`.
    HalfCheetah,
    /// The same HalfCheetah with Gymnasium's joint ranges, `bodies/half-cheetah-gym.toml`.
    HalfCheetahGym,
    /// Walker2d, ξ ∈ [0.5, 1.5]^6, Gymnasium's Walker2d-v5 reward, terminates when it falls,
    /// `bodies/walker2d.toml`.
    Walker2d,
    /// Walker2d with Luck et al.'s clipped reward, `bodies/walker2d-luck.toml`.
    Walker2dLuck,
    /// Hopper, ξ ∈ [0.5, 1.5]^4 over its segment lengths, Gymnasium's Hopper-v5 reward,
    /// `bodies/hopper.toml`.
    Hopper,
    /// Ant (3-D), ξ ∈ [0.5, 1.5]^8 over its leg segments, Gymnasium's Ant-v5 reward without
    /// the contact cost, `bodies/ant.toml`.
    Ant,
    /// A body spec a user brings.
    File(SpecFile),
}

/// A spec file and the body it validated to; equal when the (absolute) paths are.
#[derive(Debug, Clone)]
pub struct SpecFile {
    path: PathBuf,
    body: Arc<Body>,
}

impl PartialEq for SpecFile {
    fn eq(&self, other: &Self) -> bool {
        self.path == other.path
    }
}

impl Eq for SpecFile {}

impl Hash for SpecFile {
    fn hash<H: Hasher>(&self, state: &mut H) {
        self.path.hash(state);
    }
}

/// The shipped spec files, compiled in: (file name, text).
const SHIPPED: [(&str, &str); 10] = [
    ("half-cheetah.toml", include_str!("../../../bodies/half-cheetah.toml")),
    ("half-cheetah-gym.toml", include_str!("../../../bodies/half-cheetah-gym.toml")),
    ("half-cheetah.xml", include_str!("../../../bodies/half-cheetah.xml")),
    ("walker2d.toml", include_str!("../../../bodies/walker2d.toml")),
    ("walker2d-luck.toml", include_str!("../../../bodies/walker2d-luck.toml")),
    ("walker2d.xml", include_str!("../../../bodies/walker2d.xml")),
    ("hopper.toml", include_str!("../../../bodies/hopper.toml")),
    ("hopper.xml", include_str!("../../../bodies/hopper.xml")),
    ("ant.toml", include_str!("../../../bodies/ant.toml")),
    ("ant.xml", include_str!("../../../bodies/ant.xml")),
];

/// The compiled-in files of [`SHIPPED`].
struct Shipped;

impl SpecFiles for Shipped {
    fn read(&self, _dir: &Path, file: &str) -> Result<String, String> {
        SHIPPED.iter().find(|(name, _)| *name == file).map(|(_, text)| text.to_string()).ok_or_else(|| format!("no shipped file {file}"))
    }
}

impl EnvKind {
    /// Every shipped body, for listings and tests.
    pub const SHIPPED: [EnvKind; 6] =
        [EnvKind::HalfCheetah, EnvKind::HalfCheetahGym, EnvKind::Walker2d, EnvKind::Walker2dLuck, EnvKind::Hopper, EnvKind::Ant];

    /// The validated body: parsed once per process for a shipped one.
    pub fn body(&self) -> Arc<Body> {
        static BODIES: [OnceLock<Arc<Body>>; 6] = [const { OnceLock::new() }; 6];
        if let EnvKind::File(file) = self {
            return file.body.clone();
        }
        let index = Self::SHIPPED.iter().position(|k| k == self).expect("every other kind is shipped");
        BODIES[index]
            .get_or_init(|| {
                let file = format!("{}.toml", self.name());
                BodySpec::load_from(&Shipped, Path::new(""), &file, &format!("bodies/{file}")).expect("the shipped specs are valid")
            })
            .clone()
    }

    /// Loads the spec at `path` (relative to the working directory).
    pub fn from_spec(path: &Path) -> Result<Self, EnvError> {
        let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
        let body = BodySpec::load(&absolute)?;
        Ok(EnvKind::File(SpecFile { path: absolute, body }))
    }

    /// The env with its default design.
    pub fn build(&self) -> Box<dyn Env> {
        let body = self.body();
        let xi = body.design_space().default_design().to_vec();
        Box::new(BodyEnv::new(body, &xi).expect("a validated spec compiles at its default design"))
    }

    /// The env with design `xi`; errors name the limb and bound that are violated.
    pub fn build_with(&self, xi: &[f32]) -> Result<Box<dyn Env>, EnvError> {
        Ok(Box::new(BodyEnv::new(self.body(), xi)?))
    }

    /// Names and bounds of the design (without building a model).
    pub fn design_space(&self) -> DesignSpace {
        self.body().design_space().clone()
    }

    /// The spec's preset designs, the first designs of every run.
    pub fn presets(&self) -> Vec<Vec<f32>> {
        self.body().presets().to_vec()
    }

    /// Steps after which the body truncates an episode.
    pub fn episode_steps(&self) -> usize {
        self.body().episode_steps()
    }

    /// Whether episodes can end in a real terminal state (bootstrapping must stop there).
    pub fn terminates(&self) -> bool {
        self.body().terminates()
    }

    /// The MJCF model of design `xi`.
    pub fn mjcf(&self, xi: &[f32]) -> Result<String, EnvError> {
        self.body().mjcf(xi)
    }

    /// The body's name: a shipped body's, or the `name` in a spec file. It names run
    /// directories.
    pub fn name(&self) -> &str {
        match self {
            EnvKind::HalfCheetah => "half-cheetah",
            EnvKind::HalfCheetahGym => "half-cheetah-gym",
            EnvKind::Walker2d => "walker2d",
            EnvKind::Walker2dLuck => "walker2d-luck",
            EnvKind::Hopper => "hopper",
            EnvKind::Ant => "ant",
            EnvKind::File(file) => file.body.name(),
        }
    }

    /// How configs write it: a shipped body's name, or the spec file's absolute path.
    pub fn source(&self) -> String {
        match self {
            EnvKind::File(file) => file.path.display().to_string(),
            shipped => shipped.name().to_string(),
        }
    }
}

impl fmt::Display for EnvKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for EnvKind {
    type Err = EnvError;

    /// A shipped body's name, or a path to a spec file (anything ending in `.toml`).
    fn from_str(s: &str) -> Result<Self, EnvError> {
        if let Some(kind) = Self::SHIPPED.into_iter().find(|k| k.name() == s) {
            return Ok(kind);
        }
        if s.ends_with(".toml") {
            return Self::from_spec(Path::new(s));
        }
        Err(EnvError::UnknownEnv(s.to_string()))
    }
}

impl Serialize for EnvKind {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(&self.source())
    }
}

impl<'de> Deserialize<'de> for EnvKind {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}
