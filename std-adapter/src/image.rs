//! Densities from pictures (stippling): `--density image:FILE` reads a PGM (P2 or P5) or PNG
//! file; darker is denser.
//!
//! **Mapping.** A pixel of grey value `g` (of `maxval`: 255 for 8-bit, 65535 for 16-bit
//! samples) has density `ρ = ε + (1 − g/maxval)` with `ε` = [`IMAGE_EPSILON`] = 0.01: black is
//! 1.01, white 0.01, so ρ stays positive (every cell keeps a mass and a centroid) and the
//! densest region is 101 times the emptiest — about 10 times the site density, as a CVT's
//! site density goes like `ρ^{1/2}` in the plane. The picture is stretched over the domain's
//! bounding box (pixel `(c, r)`, row 0 at the top, is the rectangle
//! `[c, c+1]·w/W × [r, r+1]·h/H` measured from the box's top-left corner), and ρ at a point is
//! the bilinear interpolation of the values at the four nearest pixel centres. Within half a
//! pixel of the box's edge, and outside the box (only rounding or a periodic cell's image
//! reaches there), the coordinates are clamped to the outermost pixel centres, so ρ continues
//! the edge's values.
//!
//! PNG: every colour type and bit depth (palettes and low depths expanded); colour is made
//! grey by the Rec. 709 luma `0.2126 R + 0.7152 G + 0.0722 B` of the stored values, and a
//! pixel with alpha is composited over white (a transparent pixel is empty).
//!
//! [`GreyImage`] owns the density values; [`ImageDensity`] is one mapped onto a box and
//! implements the core's [`Density`]; both are `Send + Sync`, for evaluations split over
//! threads.

use std::fmt;
use std::path::Path;
use std::sync::Arc;

use gersho_core::{Aabb, DVec2, Density};

/// The density of a white pixel (see the module documentation).
pub const IMAGE_EPSILON: f64 = 0.01;

/// The largest picture accepted, in pixels: 2^25 (a 5793² picture; its densities take
/// 256 MiB).
pub const MAX_PIXELS: usize = 1 << 25;

/// Why a picture could not be read.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum ImageError {
    /// The file could not be read.
    Unreadable {
        /// The operating system's message.
        message: String,
    },
    /// Neither `P2`, `P5` nor the PNG signature.
    BadMagic,
    /// A header field is missing or not a decimal number.
    BadHeader {
        /// The field.
        field: &'static str,
    },
    /// Width or height 0.
    ZeroSize {
        /// Width.
        width: usize,
        /// Height.
        height: usize,
    },
    /// More than [`MAX_PIXELS`] pixels.
    TooLarge {
        /// Width.
        width: usize,
        /// Height.
        height: usize,
    },
    /// maxval 0 or above 65535.
    BadMaxval {
        /// The value found.
        maxval: u64,
    },
    /// The file ends before the last sample.
    Truncated {
        /// Samples expected.
        expected: usize,
        /// Samples found.
        found: usize,
    },
    /// A P2 sample is not a decimal number.
    BadSample {
        /// Index of the sample (row-major, from 0).
        index: usize,
    },
    /// A sample above maxval.
    SampleAboveMaxval {
        /// Index of the sample (row-major, from 0).
        index: usize,
        /// Its value.
        value: u64,
        /// The header's maxval.
        maxval: u64,
    },
    /// The PNG decoder's complaint (a damaged or unsupported file).
    Png {
        /// The decoder's message.
        message: String,
    },
}

