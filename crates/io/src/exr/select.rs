//! Choosing the part, the layer (or view) and its channels, and how they become RGB.

use super::color;
use super::Primaries;
use crate::{Error, Result};
use exr::meta::attribute::SampleType;
use exr::meta::header::Header;
use std::collections::HashMap;
use std::path::Path;

/// How the selected channels become RGB.
#[derive(Debug, Clone, Copy)]
pub(super) enum Mode {
    /// R, G, B slots; a missing one reads as 0 (as OpenEXR's `RgbaInputFile` does).
    Rgb([Option<usize>; 3]),
    /// Luminance only, replicated to RGB.
    Luma(usize),
    /// Luminance and chroma, converted with OpenEXR's `YCAtoRGB` and weights `yw`.
    LumaChroma {
        y: usize,
        ry: Option<usize>,
        by: Option<usize>,
        yw: [f32; 3],
    },
}

/// Splits `layer.name` into its layer (or view) prefix and base name.
pub(super) fn split_name(name: &str) -> (&str, &str) {
    name.rsplit_once('.').unwrap_or(("", name))
}

/// The layers of a part in order of first appearance, with their base channel names.
fn layers_of(header: &Header) -> Vec<(String, Vec<String>)> {
    let mut layers: Vec<(String, Vec<String>)> = Vec::new();
    for channel in &header.channels.list {
        let name = channel.name.to_string();
        let (prefix, base) = split_name(&name);
        match layers.iter_mut().find(|(p, _)| p == prefix) {
            Some((_, bases)) => bases.push(base.to_string()),
            None => layers.push((prefix.to_string(), vec![base.to_string()])),
        }
    }
    layers
}

fn is_usable(bases: &[String]) -> bool {
    bases
        .iter()
        .any(|b| matches!(b.as_str(), "R" | "G" | "B" | "Y"))
}

/// The default layer of a part: the un-prefixed one if it has colour, else the first that does.
fn default_layer(header: &Header) -> Option<String> {
    let layers = layers_of(header);
    layers
        .iter()
        .find(|(p, b)| p.is_empty() && is_usable(b))
        .or_else(|| layers.iter().find(|(_, b)| is_usable(b)))
        .map(|(p, _)| p.clone())
}

pub(super) fn part_name(header: &Header) -> Option<String> {
    header
        .own_attributes
        .layer_name
        .as_ref()
        .map(|t| t.to_string())
}

