//! Writing viewer canvases: indexed-colour PNG frames and animated GIFs.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::viewer::{Canvas, palette};

/// Why a picture could not be written.
#[derive(Debug, Error)]
pub enum ExportError {
    /// The file could not be created or written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The PNG encoder failed.
    #[error("PNG encoding of {path} failed: {source}")]
    Png {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: png::EncodingError,
    },
    /// The GIF encoder failed.
    #[error("GIF encoding of {path} failed: {source}")]
    Gif {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: gif::EncodingError,
    },
    /// The canvas is too large for the format.
    #[error("{path}: canvas {width}×{height} is too large")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Width, px.
        width: usize,
        /// Height, px.
        height: usize,
    },
}

fn flat_palette() -> Vec<u8> {
    palette().into_iter().flatten().collect()
}

fn create(path: &Path) -> Result<BufWriter<File>, ExportError> {
    File::create(path).map(BufWriter::new).map_err(|source| ExportError::Io { path: path.to_path_buf(), source })
}

/// Writes `canvas` as an indexed-colour PNG.
pub fn write_png(path: &Path, canvas: &Canvas) -> Result<(), ExportError> {
    let too_large = || ExportError::TooLarge { path: path.to_path_buf(), width: canvas.width, height: canvas.height };
    let (w, h) =
        (u32::try_from(canvas.width).map_err(|_| too_large())?, u32::try_from(canvas.height).map_err(|_| too_large())?);
    let png_err = |source| ExportError::Png { path: path.to_path_buf(), source };
    let mut encoder = png::Encoder::new(create(path)?, w, h);
    encoder.set_color(png::ColorType::Indexed);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_palette(flat_palette());
    let mut writer = encoder.write_header().map_err(png_err)?;
    writer.write_image_data(&canvas.pixels).map_err(png_err)?;
    writer.finish().map_err(png_err)
}

/// An animated GIF being written frame by frame.
pub struct GifRecorder {
    encoder: gif::Encoder<BufWriter<File>>,
    path: PathBuf,
    width: u16,
    height: u16,
}

impl core::fmt::Debug for GifRecorder {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("GifRecorder").field("path", &self.path).finish_non_exhaustive()
    }
}

impl GifRecorder {
    /// Starts a looping GIF of `width`×`height` frames at `path`.
    pub fn create(path: &Path, width: usize, height: usize) -> Result<Self, ExportError> {
        let too_large = || ExportError::TooLarge { path: path.to_path_buf(), width, height };
        let (w, h) = (u16::try_from(width).map_err(|_| too_large())?, u16::try_from(height).map_err(|_| too_large())?);
        let gif_err = |source| ExportError::Gif { path: path.to_path_buf(), source };
        let mut encoder = gif::Encoder::new(create(path)?, w, h, &flat_palette()).map_err(gif_err)?;
        encoder.set_repeat(gif::Repeat::Infinite).map_err(gif_err)?;
        Ok(Self { encoder, path: path.to_path_buf(), width: w, height: h })
    }

    /// Appends `canvas`, shown for `delay_cs` hundredths of a second.
    pub fn add(&mut self, canvas: &Canvas, delay_cs: u16) -> Result<(), ExportError> {
        if canvas.width != self.width as usize || canvas.height != self.height as usize {
            return Err(ExportError::TooLarge { path: self.path.clone(), width: canvas.width, height: canvas.height });
        }
        let mut frame = gif::Frame::from_indexed_pixels(self.width, self.height, canvas.pixels.clone(), None);
        frame.delay = delay_cs;
        self.encoder.write_frame(&frame).map_err(|source| ExportError::Gif { path: self.path.clone(), source })
    }
}
