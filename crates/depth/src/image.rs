//! Depth frames: decoding of the encodings robots send (ROS REP 118 `16UC1` millimetres, `32FC1`
//! metres, TUM 16-bit PNG with 5000 = 1 m) into a preallocated buffer of metres.
//!
//! In the buffer, "no reading" (0 mm, NaN, ±∞, outside the camera's valid range, or removed as
//! the robot or as speckle) is stored as `+∞`, so the distance kernel needs no branch for it:
//! an infinitely far pixel is never within ρ. Rows are padded to a multiple of [`ROW_ALIGN`]
//! pixels (padding = no reading) so the kernel works on whole vector lanes.

use crate::{Camera, DepthError, DepthRange};

/// Row alignment of [`DepthImage`] buffers, pixels (the widest SIMD lane count of the kernel).
pub const ROW_ALIGN: usize = 16;

/// Rows per tile of the per-tile minimum depth of a [`DepthImage`]; tiles are
/// [`ROW_ALIGN`] columns wide.
pub(crate) const TILE_ROWS: usize = 8;

/// The stored value of a pixel with no reading.
pub const NO_READING: f32 = f32::INFINITY;

/// TUM RGB-D convention: PNG value 5000 = 1 m.
pub const TUM_UNITS_PER_M: f64 = 5000.0;

/// Encodings of raw depth buffers (ROS `sensor_msgs/Image.encoding`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// `16UC1` (or `mono16`): unsigned 16-bit millimetres, 0 = no reading.
    Mono16Millimetres,
    /// `32FC1`: 32-bit float metres, NaN/±∞ = no reading.
    Float32Metres,
}

impl Encoding {
    /// The encoding of a ROS encoding name (`16UC1`, `mono16`, `32FC1`).
    pub fn from_ros_name(name: &str) -> Result<Encoding, DepthError> {
        match name {
            "16UC1" | "mono16" => Ok(Encoding::Mono16Millimetres),
            "32FC1" => Ok(Encoding::Float32Metres),
            other => Err(DepthError::UnsupportedEncoding(other.to_owned())),
        }
    }

    fn bytes_per_pixel(self) -> usize {
        match self {
            Encoding::Mono16Millimetres => 2,
            Encoding::Float32Metres => 4,
        }
    }
}

/// A raw depth buffer as a `sensor_msgs/Image` carries it (borrowed).
#[derive(Debug, Clone, Copy)]
pub struct RawDepth<'a> {
    /// Pixel encoding.
    pub encoding: Encoding,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Bytes from one row to the next (≥ width × bytes per pixel).
    pub step: usize,
    /// Byte order of the samples (`is_bigendian`).
    pub big_endian: bool,
    /// The samples.
    pub data: &'a [u8],
}

/// A depth frame in metres, sized for one camera, allocated once and refilled per frame.
///
/// Besides the pixels it keeps, per tile of [`ROW_ALIGN`] × 8 pixels, a lower bound of the
/// tile's depths (`+∞` for a tile with no reading), so the distance kernel skips whole tiles
/// that are farther than ρ behind a control point. Every method that can lower a depth
/// recomputes it; clearing pixels only raises depths, so the bound stays valid.
#[derive(Debug)]
pub struct DepthImage {
    width: u32,
    height: u32,
    stride: usize,
    data: Vec<f32>,
    tile_min: Vec<f32>,
}

/// Equal when the pixels are (the tile bounds are a cache of them).
impl PartialEq for DepthImage {
    fn eq(&self, other: &Self) -> bool {
        (self.width, self.height, self.stride) == (other.width, other.height, other.stride)
            && self.data == other.data
    }
}

impl Clone for DepthImage {
    fn clone(&self) -> Self {
        DepthImage { data: self.data.clone(), tile_min: self.tile_min.clone(), ..*self }
    }

