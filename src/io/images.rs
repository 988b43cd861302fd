//! Images: PNG (8/16-bit, RGB or grey) and single-channel f32 OpenEXR (channel `Z`).
//!
//! Pixel values live in row-major planes normalised to [0, 1] (8-bit value / 255, 16-bit
//! value / 65535), with no gamma linearisation (spec/compositing.md §5). Writes quantise as
//! `floor(v * max + 0.5)` after clamping to [0, 1]. Every write goes to a temporary file in
//! the destination folder and is renamed on success, so a failed write leaves nothing.
//!
//! Sizes read from file headers are checked against [`MAX_SIDE`] / [`MAX_PIXELS`] before
//! any allocation.

use super::IoError;
use image::codecs::png::{CompressionType, FilterType, PngDecoder, PngEncoder};
use image::{ColorType, ExtendedColorType, ImageDecoder, ImageEncoder};
use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::Path;

/// Largest accepted image side (pixels) read from a header.
pub const MAX_SIDE: u32 = 32_768;
/// Largest accepted pixel count read from a header (about 268 Mpx).
pub const MAX_PIXELS: u64 = 1 << 28;

/// An RGB image as three row-major f64 planes in [0, 1].
#[derive(Debug, Clone, PartialEq)]
pub struct Rgb {
    pub width: usize,
    pub height: usize,
    /// `[R, G, B]`, each `width * height` values, row-major.
    pub planes: [Vec<f64>; 3],
}

/// A single-channel image as a row-major f64 plane in [0, 1].
#[derive(Debug, Clone, PartialEq)]
pub struct Grey {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f64>,
}

impl Rgb {
    /// A constant image.
    pub fn filled(width: usize, height: usize, rgb: [f64; 3]) -> Self {
        let n = width * height;
        Self {
            width,
            height,
            planes: [vec![rgb[0]; n], vec![rgb[1]; n], vec![rgb[2]; n]],
        }
    }

    /// Build from planes, checking their lengths.
    pub fn from_planes(width: usize, height: usize, planes: [Vec<f64>; 3]) -> Option<Self> {
        let n = width * height;
        planes.iter().all(|p| p.len() == n).then_some(Self {
            width,
            height,
            planes,
        })
    }

    pub fn pixels(&self) -> usize {
        self.width * self.height
    }

