//! Where frames come from: a folder of PGM or PNG images in name order, or a video file or a
//! V4L2 camera decoded by an `ffmpeg` child process into raw grey frames on a pipe. Nothing
//! of ffmpeg is linked: the folder needs no ffmpeg at all, the others find it at run time.

use crate::blobs::Frame;
use anyhow::{Context, Result, bail};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};

/// One frame, what to call it in the output, and when it was taken (the host's monotonic
/// clock, microseconds).
pub struct Captured {
    pub frame: Frame,
    pub name: String,
    pub time_us: u64,
}

pub enum Source {
    Images { files: Vec<PathBuf>, next: usize },
    Ffmpeg(Box<FfmpegSource>),
}

/// The extensions a folder's frames may have (case aside).
const IMAGE_EXTENSIONS: [&str; 3] = ["pgm", "pnm", "png"];

impl Source {
    /// Every PGM, PNM and PNG file of `dir`, sorted by name.
    pub fn images(dir: &Path) -> Result<Self> {
        let entries = std::fs::read_dir(dir)
            .with_context(|| format!("cannot read the folder {}", dir.display()))?;
        let mut files = Vec::new();
        for entry in entries {
            let path = entry
                .with_context(|| format!("cannot read the folder {}", dir.display()))?
                .path();
            let is_image = path
                .extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| IMAGE_EXTENSIONS.iter().any(|x| e.eq_ignore_ascii_case(x)));
            if is_image && path.is_file() {
                files.push(path);
            }
        }
        if files.is_empty() {
            bail!("no .pgm, .pnm or .png file in {}", dir.display());
        }
        files.sort();
        Ok(Self::Images { files, next: 0 })
    }

    /// The next frame; `None` at the end of the folder or the video.
    pub fn next_frame(&mut self) -> Result<Option<Captured>> {
        match self {
            Source::Images { files, next } => {
                let Some(path) = files.get(*next) else {
                    return Ok(None);
                };
                *next += 1;
                let time_us = sarpilot::ipc::monotonic_us();
                let frame = decode(path)?;
                let name = path.file_name().map_or_else(
                    || path.display().to_string(),
                    |n| n.to_string_lossy().into(),
                );
                Ok(Some(Captured {
                    frame,
                    name,
                    time_us,
                }))
            }
            Source::Ffmpeg(ffmpeg) => ffmpeg.next_frame(),
        }
    }
}

/// A PGM/PNM or PNG file as a grey frame: 16-bit files keep their 16 bits (a radiometric
/// camera's counts), colour ones are turned to grey.
fn decode(path: &Path) -> Result<Frame> {
    use image::DynamicImage;
    let image = image::open(path).with_context(|| format!("cannot decode {}", path.display()))?;
    let (width, height) = (image.width(), image.height());
    let (pixels, max): (Vec<u16>, u16) = match image {
        DynamicImage::ImageLuma8(grey) => {
            (grey.into_raw().into_iter().map(u16::from).collect(), 255)
        }
        DynamicImage::ImageLuma16(grey) => (grey.into_raw(), u16::MAX),
        other if other.color().bytes_per_pixel() / other.color().channel_count() > 1 => {
            (other.to_luma16().into_raw(), u16::MAX)
        }
        other => (
            other
                .to_luma8()
                .into_raw()
                .into_iter()
                .map(u16::from)
                .collect(),
            255,
        ),
    };
    Frame::new(width, height, pixels, max)
        .with_context(|| format!("{} has no pixels", path.display()))
}

/// What ffmpeg reads.
pub enum Input<'a> {
    Video(&'a Path),
    Camera(&'a Path),
}

/// How ffmpeg is asked for frames.
pub struct FfmpegOptions<'a> {
    /// The program (a name on PATH or a path).
    pub program: &'a str,
    pub width: u32,
    pub height: u32,
    /// 16-bit frames (`gray16le`) rather than 8-bit (`gray`).
    pub sixteen_bits: bool,
    /// Frames a second to keep (ffmpeg's `fps` filter); 0: every frame. A video file is then
    /// read at its own pace (`-re`), as a camera would deliver it; with 0 as fast as it decodes.
    pub fps: f64,
    /// Passed to ffmpeg before `-i` (a camera's `-input_format`, `-video_size`).
    pub input_args: &'a [String],
}

pub struct FfmpegSource {
    child: Child,
    stdout: ChildStdout,
    /// ffmpeg's own messages, read aside so that a chatty ffmpeg never blocks on a full pipe.
    stderr: Option<std::thread::JoinHandle<String>>,
    width: u32,
    height: u32,
    sixteen_bits: bool,
    buffer: Vec<u8>,
    count: u64,
    finished: bool,
}

