//! A render's frame files written on a thread of their own: the EXR (its
//! compression), the PNG preview and the stats JSON of one frame are
//! written while the next frame renders, instead of holding up the frame
//! loop for a tenth of a second or more at 640x360.
//!
//! A frame is handed over only when the writer has taken the previous one
//! (a rendezvous channel), so at most two frames' images are held at once.
//! Each frame's files are written in the order the frame loop wrote them,
//! the stats JSON last (`--resume` counts a frame as finished by it), each
//! atomically; after the first failure nothing more is written, the frame
//! loop learns it at its next hand-over and stops, and the error is
//! returned once the frames handed over before it are on disk.

use std::path::PathBuf;
use std::sync::mpsc::{sync_channel, SyncSender};

use crate::output::exr::ExrCompression;
use crate::output::{exr, png, write_text, FrameImage, OutputError};

/// What one frame writes.
pub struct FrameFiles {
    pub exr: PathBuf,
    pub image: FrameImage,
    pub compression: ExrCompression,
    /// The PNG preview's path and exposure (none with `--no-preview`).
    pub preview: Option<(PathBuf, f32)>,
    /// The stats JSON's path and text.
    pub stats: (PathBuf, String),
    /// Printed once the files are written (the per-frame line), and the
    /// progress bar advanced.
    pub line: Option<String>,
}

impl FrameFiles {
    fn write(&self) -> Result<(), OutputError> {
        exr::write_frame_with(&self.exr, &self.image, self.compression)?;
        if let Some((path, exposure)) = &self.preview {
            let img = &self.image;
            png::write_preview(path, img.width, img.height, &img.rgb, *exposure)?;
        }
        let (path, text) = &self.stats;
        write_text(path, text)
    }
}

/// Hands frames over to the writer thread.
pub struct Writer {
    sender: SyncSender<FrameFiles>,
}

impl Writer {
    /// Hands `files` over, waiting until the writer has taken the previous
    /// frame's; false once the writer has failed (its error is what
    /// [`with_writer`] returns).
    pub fn write(&self, files: FrameFiles) -> bool {
        self.sender.send(files).is_ok()
    }
}

/// Runs `frames` with a [`Writer`] whose frames a thread of its own writes
/// (`bar` shows each written frame, and prints its line); returns what
/// `frames` returns and, once every frame handed over is written, the first
/// write error.
pub fn with_writer<R>(
    bar: &indicatif::ProgressBar,
    frames: impl FnOnce(&Writer) -> R,
) -> (R, Result<(), OutputError>) {
    std::thread::scope(|scope| {
        let (sender, receiver) = sync_channel::<FrameFiles>(0);
        let thread = scope.spawn(move || {
            for files in receiver {
                files.write()?;
                if let Some(line) = &files.line {
                    if bar.is_hidden() {
                        println!("{line}");
                    } else {
                        bar.println(line);
                    }
                }
                bar.inc(1);
            }
            Ok(())
        });
        let writer = Writer { sender };
        let out = frames(&writer);
        drop(writer);
        let written = thread
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        (out, written)
    })
}
