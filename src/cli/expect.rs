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
