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
//! for a statistic the mode does not produce is itself a violation.

use serde::Deserialize;

use super::frames::parse_frames;
use crate::render::FrameStats;

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub struct Expect {
    pub rules: Vec<Rule>,
}

#[derive(Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields)]
pub struct Rule {
    pub frames: Option<String>,
    pub min_reuse_ratio: Option<f64>,
    pub max_shaded_fraction: Option<f64>,
    pub max_nonfinite_pixels: Option<u64>,
}

impl Expect {
    pub fn load(path: &std::path::Path) -> Result<Expect, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let e: Expect =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        for (i, r) in e.rules.iter().enumerate() {
            if let Some(f) = &r.frames {
                parse_frames(f)
                    .map_err(|m| format!("{}: rules[{i}].frames: {m}", path.display()))?;
            }
        }
        Ok(e)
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
            let applies = match &rule.frames {
                Some(f) => parse_frames(f)
                    .map(|v| v.contains(&m.frame))
                    .unwrap_or(false),
                None => true,
            };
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
