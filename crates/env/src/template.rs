//! MJCF templates: a model at the default design, and the attribute values a design scales.
//!
//! The model text is kept as written; a design only rewrites the numbers of the scaled
//! attributes (each the default's value × ξ_i, printed in Rust's shortest round-trip form), so
//! a scaled model is exactly the one a user would write by hand.

use crate::spec::{ParamSpec, Target};
use std::ops::Range;

/// A named MJCF element: its tag and `name` attribute.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Element<'a> {
    pub tag: &'static str,
    pub name: &'a str,
}

/// The attributes a design value may scale, per element tag.
const SCALABLE: [(&str, &[&str]); 4] =
    [("geom", &["pos", "size", "fromto", "mass"]), ("body", &["pos"]), ("joint", &["range"]), ("motor", &["gear"])];

/// An error about one field of the spec: (field, reason).
pub(crate) type FieldError = (String, String);

/// One scaled attribute value in the model text.
#[derive(Debug)]
struct Site {
    /// Byte range of the value (between the quotes).
    range: Range<usize>,
    /// The value's components as written.
    tokens: Vec<String>,
    /// The same, as numbers.
    values: Vec<f64>,
    /// Which design value multiplies each component, if any.
    scale: Vec<Option<usize>>,
}

/// An MJCF model whose scaled attributes are rewritten per design.
#[derive(Debug)]
pub(crate) struct Template {
    text: String,
    sites: Vec<Site>,
}

impl Template {
    /// The model `text` with the attributes of `sets` replaced, and the sites that `params`
    /// scale. Errors name the spec field (`model.set[2]`, `design[0].scales[1]`).
    pub fn new(text: &str, sets: &[Target], params: &[ParamSpec]) -> Result<Self, FieldError> {
        let text = apply_sets(text, sets)?;
        let doc = parse(&text)?;
        let mut sites: Vec<Site> = Vec::new();
        for (p, param) in params.iter().enumerate() {
            for (s, target) in param.scales.iter().enumerate() {
                let field = format!("design[{p}].scales[{s}]");
                let at = |reason: String| (field.clone(), reason);
                if target.value.is_some() {
                    return Err(at("`value` belongs in model.set; a scale takes element, attr and index".into()));
                }
                let element = target.element().map_err(at)?;
                check_scalable(element.tag, &target.attr).map_err(at)?;
                let attr = find_attribute(&doc, element, &target.attr).map_err(at)?;
                let range = attr.range_value();
                let site = match sites.iter().position(|site| site.range == range) {
                    Some(i) => &mut sites[i],
                    None => {
                        sites.push(new_site(range, attr.value()).map_err(at)?);
                        sites.last_mut().expect("just pushed")
                    }
                };
                let components = site.values.len();
                let chosen: Vec<usize> = match target.index {
                    Some(i) if i < components => vec![i],
                    Some(i) => return Err(at(format!("index {i} is past the {components} values of {}", describe(element, &target.attr)))),
                    None => (0..components).collect(),
                };
                for c in chosen {
                    if let Some(other) = site.scale[c] {
                        return Err(at(format!(
                            "value {c} of {} is already scaled by `{}`",
                            describe(element, &target.attr),
                            params[other].name
                        )));
                    }
                    site.scale[c] = Some(p);
                }
            }
        }
        sites.sort_by_key(|site| site.range.start);
        Ok(Self { text, sites })
    }

    /// The model text of design `xi` (one value per spec parameter).
    pub fn render(&self, xi: &[f32]) -> String {
        let mut out = String::with_capacity(self.text.len() + 16 * self.sites.len());
        let mut at = 0;
        for site in &self.sites {
            out.push_str(&self.text[at..site.range.start]);
            for (c, token) in site.tokens.iter().enumerate() {
                if c > 0 {
                    out.push(' ');
                }
                match site.scale[c] {
                    Some(p) => out.push_str(&format!("{}", site.values[c] * xi[p] as f64)),
                    None => out.push_str(token),
                }
            }
            at = site.range.end;
        }
        out.push_str(&self.text[at..]);
        out
    }
}

fn parse(text: &str) -> Result<roxmltree::Document<'_>, FieldError> {
    roxmltree::Document::parse(text).map_err(|e| ("model.file".to_string(), format!("not well-formed XML: {e}")))
}

/// `text` with each `model.set` attribute value replaced.
fn apply_sets(text: &str, sets: &[Target]) -> Result<String, FieldError> {
    let doc = parse(text)?;
    let mut edits: Vec<(Range<usize>, &str)> = Vec::with_capacity(sets.len());
    for (i, set) in sets.iter().enumerate() {
        let at = |reason: String| (format!("model.set[{i}]"), reason);
        let value = set.value.as_deref().ok_or_else(|| at("needs `value`, the attribute's new text".into()))?;
        if set.index.is_some() {
            return Err(at("`index` belongs in a design scale; a set replaces the whole value".into()));
        }
        if value.contains(['"', '<', '&']) {
            return Err(at(format!("value {value:?} may not contain a quote, < or &")));
        }
        let element = set.element().map_err(at)?;
        let range = find_attribute(&doc, element, &set.attr).map_err(at)?.range_value();
        if edits.iter().any(|(r, _)| *r == range) {
            return Err(at(format!("{} is set twice", describe(element, &set.attr))));
        }
        edits.push((range, value));
    }
    edits.sort_by_key(|(range, _)| std::cmp::Reverse(range.start));
    let mut text = text.to_string();
    for (range, value) in edits {
        text.replace_range(range, value);
    }
    Ok(text)
}

fn check_scalable(tag: &str, attr: &str) -> Result<(), String> {
    let allowed = SCALABLE.iter().find(|(t, _)| *t == tag).map(|(_, a)| *a).unwrap_or(&[]);
    if allowed.contains(&attr) {
        Ok(())
    } else {
        Err(format!("a design cannot scale {tag} `{attr}`; it scales {tag} {}", allowed.join(", ")))
    }
}

/// The one attribute `attr` of the one element named `element.name`.
fn find_attribute<'a, 'input>(
    doc: &'a roxmltree::Document<'input>,
    element: Element<'_>,
    attr: &str,
) -> Result<roxmltree::Attribute<'a, 'input>, String> {
    let mut found = doc.descendants().filter(|n| n.has_tag_name(element.tag) && n.attribute("name") == Some(element.name));
    let node = found.next().ok_or_else(|| format!("the model has no <{} name=\"{}\">", element.tag, element.name))?;
    if found.next().is_some() {
        return Err(format!("the model has several <{} name=\"{}\">", element.tag, element.name));
    }
    node.attributes().find(|a| a.name() == attr).ok_or_else(|| {
        format!(
            "<{} name=\"{}\"> has no `{attr}` attribute: write its default value in the model to scale or set it",
            element.tag, element.name
        )
    })
}

fn new_site(range: Range<usize>, value: &str) -> Result<Site, String> {
    let tokens: Vec<String> = value.split_whitespace().map(str::to_string).collect();
    let values = tokens
        .iter()
        .map(|t| t.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| format!("value {t:?} of {value:?} is not a finite number")))
        .collect::<Result<Vec<f64>, String>>()?;
    if values.is_empty() {
        return Err("the attribute is empty".into());
    }
    Ok(Site { range, scale: vec![None; values.len()], tokens, values })
}

fn describe(element: Element<'_>, attr: &str) -> String {
    format!("<{} name=\"{}\"> `{attr}`", element.tag, element.name)
}