    /// `(width, height)`.
    pub fn dims(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Luminance `L = 0.299 R + 0.587 G + 0.114 B` (spec/compositing.md §1).
    pub fn luminance(&self) -> Grey {
        let [r, g, b] = &self.planes;
        let data = r
            .iter()
            .zip(g)
            .zip(b)
            .map(|((r, g), b)| 0.299 * r + 0.587 * g + 0.114 * b)
            .collect();
        Grey {
            width: self.width,
            height: self.height,
            data,
        }
    }

    /// The grey image replicated into three channels.
    pub fn from_grey(g: &Grey) -> Self {
        Self {
            width: g.width,
            height: g.height,
            planes: [g.data.clone(), g.data.clone(), g.data.clone()],
        }
    }
}

impl Grey {
    pub fn filled(width: usize, height: usize, v: f64) -> Self {
        Self {
            width,
            height,
            data: vec![v; width * height],
        }
    }
    pub fn dims(&self) -> (usize, usize) {
        (self.width, self.height)
    }
}

/// Quantise a [0, 1] value to 8 bits: `floor(clamp(v) * 255 + 0.5)` (NaN -> 0).
#[inline]
pub fn to_u8(v: f64) -> u8 {
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    // `v * 255 + 0.5` is in [0.5, 255.5]: truncation is the floor (no libm call on
    // baseline x86-64, where `floor` is one per channel and pixel).
    (v * 255.0 + 0.5) as u8
}

/// Quantise a [0, 1] value to 16 bits: `floor(clamp(v) * 65535 + 0.5)` (NaN -> 0).
#[inline]
pub fn to_u16(v: f64) -> u16 {
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    // Positive: truncation is the floor.
    (v * 65535.0 + 0.5) as u16
}

fn check_dims(path: &Path, w: u32, h: u32) -> Result<(), IoError> {
    if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE || (w as u64) * (h as u64) > MAX_PIXELS {
        return Err(IoError::format(
            path,
            format!("image size {w} x {h} is empty or larger than the {MAX_SIDE} px / {MAX_PIXELS} px limit"),
        ));
    }
    Ok(())
}

/// Check that an image has the expected `(width, height)`.
pub fn expect_dims(path: &Path, got: (usize, usize), want: (usize, usize)) -> Result<(), IoError> {
    if got != want {
        return Err(IoError::format(
            path,
            format!(
                "image is {} x {} but {} x {} is required (resize or warp it into the target frame first)",
                got.0, got.1, want.0, want.1
            ),
        ));
    }
    Ok(())
}

/// A decoded PNG's samples as stored (8 or 16 bits, interleaved), before normalisation:
/// a quarter (8-bit) or half (16-bit) of the memory of f64 planes, for images that are only
/// sampled (a 1440 x 1080 DSEC frame warped into the event view reads a third of its
/// pixels). [`RgbSamples::rgb_at`] gives a pixel's normalised values, equal to those of
/// [`RgbSamples::to_rgb`] bit for bit (the same `v / 255` or `v / 65535`).
#[derive(Debug, Clone, PartialEq)]
pub struct RgbSamples {
    pub width: usize,
    pub height: usize,
    /// 1 (grey), 2 (grey + alpha), 3 (RGB) or 4 (RGBA); alpha is ignored.
    pub channels: usize,
    pub samples: Samples,
}

/// Interleaved samples of [`RgbSamples`].
#[derive(Debug, Clone, PartialEq)]
pub enum Samples {
    U8(Vec<u8>),
    U16(Vec<u16>),
}

/// Normalised value of an 8-bit sample.
#[inline]
fn norm8(v: u8) -> f64 {
    v as f64 / 255.0
}

/// Normalised value of a 16-bit sample.
#[inline]
fn norm16(v: u16) -> f64 {
    v as f64 / 65535.0
}

impl RgbSamples {
    pub fn pixels(&self) -> usize {
        self.width * self.height
    }

