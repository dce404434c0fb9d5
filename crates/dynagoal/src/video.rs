//! Videos of episodes: frames from the envs crate's MuJoCo renderer, written as an animated GIF
//! (the `gif` crate) or an MP4 (piped to `ffmpeg` when it is on PATH).

use anyhow::{Context, bail};
use clap::Args;
use dynagoal_envs::render::{Frame, Renderable, Renderer};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};

/// Frame size and rate of a video.
#[derive(Args, Clone, Debug)]
pub struct FrameArgs {
    /// Frame width in pixels.
    #[arg(long, default_value_t = 480)]
    pub width: u32,
    /// Frame height in pixels.
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Frames per second (at most 50, GIF's finest delay); default: real time, or 50 for envs
    /// that step faster (PointMaze's 100 steps a second then play at half speed).
    #[arg(long)]
    pub fps: Option<u32>,
    /// Keep every Nth step's frame (and each episode's first and last), for shorter files.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub every: usize,
}

impl FrameArgs {
    /// Whether the frame after step `step` (0: the reset) is kept.
    pub fn keeps(&self, step: usize, last: bool) -> bool {
        last || step.is_multiple_of(self.every.max(1))
    }
}

/// The GIF delay unit: a hundredth of a second.
const GIF_TICKS_PER_SECOND: u32 = 100;
/// NeuQuant's sampling factor (1 best, 30 fastest); 10 is the `gif` crate's default.
const NEUQUANT_SAMPLING: i32 = 10;
/// Palette entries NeuQuant chooses; the rest of the 256 are the fixed marker reds.
const NEUQUANT_COLOURS: usize = 240;
/// Shades of the goal markers' red (both Fetch's and AntMaze's are `rgba="1 0 0 .."`), from
/// shadow to highlight. NeuQuant gives no entry to a colour that covers a few dozen pixels of a
/// frame, so without these the marker turns grey or black in the GIF.
const MARKER_REDS: usize = 256 - NEUQUANT_COLOURS;

enum Sink {
    Gif(gif::Encoder<BufWriter<std::fs::File>>),
    Mp4 { ffmpeg: Child, input: ChildStdin },
}

/// Renders an env's states and appends them to a video file.
pub struct VideoRecorder {
    renderer: Renderer,
    sink: Sink,
    path: PathBuf,
    delay_ticks: u16,
    frames: usize,
}

impl VideoRecorder {
    /// Opens `path` (`.gif` or `.mp4`) for frames of `env`; `dt` is the env's step in seconds.
    /// Where the renderer cannot start, the error names what is missing and nothing is written.
    pub fn create(
        path: &Path,
        frame: &FrameArgs,
        dt: f64,
        env: &mut dyn Renderable,
    ) -> anyhow::Result<Self> {
        let fps = frame
            .fps
            .unwrap_or_else(|| (1.0 / dt).round().clamp(1.0, 50.0) as u32);
        if !(1..=50).contains(&fps) {
            bail!("--fps {fps}: must be between 1 and 50");
        }
        let extension = path
            .extension()
            .and_then(|extension| extension.to_str())
            .map(str::to_ascii_lowercase);
        // The renderer first: where it cannot start, no empty file is left behind.
        let renderer = Renderer::new(env, frame.width, frame.height)?;
        let sink = match extension.as_deref() {
            Some("gif") => {
                let (width, height) = gif_size(frame)?;
                let file = std::fs::File::create(path)
                    .with_context(|| format!("cannot create {}", path.display()))?;
                let mut encoder = gif::Encoder::new(BufWriter::new(file), width, height, &[])?;
                encoder.set_repeat(gif::Repeat::Infinite)?;
                Sink::Gif(encoder)
            }
            Some("mp4") => start_ffmpeg(path, frame, fps)?,
            _ => bail!(
                "--video {}: the name must end in .gif (animated GIF) or .mp4 (needs ffmpeg)",
                path.display()
            ),
        };
        Ok(Self {
            renderer,
            sink,
            path: path.to_path_buf(),
            delay_ticks: (GIF_TICKS_PER_SECOND as f64 / f64::from(fps)).round() as u16,
            frames: 0,
        })
    }

    /// Renders `env`'s current state with `caption` in the top-left corner and appends it.
    pub fn record(&mut self, env: &mut dyn Renderable, caption: &str) -> anyhow::Result<()> {
        let frame = self.renderer.render(env, caption)?;
        self.write(&frame)
            .with_context(|| format!("cannot write {}", self.path.display()))?;
        self.frames += 1;
        Ok(())
    }

    fn write(&mut self, frame: &Frame) -> anyhow::Result<()> {
        match &mut self.sink {
            Sink::Gif(encoder) => {
                let (palette, indices) = quantise(&frame.rgb);
                // The size was checked to fit u16 when the encoder was made.
                let mut gif_frame = gif::Frame::from_palette_pixels(
                    frame.width as u16,
                    frame.height as u16,
                    indices,
                    palette,
                    None,
                );
                gif_frame.delay = self.delay_ticks;
                encoder.write_frame(&gif_frame)?;
            }
            Sink::Mp4 { input, .. } => input.write_all(&frame.rgb)?,
        }
        Ok(())
    }

