//! `fresco-bench mitsuba SHOT --frame F -o DIR` (also `fresco mitsuba`): one
//! frame as a Mitsuba 3 scene.

use std::path::PathBuf;
use std::process::ExitCode;

use fresco::cli::fail;
use fresco::cli::render::{parse_resolution, write_json};
use fresco::scene::Scene;

use crate::scene_export::{write_scene, MitsubaOptions};

#[derive(clap::Args)]
pub struct MitsubaArgs {
    pub shot: PathBuf,
    #[arg(long, default_value_t = 1)]
    pub frame: i64,
    #[arg(long, default_value = "640x360")]
    pub res: String,
    #[arg(long, default_value_t = 64)]
    pub spp: u32,
    /// Mitsuba sampler plugin (`independent`, `multijitter`, `stratified`, ...).
    #[arg(long, default_value = "multijitter")]
    pub sampler: String,
    /// Output folder (scene.xml, meshes/, export.json).
    #[arg(short, long)]
    pub output: PathBuf,
}

pub fn run(args: MitsubaArgs) -> ExitCode {
    let (width, height) = match parse_resolution(&args.res) {
        Ok(r) => r,
        Err(e) => return fail(e),
    };
    let scene = match Scene::load(&args.shot) {
        Ok(s) => s,
        Err(e) => return fail(e),
    };
    let opts = MitsubaOptions {
        width,
        height,
        spp: args.spp,
        sampler: args.sampler.clone(),
    };
    match write_scene(&scene, args.frame, &args.output, &opts) {
        Ok(export) => {
            if let Err(e) = write_json(&args.output.join("export.json"), &export) {
                return fail(e);
            }
            println!("{}", export.xml.display());
            ExitCode::SUCCESS
        }
        Err(e) => fail(e),
    }
}