    /// `(width, height)`.
    pub fn dims(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// The RGB values in [0, 1] of pixel `i` (row-major); grey is replicated.
    #[inline]
    pub fn rgb_at(&self, i: usize) -> [f64; 3] {
        let c = self.channels;
        let o = i * c;
        let (r, g, b) = if c >= 3 { (o, o + 1, o + 2) } else { (o, o, o) };
        match &self.samples {
            Samples::U8(s) => [norm8(s[r]), norm8(s[g]), norm8(s[b])],
            Samples::U16(s) => [norm16(s[r]), norm16(s[g]), norm16(s[b])],
        }
    }

    /// As three f64 planes (what [`read_rgb`] returns).
    pub fn to_rgb(&self) -> Rgb {
        let n = self.pixels();
        let mut planes = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        let [r, g, b] = &mut planes;
        for (i, ((r, g), b)) in r.iter_mut().zip(g.iter_mut()).zip(b.iter_mut()).enumerate() {
            [*r, *g, *b] = self.rgb_at(i);
        }
        Rgb {
            width: self.width,
            height: self.height,
            planes,
        }
    }
}

fn decode_png(path: &Path) -> Result<RgbSamples, IoError> {
    let file = File::open(path).map_err(|e| IoError::os(path, e))?;
    let dec = PngDecoder::new(BufReader::new(file))
        .map_err(|e| IoError::format(path, format!("not a readable PNG: {e}")))?;
    let (w, h) = dec.dimensions();
    check_dims(path, w, h)?;
    let ct = dec.color_type();
    let (channels, sixteen) = match ct {
        ColorType::L8 => (1, false),
        ColorType::La8 => (2, false),
        ColorType::Rgb8 => (3, false),
        ColorType::Rgba8 => (4, false),
        ColorType::L16 => (1, true),
        ColorType::La16 => (2, true),
        ColorType::Rgb16 => (3, true),
        ColorType::Rgba16 => (4, true),
        other => {
            return Err(IoError::Unsupported {
                path: path.to_path_buf(),
                message: format!("PNG colour type {other:?} (use 8- or 16-bit grey or RGB)"),
            })
        }
    };
    let total =
        usize::try_from(dec.total_bytes()).map_err(|_| IoError::format(path, "image too large"))?;
    let corrupt = |e| IoError::format(path, format!("corrupt or truncated PNG: {e}"));
    let samples = if sixteen {
        // Decoded straight into the u16 buffer (native-endian samples, as `image` writes).
        let mut buf = vec![0u16; total / 2];
        dec.read_image(bytemuck::cast_slice_mut(&mut buf))
            .map_err(corrupt)?;
        Samples::U16(buf)
    } else {
        let mut buf = vec![0u8; total];
        dec.read_image(&mut buf).map_err(corrupt)?;
        Samples::U8(buf)
    };
    Ok(RgbSamples {
        width: w as usize,
        height: h as usize,
        channels,
        samples,
    })
}

/// Read a PNG (8/16-bit; grey, grey+alpha, RGB or RGBA) as RGB in [0, 1]. Grey is
/// replicated into the three channels; alpha is ignored.
pub fn read_rgb(path: &Path) -> Result<Rgb, IoError> {
    Ok(decode_png(path)?.to_rgb())
}

/// Read a PNG as [`read_rgb`] does, keeping its samples as stored (for images that are
/// warped or sampled rather than used whole).
pub fn read_rgb_samples(path: &Path) -> Result<RgbSamples, IoError> {
    decode_png(path)
}

/// Read a PNG as RGB and check its size.
pub fn read_rgb_sized(path: &Path, want: (usize, usize)) -> Result<Rgb, IoError> {
    let img = read_rgb(path)?;
    expect_dims(path, img.dims(), want)?;
    Ok(img)
}

/// Read a grey PNG (8- or 16-bit, optional alpha ignored) in [0, 1]. An RGB PNG is an
/// error: a luminance/brightness map must be single-channel.
pub fn read_grey(path: &Path) -> Result<Grey, IoError> {
    let d = decode_png(path)?;
    if d.channels > 2 {
        return Err(IoError::format(
            path,
            "expected a single-channel (grey) PNG but it is RGB (write it as 8- or 16-bit grey)",
        ));
    }
    let c = d.channels;
    let data = match &d.samples {
        Samples::U8(s) => s.iter().step_by(c).map(|&v| norm8(v)).collect(),
        Samples::U16(s) => s.iter().step_by(c).map(|&v| norm16(v)).collect(),
    };
    Ok(Grey {
        width: d.width,
        height: d.height,
        data,
    })
}

/// Read a grey PNG and check its size.
pub fn read_grey_sized(path: &Path, want: (usize, usize)) -> Result<Grey, IoError> {
    let img = read_grey(path)?;
    expect_dims(path, img.dims(), want)?;
    Ok(img)
}

/// Read the raw 16-bit values of a grey PNG (an 8-bit PNG is widened by `v * 257`).
pub fn read_grey_u16(path: &Path) -> Result<(usize, usize, Vec<u16>), IoError> {
    let g = read_grey(path)?;
    let v = g.data.iter().map(|&x| to_u16(x)).collect();
    Ok((g.width, g.height, v))
}

/// Write `contents` to `path` atomically: a temporary file in the same folder, renamed on
/// success. On error the temporary file is removed and `path` is untouched.
pub fn write_atomic<F>(path: &Path, contents: F) -> Result<(), IoError>
where
    F: FnOnce(&mut BufWriter<&File>) -> Result<(), String>,
{
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let prefix = format!(".{name}.");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o644));
    }
    let tmp = builder.tempfile_in(dir).map_err(|e| IoError::os(path, e))?;
    {
        let mut w = BufWriter::new(tmp.as_file());
        contents(&mut w).map_err(|m| IoError::format(path, format!("cannot write: {m}")))?;
        w.flush().map_err(|e| IoError::os(path, e))?;
    }
    tmp.persist(path).map_err(|e| IoError::os(path, e.error))?;
    Ok(())
}

