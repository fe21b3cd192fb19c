//! The thermal hot-spot detector: pixels over a threshold, grouped into 8-connected blobs,
//! kept when their area is plausible, scored by their contrast against the background.

/// One grey frame, 8 or 16 bits a pixel, row by row from the top-left corner.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    /// One value a pixel, `width * height` of them.
    pub pixels: Vec<u16>,
    /// The largest value a pixel can take: 255 for 8-bit frames, 65535 for 16-bit ones.
    pub max: u16,
}

impl Frame {
    /// `None` if `pixels` does not hold `width * height` values.
    pub fn new(width: u32, height: u32, pixels: Vec<u16>, max: u16) -> Option<Self> {
        let count = usize::try_from(u64::from(width) * u64::from(height)).ok()?;
        (pixels.len() == count && count > 0).then_some(Self {
            width,
            height,
            pixels,
            max,
        })
    }
}

/// Which pixels are hot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Threshold {
    /// At or above this value, in the frame's own units (a radiometric camera's counts).
    Absolute(f64),
    /// At or above the frame's median plus `sigmas` times its spread (1.4826 x the median
    /// absolute deviation, the standard deviation of Gaussian noise), and at least
    /// `min_contrast` above the median. The median and the deviation from it are used rather
    /// than the mean and standard deviation so that a large warm object does not raise the
    /// threshold that should find it; the floor keeps a flat frame (spread 0) from turning
    /// its least noise into detections.
    Relative { sigmas: f64, min_contrast: f64 },
}

/// What a blob must be to count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    pub threshold: Threshold,
    /// Blobs smaller than this many pixels are noise (a hot pixel, a glint).
    pub min_area_px: u32,
    /// Blobs larger than this are not a person seen from the air (a sunlit roof, a road).
    pub max_area_px: u32,
    /// At most this many blobs a frame, the most confident first.
    pub max_blobs: usize,
}

/// A hot blob.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Blob {
    /// The box around it, in pixels: the first column and row it covers, and one past the
    /// last (so a blob of one pixel at (3, 4) is (3, 4)-(4, 5), the pixel's own square).
    pub x_min: u32,
    pub y_min: u32,
    pub x_max: u32,
    pub y_max: u32,
    pub area_px: u32,
    /// Its hottest pixel.
    pub peak: u16,
    /// In [0, 1): 1 - (threshold - background) / (peak - background), the share of the
    /// blob's contrast that is above the threshold's. A blob just over the threshold scores
    /// near 0, one twice as far above the background as the threshold 0.5, three times 0.67.
    pub confidence: f32,
}

/// The background and the threshold a frame's statistics give.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Levels {
    /// The frame's median: what most of the ground is.
    pub background: f64,
    pub threshold: f64,
}

/// The median and the median absolute deviation, from a histogram (one pass over the
/// pixels, one over the values).
fn median_and_mad(frame: &Frame) -> (f64, f64) {
    let bins = usize::from(frame.max) + 1;
    let mut histogram = vec![0u32; bins];
    for &p in &frame.pixels {
        // A value above `max` (a decoder's odd file) counts as `max`.
        histogram[usize::from(p).min(bins - 1)] += 1;
    }
    let n = frame.pixels.len() as u64;
    let median = nth_value(&histogram, n.div_ceil(2));
    let mut deviations = vec![0u32; bins];
    for (value, &count) in histogram.iter().enumerate() {
        deviations[value.abs_diff(median)] += count;
    }
    let mad = nth_value(&deviations, n.div_ceil(2));
    (median as f64, mad as f64)
}

/// The value of the `rank`-th smallest sample (from 1) in a histogram.
fn nth_value(histogram: &[u32], rank: u64) -> usize {
    let mut seen = 0u64;
    for (value, &count) in histogram.iter().enumerate() {
        seen += u64::from(count);
        if seen >= rank {
            return value;
        }
    }
    histogram.len().saturating_sub(1)
}

