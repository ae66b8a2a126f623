//! `fresco render ... --expect EXPECT.json`: per-frame bounds a pipeline
//! asserts on a render (reuse ratio, shaded fraction, no non-finite pixel).
//! A violated bound makes the render exit 1, naming every frame and bound.
//!
//! ```json
//! { "rules": [
//!     { "frames": "2-24", "min_reuse_ratio": 0.6, "max_shaded_fraction": 0.25 },
//!     { "max_nonfinite_pixels": 0 }
//! ] }
//! ```
//! A rule without `frames` applies to every rendered frame. `min_reuse_ratio`
//! needs mode `cached`, `max_shaded_fraction` a sparse mode; a rule that asks
//! for a statistic the mode does not produce is a usage error (exit 2,
//! before rendering).

use serde::Deserialize;

use super::frames::FrameList;
use crate::render::{FrameStats, Mode};

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub struct Expect {
    pub rules: Vec<Rule>,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub struct Rule {
    pub frames: Option<String>,
    /// `frames` parsed once by [`Expect::load`].
    #[serde(skip)]
    frame_list: Option<FrameList>,
    pub min_reuse_ratio: Option<f64>,
    pub max_shaded_fraction: Option<f64>,
    pub max_nonfinite_pixels: Option<u64>,
}

impl Expect {
    pub fn load(path: &std::path::Path) -> Result<Expect, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut e: Expect =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        for (i, r) in e.rules.iter_mut().enumerate() {
            if let Some(f) = &r.frames {
                r.frame_list = Some(
                    FrameList::parse(f)
                        .map_err(|m| format!("{}: rules[{i}].frames: {m}", path.display()))?,
                );
            }
        }
        Ok(e)
    }

    /// Loads the rules of a render in `mode`, refusing any the mode cannot meet.
    pub fn load_for(path: &std::path::Path, mode: Mode) -> Result<Expect, String> {
        let e = Expect::load(path)?;
        e.check_mode(mode)
            .map_err(|m| format!("{}: {m}", path.display()))?;
        Ok(e)
    }

    /// The first rule asking for a statistic `mode` does not produce.
    fn check_mode(&self, mode: Mode) -> Result<(), String> {
        let value = serde_json::to_value(mode).unwrap_or_default();
        let name = value.as_str().unwrap_or_default();
        for (i, r) in self.rules.iter().enumerate() {
            if r.min_reuse_ratio.is_some() && mode != Mode::Cached {
                return Err(format!(
                    "rules[{i}].min_reuse_ratio: needs --mode cached (the render is {name})"
                ));
            }
            if r.max_shaded_fraction.is_some() && mode == Mode::Mis {
                return Err(format!(
                    "rules[{i}].max_shaded_fraction: needs a sparse mode, adaptive or cached (the render is {name})"
                ));
            }
        }
        Ok(())
    }

    /// The frame's non-finite pixels (zeroed by the clamp) as a violation,
    /// unless the user allowed them.
    pub fn nonfinite(stats: &FrameStats, allowed: bool) -> Option<String> {
        (stats.nonfinite_pixels > 0 && !allowed).then(|| {
            format!(
                "{} non-finite pixels (zeroed; --allow-nonfinite accepts them)",
                stats.nonfinite_pixels
            )
        })
    }

    /// Every violated bound of one frame, as sentences.
    pub fn check(&self, stats: &FrameStats) -> Vec<String> {
        let sparse = stats.sparse.as_ref();
        self.check_measures(&FrameMeasures {
            frame: stats.frame,
            reuse_ratio: sparse.and_then(|s| s.cache.as_ref()).map(|c| c.reuse_ratio),
            shaded_fraction: sparse.map(|s| s.shaded_fraction),
            nonfinite_pixels: stats.nonfinite_pixels,
        })
    }

    /// The same bounds over the measures a rule reads, wherever they come
    /// from (a frame just rendered, or the stats JSON a farm merged).
    pub fn check_measures(&self, m: &FrameMeasures) -> Vec<String> {
        let mut out = Vec::new();
        for rule in &self.rules {
            let applies = rule.frame_list.as_ref().is_none_or(|f| f.contains(m.frame));
            if !applies {
                continue;
            }
            if let Some(min) = rule.min_reuse_ratio {
                match m.reuse_ratio {
                    Some(r) if r >= min => {}
                    Some(r) => out.push(format!("reuse ratio {r:.4} < {min}")),
                    None => out.push("reuse ratio asked for, but the mode has no cache".into()),
                }
            }
            if let Some(max) = rule.max_shaded_fraction {
                match m.shaded_fraction {
                    Some(f) if f <= max => {}
                    Some(f) => out.push(format!("shaded fraction {f:.4} > {max}")),
                    None => out
                        .push("shaded fraction asked for, but the mode shades every pixel".into()),
                }
            }
            if let Some(max) = rule.max_nonfinite_pixels {
                if m.nonfinite_pixels > max {
                    out.push(format!("{} non-finite pixels > {max}", m.nonfinite_pixels));
                }
            }
        }
        out
    }
}

/// What the rules read of one frame's stats (`None`: the mode does not
/// produce that statistic).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameMeasures {
    pub frame: i64,
    pub reuse_ratio: Option<f64>,
    pub shaded_fraction: Option<f64>,
    pub nonfinite_pixels: u64,
}

impl FrameMeasures {
    /// From a stats JSON (`per_frame` of a summary): `sparse.cache.reuse_ratio`,
    /// `sparse.shaded_fraction`, `nonfinite_pixels`.
    pub fn from_json(stats: &serde_json::Value) -> Option<FrameMeasures> {
        let sparse = stats.get("sparse");
        Some(FrameMeasures {
            frame: stats.get("frame")?.as_i64()?,
            reuse_ratio: sparse
                .and_then(|s| s.get("cache"))
                .and_then(|c| c.get("reuse_ratio"))
                .and_then(|r| r.as_f64()),
            shaded_fraction: sparse
                .and_then(|s| s.get("shaded_fraction"))
                .and_then(|f| f.as_f64()),
            nonfinite_pixels: stats.get("nonfinite_pixels")?.as_u64()?,
        })
    }
}
