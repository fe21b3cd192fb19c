//! `sarpilot-detector`: the reference detector. It reads frames (a folder of images, a video
//! file, a V4L2 camera), finds hot spots in them (threshold and blobs, `blobs`), and publishes
//! each as an `ImageDetection` on the daemon's `<root>/image-detections`: a box in pixels
//! with the frame's CLOCK_MONOTONIC time, which the daemon places on the ground from the
//! vehicle's pose at that time. Any detector that publishes the same takes its place.

mod blobs;
mod source;

use anyhow::{Context, Result, bail};
use blobs::{Params, Threshold};
use clap::Parser;
use sarpilot::daemon::DaemonConfig;
use sarpilot::ipc;
use sarpilot::report::{ImageDetection, class};
use source::{FfmpegOptions, Input, Source};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The package's configuration, read for the daemon's `[ipc]` and `[camera]`.
const PACKAGE_CONFIG: &str = "/etc/sarpilot/sarpilot.toml";

/// Finds hot spots in thermal frames and publishes them to the sarpilot daemon over iceoryx2
/// (`<root>/image-detections`), for the daemon to place on the ground.
#[derive(Parser)]
#[command(name = "sarpilot-detector", version)]
struct Args {
    /// A folder of .pgm/.pnm/.png frames, read in name order (16-bit files keep 16 bits).
    #[arg(long, value_name = "DIR", group = "source")]
    images: Option<PathBuf>,
    /// A video file, decoded by ffmpeg.
    #[arg(long, value_name = "FILE", group = "source")]
    video: Option<PathBuf>,
    /// A V4L2 camera (/dev/videoN), read by ffmpeg.
    #[arg(long, value_name = "DEVICE", group = "source")]
    camera: Option<PathBuf>,
    /// The daemon's configuration, for its `[ipc] service_root` and `directory` and its
    /// `[camera]` resolution (default: /etc/sarpilot/sarpilot.toml if there is one, else
    /// the built-in defaults; SARPILOT__SECTION__KEY variables apply as for the daemon).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The iceoryx2 service root, in place of the configuration's.
    #[arg(long, value_name = "ROOT")]
    ipc_root: Option<String>,
    /// iceoryx2's directory, in place of the configuration's.
    #[arg(long, value_name = "DIR")]
    ipc_directory: Option<String>,
    /// Frames a second to look at: a folder's files at this pace, a video in real time with
    /// this many of its frames a second, a camera's frames thinned to it; 0: every frame, as
    /// fast as it comes.
    #[arg(long, default_value_t = 10.0, value_parser = non_negative)]
    fps: f64,
    /// ffmpeg's frame size, WIDTHxHEIGHT (default: the configuration's [camera] resolution).
    #[arg(long, value_name = "WxH", value_parser = size)]
    size: Option<(u32, u32)>,
    /// ffmpeg's frames 16 bits a pixel (gray16le, a radiometric camera) rather than 8.
    #[arg(long)]
    sixteen_bits: bool,
    /// The ffmpeg program.
    #[arg(long, default_value = "ffmpeg", value_name = "PROGRAM")]
    ffmpeg: String,
    /// One more ffmpeg argument before its -i (repeat it: --ffmpeg-arg=-input_format
    /// --ffmpeg-arg=yuyv422).
    #[arg(long, value_name = "ARG", allow_hyphen_values = true)]
    ffmpeg_arg: Vec<String>,
    /// Hot at or above this pixel value (absolute), in place of the relative threshold.
    #[arg(long, value_parser = finite)]
    threshold: Option<f64>,
    /// Relative threshold: hot at or above the frame's median plus this many times its
    /// spread (the median absolute deviation, scaled to a standard deviation).
    #[arg(long, default_value_t = 5.0, value_parser = non_negative)]
    sigmas: f64,
    /// Relative threshold: and at least this much above the median (pixel units).
    #[arg(long, default_value_t = 16.0, value_parser = non_negative)]
    min_contrast: f64,
    /// Smallest blob, pixels.
    #[arg(long, default_value_t = 4)]
    min_area: u32,
    /// Largest blob, pixels (a person lying down fills about 700 of a 640-pixel-wide,
    /// 50-degree image from 20 m up, four times that from 10 m).
    #[arg(long, default_value_t = 10_000)]
    max_area: u32,
    /// At most this many blobs a frame, the most confident (the daemon's `[reports]
    /// min_interval_s`, 1 s, lets one detection a second through: the most confident blob
    /// of the first frame after each interval is published).
    #[arg(long, default_value_t = 8)]
    max_per_frame: usize,
    /// Publish only blobs of at least this confidence (0..1).
    #[arg(long, default_value_t = 0.0, value_parser = unit)]
    min_confidence: f64,
    /// This detector's id in the detections.
    #[arg(long, default_value_t = 100)]
    detector_id: u32,
    /// The class the detections carry (1: hot spot, 0: person).
    #[arg(long, default_value_t = class::HOT_SPOT)]
    class: u32,
    /// Seconds to wait for the daemon's status before the first frame (and, after a folder
    /// or a video, before leaving, so the daemon has taken the last detections); 0: none.
    #[arg(long, default_value_t = 10.0, value_parser = non_negative)]
    wait_for_daemon: f64,
    /// Write the manual page into this folder and exit (for the package).
    #[arg(long, value_name = "DIR", hide = true, exclusive = true)]
    man_page: Option<PathBuf>,
}