fn dims_u32(path: &Path, w: usize, h: usize) -> Result<(u32, u32), IoError> {
    let w32 = u32::try_from(w).map_err(|_| IoError::format(path, "image too wide"))?;
    let h32 = u32::try_from(h).map_err(|_| IoError::format(path, "image too tall"))?;
    Ok((w32, h32))
}

fn write_png_bytes(
    path: &Path,
    w: usize,
    h: usize,
    bytes: &[u8],
    color: ExtendedColorType,
) -> Result<(), IoError> {
    let (w32, h32) = dims_u32(path, w, h)?;
    write_atomic(path, |out| {
        PngEncoder::new_with_quality(out, CompressionType::Fast, FilterType::Adaptive)
            .write_image(bytes, w32, h32, color)
            .map_err(|e| e.to_string())
    })
}

fn u16_bytes(v: impl Iterator<Item = u16>) -> Vec<u8> {
    v.flat_map(u16::to_ne_bytes).collect()
}

/// The 8-bit interleaved `H x W x 3` samples [`write_rgb8`] encodes.
pub fn interleave_u8(img: &Rgb) -> Vec<u8> {
    interleave(img).map(to_u8).collect()
}

fn interleave(img: &Rgb) -> impl Iterator<Item = f64> + '_ {
    let [r, g, b] = &img.planes;
    r.iter().zip(g).zip(b).flat_map(|((r, g), b)| [*r, *g, *b])
}

fn check_len(path: &Path, len: usize, w: usize, h: usize) -> Result<(), IoError> {
    if len != w * h {
        return Err(IoError::format(
            path,
            format!("{len} values for a {w} x {h} image (internal size mismatch)"),
        ));
    }
    Ok(())
}

fn check_rgb(path: &Path, img: &Rgb) -> Result<(), IoError> {
    for p in &img.planes {
        check_len(path, p.len(), img.width, img.height)?;
    }
    Ok(())
}

/// Write an 8-bit RGB PNG.
pub fn write_rgb8(path: &Path, img: &Rgb) -> Result<(), IoError> {
    check_rgb(path, img)?;
    let bytes: Vec<u8> = interleave(img).map(to_u8).collect();
    write_png_bytes(path, img.width, img.height, &bytes, ExtendedColorType::Rgb8)
}

/// Write a 16-bit RGB PNG.
pub fn write_rgb16(path: &Path, img: &Rgb) -> Result<(), IoError> {
    check_rgb(path, img)?;
    let bytes = u16_bytes(interleave(img).map(to_u16));
    write_png_bytes(
        path,
        img.width,
        img.height,
        &bytes,
        ExtendedColorType::Rgb16,
    )
}

/// Write an 8-bit grey PNG.
pub fn write_grey8(path: &Path, img: &Grey) -> Result<(), IoError> {
    check_len(path, img.data.len(), img.width, img.height)?;
    let bytes: Vec<u8> = img.data.iter().map(|&v| to_u8(v)).collect();
    write_png_bytes(path, img.width, img.height, &bytes, ExtendedColorType::L8)
}

/// Write a 16-bit grey PNG.
pub fn write_grey16(path: &Path, img: &Grey) -> Result<(), IoError> {
    check_len(path, img.data.len(), img.width, img.height)?;
    let bytes = u16_bytes(img.data.iter().map(|&v| to_u16(v)));
    write_png_bytes(path, img.width, img.height, &bytes, ExtendedColorType::L16)
}