    /// Reuses the buffers: no allocation between images of one size.
    fn clone_from(&mut self, source: &Self) {
        (self.width, self.height, self.stride) = (source.width, source.height, source.stride);
        self.data.clone_from(&source.data);
        self.tile_min.clone_from(&source.tile_min);
    }
}

impl DepthImage {
    /// An image of `width × height` pixels with no reading anywhere. Sides are limited to
    /// [`crate::MAX_IMAGE_SIDE`] (checked: a bad size is an error, not a huge allocation).
    pub fn new(width: u32, height: u32) -> Result<DepthImage, DepthError> {
        crate::Intrinsics { width, height, fx: 1.0, fy: 1.0, cx: 0.0, cy: 0.0 }.validate()?;
        let stride = (width as usize).div_ceil(ROW_ALIGN) * ROW_ALIGN;
        let tiles = stride / ROW_ALIGN * (height as usize).div_ceil(TILE_ROWS);
        Ok(DepthImage {
            width,
            height,
            stride,
            data: vec![NO_READING; stride * height as usize],
            tile_min: vec![NO_READING; tiles],
        })
    }

    /// An empty image of the camera's size.
    pub fn for_camera(camera: &Camera) -> DepthImage {
        let i = camera.intrinsics();
        DepthImage::new(i.width, i.height).expect("a validated camera has a valid size")
    }

    /// Width, pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height, pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Pixels from one row to the next in [`DepthImage::as_slice`] (a multiple of [`ROW_ALIGN`]).
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// The whole buffer, row-major with [`DepthImage::stride`]; no reading = `+∞`.
    pub fn as_slice(&self) -> &[f32] {
        &self.data
    }

