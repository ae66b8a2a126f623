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

use super::frames::FrameList;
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

    /// Every violated bound of one frame, as sentences.
    pub fn check(&self, stats: &FrameStats) -> Vec<String> {
        let mut out = Vec::new();
        for rule in &self.rules {
            let applies = rule
                .frame_list
                .as_ref()
                .is_none_or(|f| f.contains(stats.frame));
            if !applies {
                continue;
            }
            let sparse = stats.sparse.as_ref();
            if let Some(min) = rule.min_reuse_ratio {
                match sparse.and_then(|s| s.cache.as_ref()) {
                    Some(c) if c.reuse_ratio >= min => {}
                    Some(c) => out.push(format!("reuse ratio {:.4} < {min}", c.reuse_ratio)),
                    None => out.push("reuse ratio asked for, but the mode has no cache".into()),
                }
            }
            if let Some(max) = rule.max_shaded_fraction {
                match sparse {
                    Some(s) if s.shaded_fraction <= max => {}
                    Some(s) => {
                        out.push(format!("shaded fraction {:.4} > {max}", s.shaded_fraction))
                    }
                    None => out
                        .push("shaded fraction asked for, but the mode shades every pixel".into()),
                }
            }
            if let Some(max) = rule.max_nonfinite_pixels {
                if stats.nonfinite_pixels > max {
                    out.push(format!(
                        "{} non-finite pixels > {max}",
                        stats.nonfinite_pixels
                    ));
                }
            }
        }
        out
    }
}
