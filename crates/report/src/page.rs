//! What the report is made of, before it becomes HTML or Markdown: numbered sections of
//! figures, tables, galleries and "not available" notes, and the writer that puts each figure's
//! files into the output folder.

use crate::ReportError;
use crate::png::svg_to_png;
use std::path::{Path, PathBuf};

/// One figure: its files (the first is shown) and what it shows.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// Title above it.
    pub title: String,
    /// What it shows, how it was computed, and from which runs.
    pub caption: String,
    /// Files relative to the output folder; the first is shown, the rest linked.
    pub files: Vec<String>,
}

/// A table with a caption.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// Title above it.
    pub title: String,
    /// What the cells are.
    pub caption: String,
    /// Column names.
    pub header: Vec<String>,
    /// Cells, row by row.
    pub rows: Vec<Vec<String>>,
}

/// Thumbnails with one caption each.
#[derive(Clone, Debug, PartialEq)]
pub struct Gallery {
    /// Title above it.
    pub title: String,
    /// What the pictures are.
    pub caption: String,
    /// (file relative to the output folder, its caption).
    pub pictures: Vec<(String, String)>,
}

/// One block of a section.
#[derive(Clone, Debug, PartialEq)]
pub enum Item {
    /// A figure.
    Figure(Figure),
    /// A table.
    Table(Table),
    /// A gallery.
    Gallery(Gallery),
    /// The figure cannot be drawn from these runs, and why.
    NotAvailable(String),
}

/// A numbered section (the numbering of issue 5's list).
#[derive(Clone, Debug, PartialEq)]
pub struct Section {
    /// Its heading.
    pub title: String,
    /// Its blocks, in order.
    pub items: Vec<Item>,
}

impl Section {
    /// A section with these items, or the note when there are none.
    pub fn new(title: impl Into<String>, items: Vec<Item>, when_empty: impl FnOnce() -> String) -> Self {
        let items = if items.is_empty() { vec![Item::NotAvailable(when_empty())] } else { items };
        Self { title: title.into(), items }
    }

    /// Every figure of the section.
    pub fn figures(&self) -> impl Iterator<Item = &Figure> {
        self.items.iter().filter_map(|i| match i {
            Item::Figure(f) => Some(f),
            _ => None,
        })
    }
}

/// Writes figure files into the output folder.
pub struct Writer {
    root: PathBuf,
}

impl Writer {
    /// A writer into `root` (created if needed).
    pub fn new(root: &Path) -> Result<Self, ReportError> {
        std::fs::create_dir_all(root).map_err(|e| ReportError::io(root, e))?;
        Ok(Self { root: root.to_path_buf() })
    }

    /// Writes `bytes` to `name` (a path relative to the output folder) and returns the name.
    pub fn file(&self, name: &str, bytes: &[u8]) -> Result<String, ReportError> {
        let path = self.root.join(name);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| ReportError::io(dir, e))?;
        }
        coadapt::fsio::write_atomic(&path, bytes).map_err(|e| ReportError::io(&path, e))?;
        Ok(name.to_string())
    }

    /// Writes a chart as `stem.svg` and `stem.png`; returns a figure showing the SVG.
    pub fn chart(&self, stem: &str, svg: &str, title: impl Into<String>, caption: impl Into<String>) -> Result<Figure, ReportError> {
        let png = svg_to_png(svg).map_err(|e| ReportError::Png { figure: stem.to_string(), source: e })?;
        let files = vec![self.file(&format!("{stem}.svg"), svg.as_bytes())?, self.file(&format!("{stem}.png"), &png)?];
        Ok(Figure { title: title.into(), caption: caption.into(), files })
    }
}

/// A file-name-safe form of a run label or method name.
pub fn slug(text: &str) -> String {
    let s: String = text.chars().map(|c| if c.is_ascii_alphanumeric() || c == '.' || c == '-' { c } else { '_' }).collect();
    s.trim_matches('_').to_string()
}

/// A number with a precision that suits its size.
pub fn num(v: f64) -> String {
    match v.abs() {
        a if !a.is_finite() => "–".into(),
        a if a >= 1000.0 => format!("{v:.0}"),
        a if a >= 100.0 => format!("{v:.1}"),
        a if a >= 1.0 || a == 0.0 => format!("{v:.2}"),
        _ => format!("{v:.3}"),
    }
}

/// The labels of runs, joined for a caption.
pub fn run_list<'a>(labels: impl IntoIterator<Item = &'a str>) -> String {
    labels.into_iter().collect::<Vec<_>>().join(", ")
}