fn finite(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("{text:?} is not a finite number")),
    }
}

fn non_negative(text: &str) -> Result<f64, String> {
    finite(text).and_then(|v| {
        if v >= 0.0 {
            Ok(v)
        } else {
            Err(format!("{v} is below 0"))
        }
    })
}

fn unit(text: &str) -> Result<f64, String> {
    non_negative(text).and_then(|v| {
        if v <= 1.0 {
            Ok(v)
        } else {
            Err(format!("{v} is above 1"))
        }
    })
}

fn size(text: &str) -> Result<(u32, u32), String> {
    let parsed = text
        .split_once(['x', 'X'])
        .and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)));
    match parsed {
        Some((w, h)) if w > 0 && h > 0 && w <= 16_384 && h <= 16_384 => Ok((w, h)),
        _ => Err(format!(
            "{text:?} is not WIDTHxHEIGHT (1..16384 each), e.g. 640x512"
        )),
    }
}

fn main() {
    if let Err(e) = run(&Args::parse()) {
        eprintln!("sarpilot-detector: {e:#}");
        std::process::exit(1);
    }
}

fn run(args: &Args) -> Result<()> {
    use clap::CommandFactory;
    if let Some(dir) = &args.man_page {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let path = dir.join("sarpilot-detector.1");
        let mut page = Vec::new();
        clap_mangen::Man::new(Args::command()).render(&mut page)?;
        return std::fs::write(&path, page)
            .with_context(|| format!("cannot write {}", path.display()));
    }
    let config = load_config(args)?;
    let root = args
        .ipc_root
        .clone()
        .unwrap_or_else(|| config.ipc.service_root.clone());
    let directory = args
        .ipc_directory
        .clone()
        .unwrap_or_else(|| config.ipc.directory.clone());
    let mut source = open_source(args, &config)?;
    let params = Params {
        threshold: match args.threshold {
            Some(value) => Threshold::Absolute(value),
            None => Threshold::Relative {
                sigmas: args.sigmas,
                min_contrast: args.min_contrast,
            },
        },
        min_area_px: args.min_area,
        max_area_px: args.max_area,
        max_blobs: args.max_per_frame,
    };

    let node = ipc::node(&directory)?;
    // The publisher before the status subscriber: a status the daemon sends after both exist
    // comes after it has connected to the publisher (see `sarpilot::ipc`).
    let sender = ipc::Sender::<ImageDetection>::open(&node, &root, ipc::IMAGE_DETECTIONS)?;
    let status = ipc::status_subscriber(&node, &root)?;
    let wait = Duration::from_secs_f64(args.wait_for_daemon);
    if !wait.is_zero() && !statuses(&node, &status, 2, wait)? {
        eprintln!(
            "sarpilot-detector: no daemon status on {root}/{} within {wait:?}: detecting \
             anyway (detections reach a daemon once it runs)",
            ipc::STATUS
        );
    }
    eprintln!(
        "sarpilot-detector: publishing on {root}/{}{}",
        ipc::IMAGE_DETECTIONS,
        if directory.is_empty() {
            String::new()
        } else {
            format!(" (iceoryx2 in {directory})")
        }
    );

    let period = (args.fps > 0.0).then(|| Duration::from_secs_f64(1.0 / args.fps));
    let paced = matches!(source, Source::Images { .. });
    let mut next_frame = Instant::now();
    // The daemon refuses a sequence number at or below the last it accepted from this
    // detector id (for 10 minutes: `[reports] max_age_s` + `max_future_s`), so a restarted
    // detector must not count from 1 again. Milliseconds since boot start above any number a
    // previous run reached at one detection a second; they wrap after 49 days of uptime.
    let mut sequence = (sarpilot::ipc::monotonic_us() / 1_000) as u32;
    let first_sequence = sequence;
    // And it accepts one detection a detector per `[reports] min_interval_s`: publish no
    // faster (a little slower, for the scheduling of the two processes), and the rest would
    // only be refused and logged as such.
    let interval = Duration::from_secs_f64(config.reports.min_interval_s);
    let interval = if interval.is_zero() {
        interval
    } else {
        interval + Duration::from_millis(50)
    };
    let mut last_sent: Option<Instant> = None;
    let mut checked_size = false;
    while let Some(captured) = source.next_frame()? {
        let frame = &captured.frame;
        if !checked_size {
            checked_size = true;
            warn_on_size(frame.width, frame.height, &config);
        }
        for blob in blobs::detect(frame, &params) {
            if f64::from(blob.confidence) < args.min_confidence {
                continue;
            }
            // Blobs come most confident first: within the interval, the rest wait.
            if last_sent.is_some_and(|at| at.elapsed() < interval) {
                break;
            }
            last_sent = Some(Instant::now());
            sequence = sequence.wrapping_add(1);
            let detection = ImageDetection {
                frame_time_us: captured.time_us,
                detector_id: args.detector_id,
                sequence,
                x_min_px: blob.x_min as f32,
                y_min_px: blob.y_min as f32,
                x_max_px: blob.x_max as f32,
                y_max_px: blob.y_max as f32,
                image_width_px: frame.width,
                image_height_px: frame.height,
                class_id: args.class,
                confidence: blob.confidence,
            };
            let delivered = sender.send(detection)?;
            println!(
                "{}: {} at ({}, {})-({}, {}) px of {}x{}, {} px, confidence {:.2}: detection {} \
                 to {} subscriber(s)",
                captured.name,
                class::name(args.class),
                blob.x_min,
                blob.y_min,
                blob.x_max,
                blob.y_max,
                frame.width,
                frame.height,
                blob.area_px,
                blob.confidence,
                sequence,
                delivered
            );
        }
        // A folder is paced here; ffmpeg paces a video (-re) and a camera paces itself.
        if let Some(period) = period.filter(|_| paced) {
            next_frame += period;
            let now = Instant::now();
            if next_frame > now {
                std::thread::sleep(next_frame - now);
            } else {
                next_frame = now;
            }
        }
    }
    // A publisher's samples leave with it: stay until the daemon has had a full status period
    // to take the last ones.
    if !wait.is_zero() && sequence != first_sequence && !statuses(&node, &status, 2, wait)? {
        eprintln!("sarpilot-detector: no daemon status after the last detection");
    }
    Ok(())
}