impl fmt::Display for ImageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Unreadable { message } => write!(f, "cannot read the picture: {message}"),
            Self::BadMagic => f.write_str("not a PGM (P2, P5) or PNG file"),
            Self::BadHeader { field } => {
                write!(f, "bad PGM header: {field} missing or not a number")
            }
            Self::ZeroSize { width, height } => write!(f, "empty picture ({width}×{height})"),
            Self::TooLarge { width, height } => write!(
                f,
                "picture {width}×{height} has more than {MAX_PIXELS} pixels"
            ),
            Self::BadMaxval { maxval } => {
                write!(f, "PGM maxval {maxval} is not in 1..=65535")
            }
            Self::Truncated { expected, found } => {
                write!(f, "truncated picture: {found} of {expected} samples")
            }
            Self::BadSample { index } => write!(f, "PGM sample {index} is not a number"),
            Self::SampleAboveMaxval {
                index,
                value,
                maxval,
            } => write!(f, "PGM sample {index} is {value}, above maxval {maxval}"),
            Self::Png { message } => write!(f, "bad PNG: {message}"),
        }
    }
}

impl std::error::Error for ImageError {}

/// A picture as densities: `ρ = ε + (1 − g/maxval)` at every pixel, row 0 at the top.
#[derive(Debug, Clone, PartialEq)]
pub struct GreyImage {
    width: usize,
    height: usize,
    rho: Vec<f64>,
}

impl GreyImage {
    /// Densities from grey samples (row-major, row 0 at the top) of the given `maxval`.
    ///
    /// # Errors
    /// [`ImageError::ZeroSize`], [`ImageError::TooLarge`], [`ImageError::BadMaxval`],
    /// [`ImageError::Truncated`] (fewer than `width·height` samples; extra ones are ignored),
    /// [`ImageError::SampleAboveMaxval`].
    pub fn from_grey(
        width: usize,
        height: usize,
        maxval: u64,
        samples: &[u16],
    ) -> Result<Self, ImageError> {
        let pixels = check_size(width, height)?;
        if maxval == 0 || maxval > 65535 {
            return Err(ImageError::BadMaxval { maxval });
        }
        if samples.len() < pixels {
            return Err(ImageError::Truncated {
                expected: pixels,
                found: samples.len(),
            });
        }
        let m = maxval as f64;
        let mut rho = Vec::with_capacity(pixels);
        for (index, &g) in samples[..pixels].iter().enumerate() {
            if g as u64 > maxval {
                return Err(ImageError::SampleAboveMaxval {
                    index,
                    value: g as u64,
                    maxval,
                });
            }
            rho.push(IMAGE_EPSILON + (1.0 - g as f64 / m));
        }
        Ok(GreyImage { width, height, rho })
    }

    /// Reads a PGM or PNG file (told apart by their first bytes, not the file name).
    ///
    /// # Errors
    /// [`ImageError::Unreadable`] and the errors of [`GreyImage::from_bytes`].
    pub fn load(path: &Path) -> Result<Self, ImageError> {
        let bytes = std::fs::read(path).map_err(|e| ImageError::Unreadable {
            message: e.to_string(),
        })?;
        Self::from_bytes(&bytes)
    }

    /// Parses a PGM (P2 or P5) or PNG file's contents.
    ///
    /// # Errors
    /// [`ImageError`]: an unknown signature, a bad header, a bad size or maxval, truncated or
    /// out-of-range samples, or the PNG decoder's error.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ImageError> {
        const PNG_SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";
        if bytes.starts_with(PNG_SIGNATURE) {
            return decode_png(bytes);
        }
        match bytes.get(..2) {
            Some(b"P2") | Some(b"P5") => parse_pgm(bytes),
            _ => Err(ImageError::BadMagic),
        }
    }

    /// Width, pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height, pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// ρ at pixel (`column`, `row`), row 0 at the top; `None` outside the picture.
    pub fn pixel(&self, column: usize, row: usize) -> Option<f64> {
        (column < self.width && row < self.height).then(|| self.rho[row * self.width + column])
    }

    /// The largest density (for sampling by rejection; at most `1 + ε`).
    pub fn max_density(&self) -> f64 {
        self.rho.iter().copied().fold(IMAGE_EPSILON, f64::max)
    }
}