/// Write raw 16-bit grey values (e.g. an exactly computed coverage matte).
pub fn write_grey16_raw(path: &Path, w: usize, h: usize, v: &[u16]) -> Result<(), IoError> {
    check_len(path, v.len(), w, h)?;
    let bytes = u16_bytes(v.iter().copied());
    write_png_bytes(path, w, h, &bytes, ExtendedColorType::L16)
}

/// Write raw 8-bit grey values (e.g. a 0/255 mask).
pub fn write_grey8_raw(path: &Path, w: usize, h: usize, v: &[u8]) -> Result<(), IoError> {
    check_len(path, v.len(), w, h)?;
    write_png_bytes(path, w, h, v, ExtendedColorType::L8)
}

/// Encode an 8-bit RGB PNG into memory (benchmarks, hashing).
pub fn encode_rgb8(img: &Rgb) -> Result<Vec<u8>, String> {
    let bytes: Vec<u8> = interleave(img).map(to_u8).collect();
    let mut out = Vec::new();
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Adaptive)
        .write_image(
            &bytes,
            img.width as u32,
            img.height as u32,
            ExtendedColorType::Rgb8,
        )
        .map_err(|e| e.to_string())?;
    Ok(out)
}

/// A single-channel f32 map (depth, `d`), row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct MapF32 {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

/// Write a single-channel f32 OpenEXR file (channel `Z`, lossless ZIP compression).
pub fn write_exr_z(path: &Path, w: usize, h: usize, data: &[f32]) -> Result<(), IoError> {
    use exr::prelude::*;
    check_len(path, data.len(), w, h)?;
    let channel = AnyChannel::new("Z", FlatSamples::F32(data.to_vec()));
    let layer = Layer::new(
        (w, h),
        LayerAttributes::named("depth"),
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(SmallVec::from_vec(vec![channel])),
    );
    let image = Image::from_layer(layer);
    write_atomic(path, |out| {
        let mut buf = Vec::new();
        image
            .write()
            .to_buffered(std::io::Cursor::new(&mut buf))
            .map_err(|e| e.to_string())?;
        out.write_all(&buf).map_err(|e| e.to_string())
    })
}

/// Read a single-channel f32 OpenEXR map. Uses channel `Z` if present, else the only
/// channel; f16 and u32 samples are widened to f32.
pub fn read_exr_z(path: &Path) -> Result<MapF32, IoError> {
    use exr::prelude::*;
    let meta = exr::meta::MetaData::read_from_file(path, false)
        .map_err(|e| exr_err(path, "not a readable OpenEXR file", e))?;
    let header = meta
        .headers
        .first()
        .ok_or_else(|| IoError::format(path, "OpenEXR file has no layer"))?;
    let size = header.layer_size;
    check_dims(path, size.width() as u32, size.height() as u32)?;
    let img = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| exr_err(path, "corrupt OpenEXR file", e))?;
    let layer = img.layer_data;
    let list = &layer.channel_data.list;
    let ch = list
        .iter()
        .find(|c| c.name.to_string() == "Z")
        .or(if list.len() == 1 { list.first() } else { None })
        .ok_or_else(|| {
            IoError::format(
                path,
                format!(
                    "no channel `Z` among {} channels (write depth as a single channel named Z)",
                    list.len()
                ),
            )
        })?;
    let data: Vec<f32> = match &ch.sample_data {
        FlatSamples::F32(v) => v.clone(),
        FlatSamples::F16(v) => v.iter().map(|x| x.to_f32()).collect(),
        FlatSamples::U32(v) => v.iter().map(|&x| x as f32).collect(),
    };
    let (w, h) = (layer.size.width(), layer.size.height());
    check_len(path, data.len(), w, h)?;
    Ok(MapF32 {
        width: w,
        height: h,
        data,
    })
}