pub fn levels(frame: &Frame, threshold: Threshold) -> Levels {
    let (median, mad) = median_and_mad(frame);
    let threshold = match threshold {
        Threshold::Absolute(value) => value,
        Threshold::Relative {
            sigmas,
            min_contrast,
        } => median + (sigmas * 1.4826 * mad).max(min_contrast),
    };
    Levels {
        background: median,
        threshold,
    }
}

/// The hot blobs of a frame, the most confident first.
pub fn detect(frame: &Frame, params: &Params) -> Vec<Blob> {
    let levels = levels(frame, params.threshold);
    let (w, h) = (frame.width as usize, frame.height as usize);
    let hot = |i: usize| f64::from(frame.pixels[i]) >= levels.threshold;
    // Every pixel is looked at once as a seed and once when its blob takes it.
    let mut taken = vec![false; frame.pixels.len()];
    let mut stack = Vec::new();
    let mut blobs = Vec::new();
    for seed in 0..frame.pixels.len() {
        if taken[seed] || !hot(seed) {
            continue;
        }
        taken[seed] = true;
        stack.push(seed);
        let (mut x_min, mut y_min, mut x_max, mut y_max) = (w, h, 0, 0);
        let (mut area, mut peak) = (0u32, 0u16);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            x_min = x_min.min(x);
            x_max = x_max.max(x);
            y_min = y_min.min(y);
            y_max = y_max.max(y);
            area = area.saturating_add(1);
            peak = peak.max(frame.pixels[i]);
            for ny in y.saturating_sub(1)..=(y + 1).min(h - 1) {
                for nx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                    let j = ny * w + nx;
                    if !taken[j] && hot(j) {
                        taken[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        if area < params.min_area_px || area > params.max_area_px {
            continue;
        }
        blobs.push(Blob {
            x_min: x_min as u32,
            y_min: y_min as u32,
            x_max: x_max as u32 + 1,
            y_max: y_max as u32 + 1,
            area_px: area,
            peak,
            confidence: confidence(f64::from(peak), levels),
        });
    }
    blobs.sort_by(|a, b| b.confidence.total_cmp(&a.confidence));
    blobs.truncate(params.max_blobs);
    blobs
}

fn confidence(peak: f64, levels: Levels) -> f32 {
    let contrast = peak - levels.background;
    // An absolute threshold at or under the background: every blob is as sure as its peak
    // is above it, which says nothing; call it certain only if it stands out at all.
    let needed = (levels.threshold - levels.background).max(1.0);
    if contrast <= needed {
        return 0.0;
    }
    (1.0 - needed / contrast).clamp(0.0, 1.0) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: u32 = 160;
    const H: u32 = 128;

    fn flat(level: u16) -> Frame {
        Frame::new(W, H, vec![level; (W * H) as usize], 255).expect("frame")
    }

    /// A disc of radius `r` pixels at `value`, centred on the pixel (cx, cy).
    fn spot(frame: &mut Frame, cx: u32, cy: u32, r: u32, value: u16) {
        for y in cy - r..=cy + r {
            for x in cx - r..=cx + r {
                let (dx, dy) = (x.abs_diff(cx), y.abs_diff(cy));
                if dx * dx + dy * dy <= r * r {
                    frame.pixels[(y * W + x) as usize] = value;
                }
            }
        }
    }

    /// Reproducible noise of amplitude `amplitude` around `level`: a 64-bit LCG, no crate.
    fn noisy(level: u16, amplitude: u16, seed: u64) -> Frame {
        let mut state = seed;
        let mut frame = flat(level);
        for p in &mut frame.pixels {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            let r = ((state >> 33) % u64::from(2 * amplitude + 1)) as u16;
            *p = level - amplitude + r;
        }
        frame
    }

    fn params() -> Params {
        Params {
            threshold: Threshold::Relative {
                sigmas: 5.0,
                min_contrast: 16.0,
            },
            min_area_px: 4,
            max_area_px: 2_000,
            max_blobs: 8,
        }
    }

    #[test]
    fn a_hot_spot_is_found_at_its_box() {
        let mut frame = noisy(80, 4, 1);
        spot(&mut frame, 100, 40, 3, 200);
        let blobs = detect(&frame, &params());
        assert_eq!(blobs.len(), 1, "{blobs:?}");
        let b = blobs[0];
        assert_eq!((b.x_min, b.y_min, b.x_max, b.y_max), (97, 37, 104, 44));
        assert_eq!(b.area_px, 29);
        assert_eq!(b.peak, 200);
        // 120 above an 80 background, the threshold about 25 above it.
        assert!(b.confidence > 0.7 && b.confidence < 0.9, "{b:?}");
    }

    #[test]
    fn a_flat_frame_gives_nothing() {
        for level in [0, 80, 255] {
            assert_eq!(detect(&flat(level), &params()), vec![], "level {level}");
        }
    }

    #[test]
    fn noise_below_the_threshold_gives_nothing() {
        for seed in 0..5 {
            let frame = noisy(80, 10, seed);
            assert_eq!(detect(&frame, &params()), vec![], "seed {seed}");
        }
        // An absolute threshold over the noise's highest value.
        let absolute = Params {
            threshold: Threshold::Absolute(91.0),
            min_area_px: 1,
            ..params()
        };
        assert_eq!(detect(&noisy(80, 10, 9), &absolute), vec![]);
    }

    #[test]
    fn two_spots_give_two_blobs_the_hotter_first() {
        let mut frame = noisy(60, 3, 2);
        spot(&mut frame, 30, 30, 2, 150);
        spot(&mut frame, 120, 90, 4, 230);
        let blobs = detect(&frame, &params());
        assert_eq!(blobs.len(), 2, "{blobs:?}");
        assert_eq!((blobs[0].x_min, blobs[0].y_min), (116, 86));
        assert_eq!((blobs[1].x_min, blobs[1].y_min), (28, 28));
        assert!(blobs[0].confidence > blobs[1].confidence);
    }

    #[test]
    fn blobs_outside_the_area_bounds_are_dropped() {
        let mut frame = flat(50);
        // One hot pixel, and a warm field far larger than a person.
        frame.pixels[(10 * W + 10) as usize] = 255;
        for y in 60..120 {
            for x in 20..140 {
                frame.pixels[(y * W + x) as usize] = 200;
            }
        }
        assert_eq!(detect(&frame, &params()), vec![]);
        // The same field is one blob when nothing bounds it.
        let unbounded = Params {
            max_area_px: u32::MAX,
            ..params()
        };
        let blobs = detect(&frame, &unbounded);
        assert_eq!(blobs.len(), 1);
        assert_eq!(blobs[0].area_px, 60 * 120);
    }

    #[test]
    fn the_relative_threshold_ignores_a_large_warm_object() {
        // A third of the frame warm: the mean and standard deviation would move the
        // threshold over the spot; the median and its deviation do not.
        let mut frame = noisy(40, 2, 3);
        for p in frame.pixels.iter_mut().take((W * H / 3) as usize) {
            *p = 120;
        }
        spot(&mut frame, 80, 100, 3, 110);
        let blobs = detect(
            &frame,
            &Params {
                max_area_px: 100,
                ..params()
            },
        );
        assert_eq!(blobs.len(), 1, "{blobs:?}");
        assert_eq!((blobs[0].x_min, blobs[0].y_min), (77, 97));
    }

    #[test]
    fn sixteen_bit_frames_and_the_frame_size_check() {
        let mut frame = Frame::new(W, H, vec![30_000; (W * H) as usize], u16::MAX).expect("frame");
        spot(&mut frame, 50, 50, 2, 31_000);
        let blobs = detect(&frame, &params());
        assert_eq!(blobs.len(), 1);
        assert_eq!(blobs[0].peak, 31_000);
        assert!(Frame::new(W, H, vec![0; 10], 255).is_none());
        assert!(Frame::new(0, 0, vec![], 255).is_none());
    }
}