fn check_size(width: usize, height: usize) -> Result<usize, ImageError> {
    if width == 0 || height == 0 {
        return Err(ImageError::ZeroSize { width, height });
    }
    match width.checked_mul(height) {
        Some(p) if p <= MAX_PIXELS => Ok(p),
        _ => Err(ImageError::TooLarge { width, height }),
    }
}

/// Netpbm PGM: magic, whitespace, width, height, maxval (decimal, separated by whitespace and
/// `#` comments to the end of a line), one whitespace byte, then the raster: P5 one byte per
/// sample (maxval < 256) or two, most significant first; P2 decimal numbers separated by
/// whitespace.
fn parse_pgm(bytes: &[u8]) -> Result<GreyImage, ImageError> {
    let plain = &bytes[..2] == b"P2";
    let mut pos = 2;
    let mut field = |name: &'static str| -> Result<u64, ImageError> {
        // Whitespace and comments before the field.
        loop {
            match bytes.get(pos) {
                Some(b) if b.is_ascii_whitespace() => pos += 1,
                Some(b'#') => {
                    while bytes.get(pos).is_some_and(|&b| b != b'\n' && b != b'\r') {
                        pos += 1;
                    }
                }
                _ => break,
            }
        }
        let start = pos;
        while bytes.get(pos).is_some_and(u8::is_ascii_digit) {
            pos += 1;
        }
        let digits = &bytes[start..pos];
        // A digit run of more than 19 digits overflows u64: a bad header, not a huge picture.
        if digits.is_empty() || digits.len() > 19 {
            return Err(ImageError::BadHeader { field: name });
        }
        // Only ASCII digits: both steps succeed.
        std::str::from_utf8(digits)
            .ok()
            .and_then(|s| s.parse().ok())
            .ok_or(ImageError::BadHeader { field: name })
    };
    let width = field("width")?;
    let height = field("height")?;
    let maxval = field("maxval")?;
    let (w, h) = (
        usize::try_from(width).unwrap_or(usize::MAX),
        usize::try_from(height).unwrap_or(usize::MAX),
    );
    let pixels = check_size(w, h)?;
    if maxval == 0 || maxval > 65535 {
        return Err(ImageError::BadMaxval { maxval });
    }
    // Exactly one whitespace byte ends the header.
    match bytes.get(pos) {
        Some(b) if b.is_ascii_whitespace() => pos += 1,
        _ => return Err(ImageError::BadHeader { field: "maxval" }),
    }
    let raster = &bytes[pos..];
    // A header may promise more than the file holds: reserve no more than it could hold.
    let mut samples = Vec::with_capacity(pixels.min(raster.len()));
    if plain {
        for (index, word) in raster
            .split(u8::is_ascii_whitespace)
            .filter(|w| !w.is_empty())
            .take(pixels)
            .enumerate()
        {
            let value = std::str::from_utf8(word)
                .ok()
                .filter(|s| s.len() <= 19 && s.bytes().all(|b| b.is_ascii_digit()))
                .and_then(|s| s.parse::<u64>().ok())
                .ok_or(ImageError::BadSample { index })?;
            if value > maxval {
                return Err(ImageError::SampleAboveMaxval {
                    index,
                    value,
                    maxval,
                });
            }
            samples.push(value as u16);
        }
    } else if maxval < 256 {
        samples.extend(raster.iter().take(pixels).map(|&b| b as u16));
    } else {
        samples.extend(
            raster
                .chunks_exact(2)
                .take(pixels)
                .map(|c| u16::from_be_bytes([c[0], c[1]])),
        );
    }
    GreyImage::from_grey(w, h, maxval, &samples)
}