fn exr_err(path: &Path, what: &str, e: exr::error::Error) -> IoError {
    match e {
        exr::error::Error::Io(io) => IoError::os(path, io),
        other => IoError::format(path, format!("{what}: {other}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantisation_rounds_half_up_and_clamps() {
        assert_eq!(to_u8(0.5), 128);
        assert_eq!(to_u8(-1.0), 0);
        assert_eq!(to_u8(2.0), 255);
        assert_eq!(to_u8(f64::NAN), 0);
        assert_eq!(to_u16(1.0), 65535);
        assert_eq!(to_u16(0.5), 32768);
    }

    #[test]
    fn quantisation_equals_the_floor_formula() {
        let floor8 = |v: f64| {
            let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
            (v * 255.0 + 0.5).floor() as u8
        };
        let floor16 = |v: f64| {
            let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
            (v * 65535.0 + 0.5).floor() as u16
        };
        // Every 8-bit level and its neighbours in ulps, the rounding edges, a dense sweep.
        let mut vs: Vec<f64> = vec![-0.0, -1e-300, 1.0, 1.0 + 1e-12, f64::INFINITY];
        for k in 0..=512u32 {
            let e = (k as f64 + 0.5) / 255.0;
            let l = (k as f64 - 0.5) / 65535.0;
            for v in [e, l] {
                vs.extend([
                    v,
                    f64::from_bits(v.to_bits() + 1),
                    f64::from_bits(v.to_bits() - 1),
                ]);
            }
        }
        vs.extend((0..=200_000).map(|i| i as f64 / 200_000.0));
        for v in vs {
            assert_eq!(to_u8(v), floor8(v), "{v:e}");
            assert_eq!(to_u16(v), floor16(v), "{v:e}");
        }
    }

    #[test]
    fn png_and_exr_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let mut img = Rgb::filled(5, 3, [0.0, 0.5, 1.0]);
        img.planes[0][4] = 0.2;
        let p8 = dir.path().join("a.png");
        write_rgb8(&p8, &img).unwrap();
        let back = read_rgb(&p8).unwrap();
        assert_eq!(back.dims(), (5, 3));
        assert_eq!(to_u8(back.planes[0][4]), to_u8(0.2));
        let p16 = dir.path().join("b.png");
        write_rgb16(&p16, &img).unwrap();
        let back = read_rgb(&p16).unwrap();
        assert!((back.planes[0][4] - 0.2).abs() < 1.0 / 65535.0);
        let g = img.luminance();
        let pg = dir.path().join("g.png");
        write_grey16(&pg, &g).unwrap();
        let gb = read_grey(&pg).unwrap();
        assert!(gb
            .data
            .iter()
            .zip(&g.data)
            .all(|(a, b)| (a - b).abs() < 1e-4));
        assert!(read_grey(&p8).is_err());
        let pe = dir.path().join("d.exr");
        let d: Vec<f32> = (0..15).map(|i| i as f32 * 0.5).collect();
        write_exr_z(&pe, 5, 3, &d).unwrap();
        let m = read_exr_z(&pe).unwrap();
        assert_eq!((m.width, m.height), (5, 3));
        assert_eq!(m.data, d);
        // No temporary files left behind.
        let n = std::fs::read_dir(dir.path()).unwrap().count();
        assert_eq!(n, 4);
    }

    #[test]
    fn bad_files_name_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("junk.png");
        std::fs::write(&p, b"not a png").unwrap();
        let e = read_rgb(&p).unwrap_err().to_string();
        assert!(e.contains("junk.png"), "{e}");
        let e = read_exr_z(&p).unwrap_err().to_string();
        assert!(e.contains("junk.png"), "{e}");
        let e = read_rgb(&dir.path().join("missing.png"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing.png"), "{e}");
    }
}