    /// The depth of pixel `(u, v)` in metres, `None` when it has no reading or is outside.
    pub fn get(&self, u: u32, v: u32) -> Option<f32> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let d = self.data[v as usize * self.stride + u as usize];
        d.is_finite().then_some(d)
    }

    /// Marks pixel `(u, v)` as "no reading" (no effect outside the image).
    pub fn clear(&mut self, u: u32, v: u32) {
        if u < self.width && v < self.height {
            self.data[v as usize * self.stride + u as usize] = NO_READING;
        }
    }

    /// Sets every pixel to "no reading".
    pub fn fill_no_reading(&mut self) {
        self.data.fill(NO_READING);
        self.tile_min.fill(NO_READING);
    }

    /// Number of pixels with a reading.
    pub fn valid_count(&self) -> usize {
        self.rows().map(|r| r.iter().filter(|d| d.is_finite()).count()).sum()
    }

    /// Rows without their padding.
    pub(crate) fn rows(&self) -> impl Iterator<Item = &[f32]> {
        self.data.chunks_exact(self.stride).map(|r| &r[..self.width as usize])
    }

    /// Lets `f` change the pixels or exchange the buffer for one of the same length (the
    /// self-removal's filter output, without a copy), then recomputes the tile bounds.
    pub(crate) fn modify<R>(&mut self, f: impl FnOnce(&mut Vec<f32>) -> R) -> R {
        let len = self.data.len();
        let r = f(&mut self.data);
        assert_eq!(self.data.len(), len, "a depth image's buffer keeps its length");
        self.update_tiles();
        r
    }

    /// Per-tile lower bounds of the depth, row-major, `stride / ROW_ALIGN` tiles per tile row.
    pub(crate) fn tile_min(&self) -> &[f32] {
        &self.tile_min
    }

    fn update_tiles(&mut self) {
        for tile_row in 0..self.tile_min.len() / (self.stride / ROW_ALIGN) {
            self.update_tile_row(tile_row);
        }
    }

    /// The tile bounds of one row of tiles (image rows `TILE_ROWS · tile_row ..`).
    fn update_tile_row(&mut self, tile_row: usize) {
        let tiles_x = self.stride / ROW_ALIGN;
        let rows = &self.data[tile_row * TILE_ROWS * self.stride..];
        let rows = &rows[..rows.len().min(TILE_ROWS * self.stride)];
        let mins = &mut self.tile_min[tile_row * tiles_x..][..tiles_x];
        for (t, m) in mins.iter_mut().enumerate() {
            // Lane-wise over the tile's rows, then across lanes (`<` rather than `f32::min`:
            // no NaN is stored, and this vectorises).
            let mut lanes = [NO_READING; ROW_ALIGN];
            for row in rows.chunks_exact(self.stride) {
                for (l, &d) in lanes.iter_mut().zip(&row[t * ROW_ALIGN..][..ROW_ALIGN]) {
                    *l = if d < *l { d } else { *l };
                }
            }
            *m = lanes.iter().fold(NO_READING, |a, &b| if b < a { b } else { a });
        }
    }

    /// Lets `f` change the pixels as [`DepthImage::modify`] does, but sets every tile bound to
    /// 0 (a bound that holds for any image, so no tile is ever skipped) instead of computing
    /// them: for an image that is rendered every frame and never scanned (the self-removal's
    /// virtual depth).
    pub(crate) fn modify_unbounded<R>(&mut self, f: impl FnOnce(&mut [f32]) -> R) -> R {
        let r = f(&mut self.data);
        self.tile_min.fill(0.0);
        r
    }

    fn check_size(&self, width: u32, height: u32) -> Result<(), DepthError> {
        if (width, height) == (self.width, self.height) {
            Ok(())
        } else {
            Err(DepthError::SizeMismatch {
                width: self.width,
                height: self.height,
                got_width: width,
                got_height: height,
            })
        }
    }

    /// Fills the image from metres, row-major without padding (`width × height` values);
    /// NaN, ±∞, ≤ 0 and values outside `range` become "no reading".
    pub fn load_metres(&mut self, metres: &[f32], range: &DepthRange) -> Result<(), DepthError> {
        let w = self.width as usize;
        let n = w * self.height as usize;
        if metres.len() != n {
            return Err(DepthError::LengthMismatch {
                what: "metres buffer vs image size",
                expected: n,
                got: metres.len(),
            });
        }
        let (lo, hi) = range_f32(range);
        // A row of tiles at a time, its bounds while its pixels are still in cache.
        let band = self.stride * TILE_ROWS;
        for tile_row in 0..self.data.len().div_ceil(band) {
            let end = (tile_row * band + band).min(self.data.len());
            let dst = &mut self.data[tile_row * band..end];
            let src = &metres[tile_row * TILE_ROWS * w..];
            for (dst, src) in dst.chunks_exact_mut(self.stride).zip(src.chunks_exact(w)) {
                for (d, &s) in dst.iter_mut().zip(src) {
                    *d = keep(s, lo, hi);
                }
            }
            self.update_tile_row(tile_row);
        }
        Ok(())
    }

    /// Decodes a raw `16UC1`/`32FC1` buffer (checks size, step and length first; on error the
    /// image is left unchanged).
    pub fn decode(&mut self, raw: &RawDepth<'_>, range: &DepthRange) -> Result<(), DepthError> {
        self.check_size(raw.width, raw.height)?;
        let bpp = raw.encoding.bytes_per_pixel();
        let row = self.width as usize * bpp;
        if raw.step < row {
            return Err(DepthError::BadStep { step: raw.step, row });
        }
        let needed = raw.step * (self.height as usize - 1) + row;
        if raw.data.len() < needed {
            return Err(DepthError::Truncated { needed, got: raw.data.len() });
        }
        let (lo, hi) = range_f32(range);
        let (w, stride) = (self.width as usize, self.stride);
        for (v, dst) in self.data.chunks_exact_mut(stride).enumerate() {
            let src = &raw.data[v * raw.step..v * raw.step + row];
            match raw.encoding {
                Encoding::Mono16Millimetres => {
                    for (d, b) in dst[..w].iter_mut().zip(src.chunks_exact(2)) {
                        let b = [b[0], b[1]];
                        let mm = if raw.big_endian {
                            u16::from_be_bytes(b)
                        } else {
                            u16::from_le_bytes(b)
                        };
                        *d = keep(mm as f32 * 1e-3, lo, hi);
                    }
                }
                Encoding::Float32Metres => {
                    for (d, b) in dst[..w].iter_mut().zip(src.chunks_exact(4)) {
                        let b = [b[0], b[1], b[2], b[3]];
                        let m = if raw.big_endian {
                            f32::from_be_bytes(b)
                        } else {
                            f32::from_le_bytes(b)
                        };
                        *d = keep(m, lo, hi);
                    }
                }
            }
        }
        self.update_tiles();
        Ok(())
    }

    /// Decodes a TUM-convention PNG (16-bit greyscale, 5000 = 1 m, 0 = missing). Any other PNG
    /// format, a different size or a corrupt file is an error; on error the image is unchanged.
    /// (The PNG decoder allocates; decoding runs once per frame, not per evaluation.)
    pub fn decode_tum_png(
        &mut self,
        png_bytes: &[u8],
        range: &DepthRange,
    ) -> Result<(), DepthError> {
        let png_err = |e: png::DecodingError| DepthError::Png(e.to_string());
        let decoder = png::Decoder::new(std::io::Cursor::new(png_bytes));
        let mut reader = decoder.read_info().map_err(png_err)?;
        let info = reader.info();
        self.check_size(info.width, info.height)?;
        if info.color_type != png::ColorType::Grayscale || info.bit_depth != png::BitDepth::Sixteen
        {
            return Err(DepthError::UnsupportedEncoding(format!(
                "PNG {:?} {}-bit (TUM depth is 16-bit greyscale)",
                info.color_type, info.bit_depth as u8
            )));
        }
        let size =
            reader.output_buffer_size().ok_or_else(|| DepthError::Png("image too large".into()))?;
        let mut buf = vec![0u8; size];
        let frame = reader.next_frame(&mut buf).map_err(png_err)?;
        let (lo, hi) = range_f32(range);
        let (w, stride) = (self.width as usize, self.stride);
        for (v, dst) in self.data.chunks_exact_mut(stride).enumerate() {
            let src = &buf[v * frame.line_size..v * frame.line_size + 2 * w];
            for (d, b) in dst[..w].iter_mut().zip(src.chunks_exact(2)) {
                let units = u16::from_be_bytes([b[0], b[1]]);
                *d = keep((units as f64 / TUM_UNITS_PER_M) as f32, lo, hi);
            }
        }
        self.update_tiles();
        Ok(())
    }

    /// Encodes the image as a TUM-convention PNG (16-bit greyscale, 5000 = 1 m; no reading and
    /// depths beyond 13.107 m → 0). For recording frames and building test data.
    pub fn encode_tum_png(&self) -> Result<Vec<u8>, DepthError> {
        let mut samples = Vec::with_capacity(2 * self.width as usize * self.height as usize);
        for row in self.rows() {
            for &d in row {
                let units = (d as f64 * TUM_UNITS_PER_M).round();
                let units =
                    if units.is_finite() && units <= u16::MAX as f64 { units as u16 } else { 0 };
                samples.extend_from_slice(&units.to_be_bytes());
            }
        }
        let mut out = Vec::new();
        let mut enc = png::Encoder::new(&mut out, self.width, self.height);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Sixteen);
        let enc_err = |e: png::EncodingError| DepthError::Png(e.to_string());
        let mut writer = enc.write_header().map_err(enc_err)?;
        writer.write_image_data(&samples).map_err(enc_err)?;
        writer.finish().map_err(enc_err)?;
        Ok(out)
    }
}

fn range_f32(range: &DepthRange) -> (f32, f32) {
    (range.min_m as f32, range.max_m as f32)
}

/// The stored value of a reading `z` metres: itself if valid, else [`NO_READING`].
#[inline]
fn keep(z: f32, lo: f32, hi: f32) -> f32 {
    if z >= lo && z <= hi { z } else { NO_READING }
}