fn decode_png(bytes: &[u8]) -> Result<GreyImage, ImageError> {
    let png_error = |e: png::DecodingError| ImageError::Png {
        message: e.to_string(),
    };
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    // Palettes and 1/2/4-bit samples become 8-bit; 16-bit samples stay 16-bit.
    decoder.set_transformations(png::Transformations::EXPAND);
    let header = decoder.read_header_info().map_err(png_error)?;
    let (w, h) = (header.width as usize, header.height as usize);
    check_size(w, h)?;
    let mut reader = decoder.read_info().map_err(png_error)?;
    let size = reader.output_buffer_size().ok_or(ImageError::TooLarge {
        width: w,
        height: h,
    })?;
    let mut buf = vec![0; size];
    let info = reader.next_frame(&mut buf).map_err(png_error)?;
    let buf = &buf[..info.buffer_size()];
    let channels = info.color_type.samples();
    let sixteen = info.bit_depth == png::BitDepth::Sixteen;
    let maxval: u64 = if sixteen { 65535 } else { 255 };
    let sample = |k: usize| -> f64 {
        if sixteen {
            u16::from_be_bytes([buf[2 * k], buf[2 * k + 1]]) as f64
        } else {
            buf[k] as f64
        }
    };
    let bytes_per = if sixteen { 2 } else { 1 };
    let expected = w * h * channels;
    if buf.len() < expected * bytes_per {
        return Err(ImageError::Truncated {
            expected: w * h,
            found: buf.len() / (channels * bytes_per),
        });
    }
    let m = maxval as f64;
    let mut grey = Vec::with_capacity(w * h);
    for p in 0..w * h {
        let k = p * channels;
        let (g, alpha) = match channels {
            1 => (sample(k), m),
            2 => (sample(k), sample(k + 1)),
            3 => (luma(sample(k), sample(k + 1), sample(k + 2)), m),
            _ => (luma(sample(k), sample(k + 1), sample(k + 2)), sample(k + 3)),
        };
        // Over white: a transparent pixel counts as white (empty).
        let over_white = (g * alpha + m * (m - alpha)) / m;
        grey.push(over_white.round().clamp(0.0, m) as u16);
    }
    GreyImage::from_grey(w, h, maxval, &grey)
}

fn luma(r: f64, g: f64, b: f64) -> f64 {
    0.2126 * r + 0.7152 * g + 0.0722 * b
}

/// A picture's densities stretched over a box: the core's [`Density`] (see the module
/// documentation for the mapping). Cloning shares the pixels.
#[derive(Debug, Clone)]
pub struct ImageDensity {
    image: Arc<GreyImage>,
    origin: DVec2,
    /// Pixels per unit length, x and y.
    per_unit: DVec2,
    length_scale: f64,
}

impl ImageDensity {
    /// `image` over `bounds` (a box of positive width and height).
    pub fn new(image: Arc<GreyImage>, bounds: Aabb) -> Self {
        let size = bounds.size();
        let per_unit = DVec2::new(image.width as f64 / size.x, image.height as f64 / size.y);
        // Two pixels: quadrature pieces no larger than that sample every pixel's bilinear
        // patch with several points, while cells of a few pixels are not split further.
        let length_scale = 2.0 * (1.0 / per_unit.x).max(1.0 / per_unit.y);
        ImageDensity {
            image,
            origin: DVec2::new(bounds.min.x, bounds.max.y),
            per_unit,
            length_scale,
        }
    }

    /// The picture.
    pub fn image(&self) -> &GreyImage {
        &self.image
    }
}

impl Density for ImageDensity {
    fn value(&self, p: DVec2) -> f64 {
        let img = &*self.image;
        // Pixel-centre coordinates: centre (c, r) is at u = c, v = r.
        let u = (p.x - self.origin.x) * self.per_unit.x - 0.5;
        let v = (self.origin.y - p.y) * self.per_unit.y - 0.5;
        let clamp = |t: f64, n: usize| {
            if t.is_nan() {
                0.0
            } else {
                t.clamp(0.0, (n - 1) as f64)
            }
        };
        let (u, v) = (clamp(u, img.width), clamp(v, img.height));
        let (c0, r0) = (u.floor() as usize, v.floor() as usize);
        let (c1, r1) = ((c0 + 1).min(img.width - 1), (r0 + 1).min(img.height - 1));
        let (fu, fv) = (u - c0 as f64, v - r0 as f64);
        let at = |c: usize, r: usize| img.rho[r * img.width + c];
        let top = at(c0, r0) + (at(c1, r0) - at(c0, r0)) * fu;
        let bottom = at(c0, r1) + (at(c1, r1) - at(c0, r1)) * fu;
        top + (bottom - top) * fv
    }

