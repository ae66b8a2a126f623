//! `mis` against Mitsuba 3 at equal spp, the two timed in alternation.
//!
//! The ladders time fresco's runs and Mitsuba's minutes apart, and on a
//! shared machine whose speed drifts by a third within minutes the ratio of
//! two such medians moves by as much as a pass of the engine gains. Here
//! the two renderers take turns on the same frame: Mitsuba's `direct`
//! integrator (`multijitter`) in a Python process that stays loaded
//! (`tools/mitsuba_bench.py --serve`), fresco `mis` in this one, each spp
//! warmed up untimed by both, then `rounds` rounds of one render each, the
//! order flipped every round so that a steady drift falls on both alike.
//! Each round's ratio compares renders seconds apart; their median is the
//! figure to quote, the medians of each side's seconds beside it.

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use serde::Serialize;

use super::median;
use fresco::render::{Mode, RenderParams, Renderer};
use fresco::scene::Scene;

/// One spp of the race.
#[derive(Clone, Debug, Serialize)]
pub struct RaceRow {
    pub spp: u32,
    /// fresco's render stage of each round.
    pub fresco_seconds: Vec<f64>,
    /// Mitsuba's `mi.render` (+ `dr.eval`) of each round.
    pub mitsuba_seconds: Vec<f64>,
}

impl RaceRow {
    /// fresco over Mitsuba, round by round.
    pub fn round_ratios(&self) -> Vec<f64> {
        let rounds = self.fresco_seconds.iter().zip(&self.mitsuba_seconds);
        rounds
            .map(|(ours, theirs)| ours / theirs.max(1e-9))
            .collect()
    }

    pub fn median_ratio(&self) -> f64 {
        median(&self.round_ratios())
    }
}

/// A Mitsuba process that renders the spp it is sent.
struct Server {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

impl Server {
    fn start(s: &RaceSetup) -> Result<Server, String> {
        let mut cmd = Command::new(s.python);
        cmd.arg(s.script)
            .arg("--serve")
            .arg("--variant")
            .arg(s.variant)
            .arg("--scene")
            .arg(format!("multijitter={}", s.xml.display()))
            .arg("--threads")
            .arg(s.threads.to_string())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        if let Some(lib) = s.libllvm {
            cmd.env("DRJIT_LIBLLVM_PATH", lib);
        }
        let mut child = cmd
            .spawn()
            .map_err(|e| format!("{}: {e}", s.python.display()))?;
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            return Err("no pipes to the Mitsuba process".into());
        };
        let mut server = Server {
            child,
            stdin,
            stdout: BufReader::new(stdout),
        };
        let ready = server.read_line()?;
        if !ready.starts_with("ready") {
            return Err(format!("Mitsuba did not load the scene: {ready}"));
        }
        Ok(server)
    }

    fn read_line(&mut self) -> Result<String, String> {
        let mut line = String::new();
        match self.stdout.read_line(&mut line) {
            Ok(0) => Err("the Mitsuba process ended".into()),
            Ok(_) => Ok(line.trim().to_string()),
            Err(e) => Err(format!("reading from the Mitsuba process: {e}")),
        }
    }

