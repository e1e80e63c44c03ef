//! safetensors I/O for checkpoints and policies (F32 tensors only).

use std::borrow::Cow;
use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::io::Write;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, View};

use crate::error::NnError;

/// A tensor to save: its checkpoint name, shape and row-major values (borrowed from the owner).
#[derive(Clone, Debug, PartialEq)]
pub struct NamedTensor<'a> {
    /// Checkpoint key, e.g. `qf1.fc0.weight`.
    pub name: String,
    /// Shape; its product must equal `data.len()`.
    pub shape: Vec<usize>,
    /// Values, row-major.
    pub data: &'a [f32],
}

/// Loaded tensors by name: `(shape, values)`.
pub type TensorMap = BTreeMap<String, (Vec<usize>, Vec<f32>)>;

/// A [`NamedTensor`] as safetensors' writer sees it.
struct F32View<'t, 'a>(&'t NamedTensor<'a>);

impl View for F32View<'_, '_> {
    fn dtype(&self) -> Dtype {
        Dtype::F32
    }

    fn shape(&self) -> &[usize] {
        &self.0.shape
    }

    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Owned(self.0.data.iter().flat_map(|v| v.to_le_bytes()).collect())
    }

    fn data_len(&self) -> usize {
        self.0.data.len() * 4
    }
}

/// Serialises `tensors` to safetensors bytes (names must be unique, shapes must match data).
pub fn to_safetensors_bytes(tensors: &[NamedTensor<'_>]) -> Result<Vec<u8>, NnError> {
    let mut names = BTreeSet::new();
    for t in tensors {
        if !names.insert(t.name.as_str()) {
            return Err(NnError::Duplicate { name: t.name.clone() });
        }
        if t.shape.iter().product::<usize>() != t.data.len() {
            return Err(NnError::Shape { name: t.name.clone(), expected: vec![t.data.len()], found: t.shape.clone() });
        }
    }
    let views = tensors.iter().map(|t| (t.name.as_str(), F32View(t)));
    safetensors::serialize(views, None).map_err(|e| NnError::Format(e.to_string()))
}

/// Parses safetensors bytes; every tensor must be F32. Malformed or truncated bytes are an
/// error, never a panic.
pub fn from_safetensors_bytes(bytes: &[u8]) -> Result<TensorMap, NnError> {
    let st = SafeTensors::deserialize(bytes).map_err(|e| NnError::Format(e.to_string()))?;
    st.iter()
        .map(|(name, view)| {
            if view.dtype() != Dtype::F32 {
                return Err(NnError::Dtype { name: name.to_owned(), dtype: format!("{:?}", view.dtype()) });
            }
            let values = view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
            Ok((name.to_owned(), (view.shape().to_vec(), values)))
        })
        .collect()
}

/// Writes `tensors` to `path` atomically: a temporary file in the same folder, fsync, rename,
/// then fsync of the folder, so a crash leaves either the old file or the new one.
pub fn save_safetensors(path: &Path, tensors: &[NamedTensor<'_>]) -> Result<(), NnError> {
    let bytes = to_safetensors_bytes(tensors)?;
    fn io<'p>(op: &'static str, p: &'p Path) -> impl FnOnce(std::io::Error) -> NnError + 'p {
        move |source| NnError::Io { op, path: p.to_owned(), source }
    }
    let file_name = path.file_name().ok_or_else(|| NnError::Io {
        op: "save",
        path: path.to_owned(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "path has no file name"),
    })?;
    let tmp = path.with_file_name(format!(".{}.tmp", file_name.to_string_lossy()));
    let mut file = fs::File::create(&tmp).map_err(io("create", &tmp))?;
    file.write_all(&bytes).map_err(io("write", &tmp))?;
    file.sync_all().map_err(io("fsync", &tmp))?;
    drop(file);
    fs::rename(&tmp, path).map_err(io("rename", path))?;
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    fs::File::open(dir).and_then(|d| d.sync_all()).map_err(io("fsync", dir))
}

/// Reads a safetensors file written by [`save_safetensors`] (or by torch's `safetensors`).
pub fn load_safetensors(path: &Path) -> Result<TensorMap, NnError> {
    let bytes = fs::read(path).map_err(|source| NnError::Io { op: "read", path: path.to_owned(), source })?;
    from_safetensors_bytes(&bytes)
}

/// Checkpoint name of layer `l` of `n`: rlkit's `fc{l}` for hidden layers, `last_fc` at the end.
pub(crate) fn layer_name(l: usize, n: usize) -> String {
    if l + 1 == n { "last_fc".to_owned() } else { format!("fc{l}") }
}

/// `prefix.name`, or `name` alone for an empty prefix.
pub(crate) fn join_key(prefix: &str, name: &str) -> String {
    if prefix.is_empty() { name.to_owned() } else { format!("{prefix}.{name}") }
}

/// The values of tensor `name`, which must have `shape`.
pub(crate) fn lookup<'m>(tensors: &'m TensorMap, name: &str, shape: &[usize]) -> Result<&'m [f32], NnError> {
    let (found, data) = tensors.get(name).ok_or_else(|| NnError::Missing { name: name.to_owned() })?;
    if found != shape || data.len() != shape.iter().product::<usize>() {
        return Err(NnError::Shape { name: name.to_owned(), expected: shape.to_vec(), found: found.clone() });
    }
    Ok(data)
}