impl Source {
    pub fn ffmpeg(input: Input<'_>, options: &FfmpegOptions<'_>) -> Result<Self> {
        let mut command = Command::new(options.program);
        command.args(["-hide_banner", "-loglevel", "error", "-nostdin"]);
        let path = match input {
            Input::Video(path) => {
                if options.fps > 0.0 {
                    command.arg("-re");
                }
                path
            }
            Input::Camera(path) => {
                command.args(["-f", "v4l2"]);
                path
            }
        };
        command.args(options.input_args).arg("-i").arg(path);
        let mut filters = Vec::new();
        if options.fps > 0.0 {
            filters.push(format!("fps={}", options.fps));
        }
        // Every frame at the size the detections are given in, so frames split evenly.
        filters.push(format!("scale={}:{}", options.width, options.height));
        command.args(["-vf", &filters.join(",")]);
        let pixel_format = if options.sixteen_bits {
            "gray16le"
        } else {
            "gray"
        };
        command.args(["-an", "-f", "rawvideo", "-pix_fmt", pixel_format, "pipe:1"]);
        command
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        let mut child = command.spawn().map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                anyhow::anyhow!(
                    "{:?} not found: --video and --camera read frames through ffmpeg; install \
                     it (apt install ffmpeg) or give its path with --ffmpeg (--images needs no \
                     ffmpeg)",
                    options.program
                )
            } else {
                anyhow::anyhow!("cannot start {:?}: {e}", options.program)
            }
        })?;
        let stdout = child.stdout.take().context("ffmpeg's output")?;
        let stderr = child.stderr.take().map(|mut pipe| {
            std::thread::spawn(move || {
                let mut text = String::new();
                let _ = pipe.read_to_string(&mut text);
                text
            })
        });
        let bytes = u64::from(options.width)
            * u64::from(options.height)
            * if options.sixteen_bits { 2 } else { 1 };
        let bytes = usize::try_from(bytes).context("the frame size")?;
        Ok(Self::Ffmpeg(Box::new(FfmpegSource {
            child,
            stdout,
            stderr,
            width: options.width,
            height: options.height,
            sixteen_bits: options.sixteen_bits,
            buffer: vec![0; bytes],
            count: 0,
            finished: false,
        })))
    }
}

impl FfmpegSource {
    fn next_frame(&mut self) -> Result<Option<Captured>> {
        if self.finished {
            return Ok(None);
        }
        let filled = read_full(&mut self.stdout, &mut self.buffer)?;
        if filled < self.buffer.len() {
            self.finished = true;
            return self.ended(filled).map(|()| None);
        }
        // The frame is whole once its last byte has left the pipe: as close to its capture as
        // this process can tell (ffmpeg's decoding and scaling come before).
        let time_us = sarpilot::ipc::monotonic_us();
        let pixels: Vec<u16> = if self.sixteen_bits {
            self.buffer
                .chunks_exact(2)
                .map(|b| u16::from_le_bytes([b[0], b[1]]))
                .collect()
        } else {
            self.buffer.iter().map(|&b| u16::from(b)).collect()
        };
        let max = if self.sixteen_bits { u16::MAX } else { 255 };
        let frame = Frame::new(self.width, self.height, pixels, max).context("a frame's size")?;
        self.count += 1;
        Ok(Some(Captured {
            frame,
            name: format!("frame {}", self.count),
            time_us,
        }))
    }

    /// The pipe closed after `filled` bytes of a frame: the end, or ffmpeg's failure.
    fn ended(&mut self, filled: usize) -> Result<()> {
        let status = self.child.wait().context("waiting for ffmpeg")?;
        let messages = self
            .stderr
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default();
        let messages = messages.trim();
        if !status.success() {
            bail!("ffmpeg failed ({status}): {messages}");
        }
        if filled > 0 {
            bail!(
                "ffmpeg's output ended {filled} bytes into a frame of {}",
                self.buffer.len()
            );
        }
        if self.count == 0 {
            bail!("ffmpeg gave no frame: {messages}");
        }
        Ok(())
    }
}

impl Drop for FfmpegSource {
    fn drop(&mut self) {
        // Stopped early (an error, a signal): ffmpeg goes with us.
        if !self.finished {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Reads until `buffer` is full or the pipe ends; returns how many bytes came.
fn read_full(reader: &mut impl Read, buffer: &mut [u8]) -> Result<usize> {
    let mut filled = 0;
    while filled < buffer.len() {
        match reader.read(&mut buffer[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e).context("reading ffmpeg's output"),
        }
    }
    Ok(filled)
}