/// A description of every part and its layers, for error messages.
pub(super) fn describe_parts(headers: &[Header]) -> String {
    headers
        .iter()
        .enumerate()
        .map(|(i, h)| {
            let layers: Vec<String> = layers_of(h)
                .iter()
                .map(|(p, b)| {
                    let p = if p.is_empty() {
                        "(default)"
                    } else {
                        p.as_str()
                    };
                    format!("{p} [{}]", b.join(","))
                })
                .collect();
            let name = part_name(h).map(|n| format!(" '{n}'")).unwrap_or_default();
            format!("part {i}{name}: layers {}", layers.join(", "))
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// Chooses the part and layer: `selection` is a part index, a part name or a layer/view
/// prefix (the first view of a `multiView` file also names the un-prefixed channels).
pub(super) fn select(
    path: &Path,
    headers: &[Header],
    selection: Option<&str>,
) -> Result<(usize, String)> {
    let no_colour = |i: usize| {
        Error::unsupported(
            path,
            format!(
                "part {i} has no R, G, B or Y channels (available: {})",
                describe_parts(headers)
            ),
        )
    };
    let Some(sel) = selection else {
        return headers
            .iter()
            .enumerate()
            .find_map(|(i, h)| default_layer(h).map(|l| (i, l)))
            .ok_or_else(|| no_colour(0));
    };
    let whole_part = |i: usize| {
        default_layer(&headers[i])
            .map(|l| (i, l))
            .ok_or_else(|| no_colour(i))
    };
    if let Ok(i) = sel.parse::<usize>() {
        if i < headers.len() {
            return whole_part(i);
        }
    }
    if let Some(i) = headers
        .iter()
        .position(|h| part_name(h).as_deref() == Some(sel))
    {
        return whole_part(i);
    }
    for (i, h) in headers.iter().enumerate() {
        let layers = layers_of(h);
        if layers.iter().any(|(p, _)| p == sel) {
            return Ok((i, sel.to_string()));
        }
        let first_view = h.shared_attributes.other.iter().find_map(|(k, v)| {
            use exr::meta::attribute::AttributeValue;
            match (k.to_string().as_str(), v) {
                ("multiView", AttributeValue::TextVector(views)) => {
                    views.first().map(|t| t.to_string())
                }
                _ => None,
            }
        });
        let first_view = first_view.or_else(|| {
            h.own_attributes
                .multi_view_names
                .as_ref()
                .and_then(|v| v.first().map(|t| t.to_string()))
        });
        if first_view.as_deref() == Some(sel) && layers.iter().any(|(p, _)| p.is_empty()) {
            return Ok((i, String::new()));
        }
    }
    Err(Error::usage(
        path,
        format!(
            "no OpenEXR part, view or layer '{sel}' (select by part index, part name or layer prefix; available: {})",
            describe_parts(headers)
        ),
    ))
}

/// The chosen layer's channels that the reader uses.
pub(super) struct LayerChannels {
    /// Header channel index of each slot.
    pub(super) slots: Vec<usize>,
    /// Sampling `(x, y)` of each slot.
    pub(super) sampling: Vec<(usize, usize)>,
    /// Slot of each base name (`R`, `G`, `B`, `A`, `Y`, `RY`, `BY`).
    by_name: HashMap<String, usize>,
    /// Every channel of the layer, with its type and sampling, for the notes.
    pub(super) names: Vec<String>,
}

impl LayerChannels {
    /// The channels of `header` whose prefix is `layer`.
    pub(super) fn of(header: &Header, layer: &str) -> Self {
        let mut slots = Vec::new();
        let mut sampling = Vec::new();
        let mut by_name = HashMap::new();
        let mut names = Vec::new();
        for (index, c) in header.channels.list.iter().enumerate() {
            let full = c.name.to_string();
            let (prefix, base) = split_name(&full);
            if prefix != layer {
                continue;
            }
            if matches!(base, "R" | "G" | "B" | "A" | "Y" | "RY" | "BY") {
                by_name.insert(base.to_string(), slots.len());
                slots.push(index);
                sampling.push((c.sampling.x(), c.sampling.y()));
            }
            let kind = match c.sample_type {
                SampleType::F16 => "half",
                SampleType::F32 => "float",
                SampleType::U32 => "uint",
            };
            let sub = if (c.sampling.x(), c.sampling.y()) != (1, 1) {
                format!(" {}×{}", c.sampling.x(), c.sampling.y())
            } else {
                String::new()
            };
            names.push(format!("{full} ({kind}{sub})"));
        }
        LayerChannels {
            slots,
            sampling,
            by_name,
            names,
        }
    }

    /// The slot of base name `n`.
    pub(super) fn get(&self, n: &str) -> Option<usize> {
        self.by_name.get(n).copied()
    }

    /// How the channels become RGB; notes what is missing or converted.
    pub(super) fn mode(
        &self,
        path: &Path,
        primaries: Option<Primaries>,
        headers: &[Header],
        notes: &mut Vec<(String, String)>,
    ) -> Result<Mode> {
        let get = |n: &str| self.get(n);
        let file_primaries = primaries.unwrap_or(color::REC709);
        let has_rgb = ["R", "G", "B"].iter().any(|n| get(n).is_some());
        let mode = if has_rgb {
            let rgb = [get("R"), get("G"), get("B")];
            let missing: Vec<&str> = ["R", "G", "B"]
                .iter()
                .zip(rgb)
                .filter(|(_, s)| s.is_none())
                .map(|(n, _)| *n)
                .collect();
            if !missing.is_empty() {
                notes.push((
                    "missing channels".to_string(),
                    format!("{} read as 0", missing.join(", ")),
                ));
            }
            Mode::Rgb(rgb)
        } else if let Some(y) = get("Y") {
            let (ry, by) = (get("RY"), get("BY"));
            if ry.is_none() && by.is_none() {
                Mode::Luma(y)
            } else {
                let yw = color::luminance_weights(&file_primaries).ok_or_else(|| {
                    Error::format(path, "the chromaticities attribute is degenerate", None)
                })?;
                notes.push((
                    "luminance/chroma".to_string(),
                    format!(
                        "Y, RY, BY → RGB (OpenEXR YCAtoRGB, Yw = {:.4}, {:.4}, {:.4}); subsampled chroma upsampled bilinearly",
                        yw[0], yw[1], yw[2]
                    ),
                ));
                Mode::LumaChroma {
                    y,
                    ry,
                    by,
                    yw: yw.map(|v| v as f32),
                }
            }
        } else {
            return Err(Error::unsupported(
                path,
                format!(
                    "layer has no R, G, B or Y channels (available: {})",
                    describe_parts(headers)
                ),
            ));
        };
        Ok(mode)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_split_at_the_last_dot() {
        assert_eq!(split_name("right.Y"), ("right", "Y"));
        assert_eq!(split_name("a.b.R"), ("a.b", "R"));
        assert_eq!(split_name("G"), ("", "G"));
    }
}
