//! `fresco compare A.exr B.exr`: error of A against reference B.

use std::path::PathBuf;
use std::process::ExitCode;

use super::fail;
use crate::metrics::compare;
use crate::output::exr::read_channels;

#[derive(clap::Args)]
pub struct CompareArgs {
    /// The image under test.
    pub test: PathBuf,
    /// The reference.
    pub reference: PathBuf,
    /// Optional mask EXR: pixels whose R channel is zero are left out.
    #[arg(long)]
    pub mask: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: CompareArgs) -> ExitCode {
    let load = |p: &PathBuf| read_channels(p).and_then(|c| Ok((c.width, c.height, c.rgb(p)?)));
    let (a, b) = match (load(&args.test), load(&args.reference)) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => return fail(e),
    };
    if (a.0, a.1) != (b.0, b.1) {
        return fail(format!(
            "images differ in size: {}x{} vs {}x{}",
            a.0, a.1, b.0, b.1
        ));
    }
    let mask = match &args.mask {
        Some(m) => match load(m) {
            Ok((w, h, rgb)) if (w, h) == (a.0, a.1) => {
                Some(rgb.iter().map(|p| p[0] != 0.0).collect::<Vec<bool>>())
            }
            Ok(_) => return fail("mask size differs from the images"),
            Err(e) => return fail(e),
        },
        None => None,
    };
    let e = compare(&a.2, &b.2, mask.as_deref());
    if args.json {
        println!("{}", serde_json::to_string_pretty(&e).unwrap_or_default());
    } else {
        println!(
            "rmse {:.6}  display_rmse {:.6}  rel_mse {:.6}  mean_difference {:+.6} ({:+.3}%)  pixels {}",
            e.rmse,
            e.display_rmse,
            e.rel_mse,
            e.mean_difference,
            100.0 * e.mean_relative_difference,
            e.pixels
        );
    }
    ExitCode::SUCCESS
}