    /// Seconds of one render at `spp`.
    fn render(&mut self, spp: u32) -> Result<f64, String> {
        writeln!(self.stdin, "{spp}")
            .map_err(|e| format!("writing to the Mitsuba process: {e}"))?;
        self.stdin
            .flush()
            .map_err(|e| format!("writing to the Mitsuba process: {e}"))?;
        let line = self.read_line()?;
        line.parse::<f64>()
            .map_err(|_| format!("Mitsuba answered '{line}'"))
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// What the race runs: the shot variant both renderers shade alike, its
/// frame, and the Mitsuba side's process.
pub struct RaceSetup<'a> {
    pub scene: &'a Scene,
    pub frame: i64,
    pub width: usize,
    pub height: usize,
    pub seed: u32,
    pub python: &'a Path,
    pub script: &'a Path,
    pub variant: &'a str,
    /// The `multijitter` scene of the frame.
    pub xml: &'a Path,
    pub threads: usize,
    /// Dr.Jit's LLVM library, where it is not found by itself.
    pub libllvm: Option<&'a Path>,
}

/// Seconds of fresco's render stage of `frame` at `spp`, a fresh renderer.
fn fresco_seconds(s: &RaceSetup, spp: u32) -> Result<f64, String> {
    let mut params = RenderParams::new(Mode::Mis, s.width, s.height);
    params.sampling.spp = spp;
    params.sampling.seed = s.seed;
    let mut renderer = Renderer::new(s.scene, params).map_err(|e| e.to_string())?;
    let rendered = renderer.render(s.frame).map_err(|e| e.to_string())?;
    Ok(rendered.stats.seconds.render)
}

/// The race at each of `spp`, `rounds` rounds each (see the module doc).
pub fn race(s: &RaceSetup, spp: &[u32], rounds: usize) -> Result<Vec<RaceRow>, String> {
    let mut server = Server::start(s)?;
    let mut rows = Vec::new();
    for &n in spp {
        // untimed: Dr.Jit compiles kernels for a new sample count
        server.render(n)?;
        fresco_seconds(s, n)?;
        let mut row = RaceRow {
            spp: n,
            fresco_seconds: Vec::new(),
            mitsuba_seconds: Vec::new(),
        };
        for round in 0..rounds.max(1) {
            let (ours, theirs) = if round % 2 == 0 {
                let ours = fresco_seconds(s, n)?;
                (ours, server.render(n)?)
            } else {
                let theirs = server.render(n)?;
                (fresco_seconds(s, n)?, theirs)
            };
            row.fresco_seconds.push(ours);
            row.mitsuba_seconds.push(theirs);
        }
        eprintln!(
            "bench: race: spp {n}: fresco {:.4} s, Mitsuba {:.4} s, ratio {:.2}x (median of {} rounds)",
            median(&row.fresco_seconds),
            median(&row.mitsuba_seconds),
            row.median_ratio(),
            row.fresco_seconds.len()
        );
        rows.push(row);
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    /// A stand-in for `tools/mitsuba_bench.py --serve`: an `sh` script of
    /// `body`, which ignores the arguments the race passes.
    fn fake_server(dir: &Path, body: &str) -> PathBuf {
        let script = dir.join("serve.sh");
        std::fs::write(&script, body).unwrap();
        script
    }

    fn fixture() -> Scene {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
        Scene::load(root.join("fixtures/shots/static.usda")).unwrap()
    }

    fn setup<'a>(scene: &'a Scene, script: &'a Path) -> RaceSetup<'a> {
        RaceSetup {
            scene,
            frame: 1,
            width: 8,
            height: 6,
            seed: 0,
            python: Path::new("/bin/sh"),
            script,
            variant: "llvm_ad_rgb",
            xml: Path::new("scene.xml"),
            threads: 1,
            libllvm: None,
        }
    }

    #[test]
    fn rounds_alternate_after_a_warm_up_and_ratios_are_per_round() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("sent.log");
        let script = fake_server(
            dir.path(),
            &format!(
                "echo ready 0.01\nwhile read spp; do echo \"$spp\" >> {}; echo 0.5; done\n",
                log.display()
            ),
        );
        let scene = fixture();
        let rows = race(&setup(&scene, &script), &[1, 2], 3).unwrap();
        assert_eq!(rows.iter().map(|r| r.spp).collect::<Vec<_>>(), vec![1, 2]);
        for r in &rows {
            assert_eq!(r.mitsuba_seconds, vec![0.5; 3]);
            assert_eq!(r.fresco_seconds.len(), 3);
            for (ratio, ours) in r.round_ratios().iter().zip(&r.fresco_seconds) {
                assert_eq!(*ratio, ours / 0.5);
            }
        }
        // one untimed warm-up, then one render a round, at each spp in turn
        let sent = std::fs::read_to_string(&log).unwrap();
        assert_eq!(sent, "1\n1\n1\n1\n2\n2\n2\n2\n");
    }

    #[test]
    fn a_server_that_fails_ends_the_race_with_its_message() {
        let dir = tempfile::tempdir().unwrap();
        let scene = fixture();
        let failing = fake_server(dir.path(), "echo ready 0.01\nread spp\necho error boom\n");
        let e = race(&setup(&scene, &failing), &[1], 2).unwrap_err();
        assert!(e.contains("boom"), "{e}");
        let unloaded = fake_server(dir.path(), "echo error no such scene\n");
        let e = race(&setup(&scene, &unloaded), &[1], 2).unwrap_err();
        assert!(
            e.contains("did not load") && e.contains("no such scene"),
            "{e}"
        );
    }
}