    /// Finishes the file; returns how many frames it holds.
    pub fn finish(self) -> anyhow::Result<usize> {
        let context = || format!("cannot finish {}", self.path.display());
        match self.sink {
            Sink::Gif(encoder) => {
                encoder.into_inner().with_context(context)?.flush()?;
            }
            Sink::Mp4 { mut ffmpeg, input } => {
                drop(input);
                let status = ffmpeg.wait().with_context(context)?;
                if !status.success() {
                    bail!("ffmpeg failed ({status}) writing {}", self.path.display());
                }
            }
        }
        Ok(self.frames)
    }
}

/// A 256-colour palette for an RGB frame (NeuQuant's plus the marker reds) and each pixel's
/// nearest entry.
fn quantise(rgb: &[u8]) -> (Vec<u8>, Vec<u8>) {
    let rgba: Vec<u8> = rgb
        .chunks_exact(3)
        .flat_map(|pixel| [pixel[0], pixel[1], pixel[2], u8::MAX])
        .collect();
    let neuquant = color_quant::NeuQuant::new(NEUQUANT_SAMPLING, NEUQUANT_COLOURS, &rgba);
    let mut palette = neuquant.color_map_rgb();
    for shade in 0..MARKER_REDS {
        let red = 60 + (195 * shade / (MARKER_REDS - 1)) as u8;
        palette.extend_from_slice(&[red, red / 12, red / 12]);
    }
    let entries: Vec<[i32; 3]> = palette
        .chunks_exact(3)
        .map(|entry| [entry[0], entry[1], entry[2]].map(i32::from))
        .collect();
    // Rendered frames repeat colours a lot; remember each colour's entry.
    let mut nearest = std::collections::HashMap::new();
    let indices = rgb
        .chunks_exact(3)
        .map(|pixel| {
            *nearest
                .entry([pixel[0], pixel[1], pixel[2]])
                .or_insert_with(|| {
                    let pixel = [pixel[0], pixel[1], pixel[2]].map(i32::from);
                    let distance = |entry: &[i32; 3]| -> i32 {
                        (0..3).map(|i| (entry[i] - pixel[i]).pow(2)).sum()
                    };
                    (0..entries.len())
                        .min_by_key(|&index| distance(&entries[index]))
                        .unwrap_or(0) as u8
                })
        })
        .collect();
    (palette, indices)
}

fn gif_size(frame: &FrameArgs) -> anyhow::Result<(u16, u16)> {
    match (u16::try_from(frame.width), u16::try_from(frame.height)) {
        (Ok(width), Ok(height)) => Ok((width, height)),
        _ => bail!("a GIF is at most 65535 pixels a side"),
    }
}

fn start_ffmpeg(path: &Path, frame: &FrameArgs, fps: u32) -> anyhow::Result<Sink> {
    if !frame.width.is_multiple_of(2) || !frame.height.is_multiple_of(2) {
        bail!("an MP4 needs an even --width and --height (yuv420p)");
    }
    let mut ffmpeg = Command::new("ffmpeg")
        .args([
            "-loglevel",
            "error",
            "-y",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
        ])
        .args(["-s", &format!("{}x{}", frame.width, frame.height)])
        .args(["-r", &fps.to_string(), "-i", "-", "-pix_fmt", "yuv420p"])
        .arg(path)
        .stdin(Stdio::piped())
        .spawn()
        .map_err(|error| {
            anyhow::anyhow!(
                "an MP4 needs ffmpeg on PATH ({error}); install it (apt-get install ffmpeg) \
                 or write a .gif"
            )
        })?;
    let input = ffmpeg.stdin.take().context("ffmpeg has no stdin")?;
    Ok(Sink::Mp4 { ffmpeg, input })
}

/// The two-line caption of a frame: what is shown, and whether the goal is reached.
pub fn caption(title: &str, step: usize, is_success: Option<bool>) -> String {
    let state = match is_success {
        None => "start",
        Some(true) => "success",
        Some(false) => "not reached",
    };
    format!("{title}\nstep {step}: {state}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_small_red_marker_keeps_its_colour_in_the_palette() {
        // A smooth green-grey scene (many colours) with a 4 x 4 red marker.
        let (width, height) = (120, 90);
        let mut rgb = Vec::new();
        for row in 0..height {
            for column in 0..width {
                let red_marker = (50..54).contains(&column) && (40..44).contains(&row);
                rgb.extend_from_slice(&match red_marker {
                    true => [230, 12, 10],
                    false => [
                        (column * 2) as u8,
                        120 + (row / 2) as u8,
                        (column + row) as u8,
                    ],
                });
            }
        }
        let (palette, indices) = quantise(&rgb);
        assert_eq!(palette.len(), 3 * 256);
        assert_eq!(indices.len(), width * height);
        let colour = |index: u8| &palette[3 * index as usize..3 * index as usize + 3];
        let marker = colour(indices[41 * width + 51]);
        assert!(
            marker[0] > 200 && marker[1] < 30 && marker[2] < 30,
            "{marker:?}"
        );
        let background = colour(indices[10 * width + 100]);
        let original = &rgb[3 * (10 * width + 100)..3 * (10 * width + 100) + 3];
        let error: i32 = (0..3)
            .map(|i| (i32::from(background[i]) - i32::from(original[i])).abs())
            .sum();
        assert!(error < 30, "{background:?} vs {original:?}");
    }
}