    fn length_scale(&self) -> f64 {
        self.length_scale
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pgm5(w: usize, h: usize, maxval: u32, data: &[u8]) -> Vec<u8> {
        let mut v = format!("P5\n# a comment\n{w} {h}\n{maxval}\n").into_bytes();
        v.extend_from_slice(data);
        v
    }

    #[test]
    fn p2_and_p5_give_the_same_densities() {
        let p2 = b"P2\n3 2\n# comment\n255\n0 128 255\n255 64 0\n";
        let p5 = pgm5(3, 2, 255, &[0, 128, 255, 255, 64, 0]);
        let a = GreyImage::from_bytes(p2).unwrap();
        let b = GreyImage::from_bytes(&p5).unwrap();
        assert_eq!(a, b);
        assert_eq!((a.width(), a.height()), (3, 2));
        assert_eq!(a.pixel(0, 0), Some(1.0 + IMAGE_EPSILON));
        assert_eq!(a.pixel(3, 0), None);
        assert_eq!(a.pixel(2, 0), Some(IMAGE_EPSILON));
        assert!((a.pixel(1, 1).unwrap() - (IMAGE_EPSILON + 1.0 - 64.0 / 255.0)).abs() < 1e-15);
    }

    #[test]
    fn sixteen_bit_p5_is_big_endian() {
        let p5 = pgm5(2, 1, 1000, &[0x03, 0xe8, 0x01, 0xf4]);
        let a = GreyImage::from_bytes(&p5).unwrap();
        assert_eq!(a.pixel(0, 0), Some(IMAGE_EPSILON));
        assert!((a.pixel(1, 0).unwrap() - (IMAGE_EPSILON + 0.5)).abs() < 1e-15);
    }

    #[test]
    fn bad_files_are_typed_errors() {
        use ImageError::*;
        let cases: Vec<(Vec<u8>, ImageError)> = vec![
            (b"GIF89a".to_vec(), BadMagic),
            (b"".to_vec(), BadMagic),
            (b"P5\n".to_vec(), BadHeader { field: "width" }),
            (b"P5 3 x 255\n".to_vec(), BadHeader { field: "height" }),
            (b"P5 3 2\n".to_vec(), BadHeader { field: "maxval" }),
            (
                b"P5 99999999999999999999 2 255\n".to_vec(),
                BadHeader { field: "width" },
            ),
            (
                b"P5 0 2 255\n".to_vec(),
                ZeroSize {
                    width: 0,
                    height: 2,
                },
            ),
            (
                b"P5 100000 100000 255\n".to_vec(),
                TooLarge {
                    width: 100000,
                    height: 100000,
                },
            ),
            (b"P5 1 1 0\n\0".to_vec(), BadMaxval { maxval: 0 }),
            (b"P5 1 1 65536\n\0".to_vec(), BadMaxval { maxval: 65536 }),
            (b"P5 1 1 255".to_vec(), BadHeader { field: "maxval" }),
            (
                pgm5(2, 2, 255, &[1, 2, 3]),
                Truncated {
                    expected: 4,
                    found: 3,
                },
            ),
            (
                pgm5(2, 1, 300, &[0, 1, 0]),
                Truncated {
                    expected: 2,
                    found: 1,
                },
            ),
            (
                pgm5(1, 1, 100, &[101]),
                SampleAboveMaxval {
                    index: 0,
                    value: 101,
                    maxval: 100,
                },
            ),
            (b"P2 2 1 255\n1 x\n".to_vec(), BadSample { index: 1 }),
            (b"P2 2 1 255\n1 -3\n".to_vec(), BadSample { index: 1 }),
            (
                b"P2 2 1 255\n1 256\n".to_vec(),
                SampleAboveMaxval {
                    index: 1,
                    value: 256,
                    maxval: 255,
                },
            ),
            (
                b"P2 2 1 255\n1\n".to_vec(),
                Truncated {
                    expected: 2,
                    found: 1,
                },
            ),
        ];
        for (bytes, want) in cases {
            assert_eq!(
                GreyImage::from_bytes(&bytes),
                Err(want.clone()),
                "{:?}",
                String::from_utf8_lossy(&bytes)
            );
            assert!(!want.to_string().is_empty());
        }
        assert!(matches!(
            GreyImage::from_bytes(b"\x89PNG\r\n\x1a\nnot really"),
            Err(Png { .. })
        ));
        assert!(matches!(
            GreyImage::load(Path::new("/nonexistent/picture.pgm")),
            Err(Unreadable { .. })
        ));
    }

    #[test]
    fn bilinear_between_pixel_centres_and_clamped_outside() {
        // Two pixels over [0, 2] × [0, 1]: centres at x = 0.5 (black) and 1.5 (white).
        let img = Arc::new(GreyImage::from_grey(2, 1, 255, &[0, 255]).unwrap());
        let d = ImageDensity::new(img, Aabb::new(DVec2::ZERO, DVec2::new(2.0, 1.0)));
        let black = 1.0 + IMAGE_EPSILON;
        assert_eq!(d.value(DVec2::new(0.5, 0.5)), black);
        assert_eq!(d.value(DVec2::new(1.5, 0.5)), IMAGE_EPSILON);
        assert!((d.value(DVec2::new(1.0, 0.2)) - (black + IMAGE_EPSILON) / 2.0).abs() < 1e-15);
        assert_eq!(d.value(DVec2::new(0.1, 0.9)), black);
        assert_eq!(d.value(DVec2::new(-5.0, 0.5)), black);
        assert_eq!(d.value(DVec2::new(7.0, -3.0)), IMAGE_EPSILON);
        assert!(d.value(DVec2::new(f64::NAN, 0.5)).is_finite());
        assert_eq!(d.length_scale(), 2.0);
    }

    #[test]
    fn rows_run_top_down() {
        // Top row black, bottom row white.
        let img = Arc::new(GreyImage::from_grey(1, 2, 255, &[0, 255]).unwrap());
        let d = ImageDensity::new(img, Aabb::new(DVec2::ZERO, DVec2::ONE));
        assert!(d.value(DVec2::new(0.5, 0.9)) > d.value(DVec2::new(0.5, 0.1)));
    }

    /// A PNG of `data` (samples as the colour type and depth lay them out).
    fn png_of(
        w: u32,
        h: u32,
        colour: png::ColorType,
        depth: png::BitDepth,
        data: &[u8],
    ) -> Vec<u8> {
        let mut out = Vec::new();
        let mut e = png::Encoder::new(&mut out, w, h);
        e.set_color(colour);
        e.set_depth(depth);
        let mut writer = e.write_header().unwrap();
        writer.write_image_data(data).unwrap();
        writer.finish().unwrap();
        out
    }

    #[test]
    fn png_and_pgm_of_one_picture_give_the_same_densities() {
        use png::{BitDepth, ColorType};
        let grey: Vec<u8> = (0..12).map(|k| (k * 23) as u8).collect();
        let pgm = GreyImage::from_bytes(&pgm5(4, 3, 255, &grey)).unwrap();
        let g8 = png_of(4, 3, ColorType::Grayscale, BitDepth::Eight, &grey);
        assert_eq!(GreyImage::from_bytes(&g8).unwrap(), pgm);
        // R = G = B: the luma weights sum to one.
        let rgb: Vec<u8> = grey.iter().flat_map(|&g| [g, g, g]).collect();
        let c8 = png_of(4, 3, ColorType::Rgb, BitDepth::Eight, &rgb);
        assert_eq!(GreyImage::from_bytes(&c8).unwrap(), pgm);
        // Opaque alpha changes nothing.
        let ga: Vec<u8> = grey.iter().flat_map(|&g| [g, 255]).collect();
        let a8 = png_of(4, 3, ColorType::GrayscaleAlpha, BitDepth::Eight, &ga);
        assert_eq!(GreyImage::from_bytes(&a8).unwrap(), pgm);
        // 16-bit samples against a 16-bit PGM.
        let wide: Vec<u16> = (0..12).map(|k| k * 5000 + 7).collect();
        let be: Vec<u8> = wide.iter().flat_map(|v| v.to_be_bytes()).collect();
        let g16 = png_of(4, 3, ColorType::Grayscale, BitDepth::Sixteen, &be);
        let p16 = GreyImage::from_bytes(&pgm5(4, 3, 65535, &be)).unwrap();
        assert_eq!(GreyImage::from_bytes(&g16).unwrap(), p16);
    }

    #[test]
    fn transparent_png_pixels_are_white() {
        use png::{BitDepth, ColorType};
        let rgba = [0, 0, 0, 0, 0, 0, 0, 255, 255, 0, 0, 255];
        let img =
            GreyImage::from_bytes(&png_of(3, 1, ColorType::Rgba, BitDepth::Eight, &rgba)).unwrap();
        assert_eq!(img.pixel(0, 0), Some(IMAGE_EPSILON));
        assert_eq!(img.pixel(1, 0), Some(1.0 + IMAGE_EPSILON));
        // Pure red: luma 0.2126 · 255 → 54.
        assert_eq!(img.pixel(2, 0), Some(IMAGE_EPSILON + 1.0 - 54.0 / 255.0));
    }

    #[test]
    fn palettes_and_one_bit_pngs_are_expanded() {
        use png::{BitDepth, ColorType};
        // 1-bit grey: 0 black, 1 white (scaled to 255, not 1/255).
        let one_bit = png_of(2, 1, ColorType::Grayscale, BitDepth::One, &[0b0100_0000]);
        let img = GreyImage::from_bytes(&one_bit).unwrap();
        assert_eq!(img.pixel(0, 0), Some(1.0 + IMAGE_EPSILON));
        assert_eq!(img.pixel(1, 0), Some(IMAGE_EPSILON));
        // A palette of white and mid grey.
        let mut out = Vec::new();
        let mut e = png::Encoder::new(&mut out, 2, 1);
        e.set_color(ColorType::Indexed);
        e.set_depth(BitDepth::Eight);
        e.set_palette(vec![255, 255, 255, 51, 51, 51]);
        let mut w = e.write_header().unwrap();
        w.write_image_data(&[1, 0]).unwrap();
        w.finish().unwrap();
        let img = GreyImage::from_bytes(&out).unwrap();
        assert_eq!(img.pixel(0, 0), Some(IMAGE_EPSILON + 0.8));
        assert_eq!(img.pixel(1, 0), Some(IMAGE_EPSILON));
    }

    #[test]
    fn truncated_png_is_an_error() {
        use png::{BitDepth, ColorType};
        let full = png_of(8, 8, ColorType::Grayscale, BitDepth::Eight, &[7; 64]);
        for cut in [9, 20, full.len() / 2, full.len() - 13] {
            assert!(
                matches!(
                    GreyImage::from_bytes(&full[..cut]),
                    Err(ImageError::Png { .. })
                ),
                "cut at {cut}"
            );
        }
    }

    #[test]
    fn densities_are_send_and_sync() {
        fn check<T: Send + Sync>() {}
        check::<GreyImage>();
        check::<ImageDensity>();
    }
}