fn load_config(args: &Args) -> Result<DaemonConfig> {
    let path = match &args.config {
        Some(path) => Some(path.clone()),
        None => Some(PathBuf::from(PACKAGE_CONFIG)).filter(|p| p.exists()),
    };
    DaemonConfig::load(path.as_deref()).with_context(|| match &path {
        Some(path) => format!("the daemon's configuration {}", path.display()),
        None => "the daemon's built-in configuration".into(),
    })
}

fn open_source(args: &Args, config: &DaemonConfig) -> Result<Source> {
    let input = match (&args.images, &args.video, &args.camera) {
        (Some(dir), _, _) => return Source::images(dir),
        (_, Some(file), _) => Input::Video(file),
        (_, _, Some(device)) => Input::Camera(device),
        _ => bail!("give the frames: --images DIR, --video FILE or --camera DEVICE"),
    };
    let (width, height) = args
        .size
        .unwrap_or((config.camera.width_px, config.camera.height_px));
    Source::ffmpeg(
        input,
        &FfmpegOptions {
            program: &args.ffmpeg,
            width,
            height,
            sixteen_bits: args.sixteen_bits,
            fps: args.fps,
            input_args: &args.ffmpeg_arg,
        },
    )
}

/// The daemon refuses a box from an image that is not its camera's, scaled: said once, at
/// the first frame, rather than in every refusal in its log.
fn warn_on_size(width: u32, height: u32, config: &DaemonConfig) {
    let camera = &config.camera;
    if !camera.enabled {
        eprintln!("sarpilot-detector: [camera] is disabled: the daemon drops image detections");
    }
    let frame = f64::from(width) / f64::from(height);
    let calibrated = f64::from(camera.width_px) / f64::from(camera.height_px.max(1));
    if (frame / calibrated - 1.0).abs() > 0.01 {
        eprintln!(
            "sarpilot-detector: frames are {width}x{height}, not the [camera] {}x{} scaled: \
             the daemon will refuse their boxes",
            camera.width_px, camera.height_px
        );
    }
}

/// Whether `count` status samples arrived within `timeout`.
fn statuses(
    node: &iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    status: &ipc::StatusSubscriber,
    count: usize,
    timeout: Duration,
) -> Result<bool> {
    let deadline = Instant::now() + timeout;
    let mut seen = 0;
    loop {
        while status.receive().context("the daemon's status")?.is_some() {
            seen += 1;
        }
        if seen >= count {
            return Ok(true);
        }
        if Instant::now() >= deadline {
            return Ok(false);
        }
        node.wait(Duration::from_millis(20))
            .context("waiting for the daemon's status")?;
    }
}
