//! Image → tensor: resize (letterbox, stretch, centre crop, or a box crop for top-down models),
//! channel layout, dtype and normalisation, with the exact inverse kept as an [`Affine`] record.
//!
//! Coordinates are continuous with pixel centres at +0.5 (pixel i covers [i, i+1)), in the tensor
//! and in the image alike; sampling is bilinear at the centres, like OpenCV's INTER_LINEAR.

use image::RgbImage;

/// Maps tensor coordinates to image coordinates: `x_img = x_tensor · sx + ox`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Affine {
    pub sx: f64,
    pub sy: f64,
    pub ox: f64,
    pub oy: f64,
}

impl Affine {
    pub fn to_image(&self, x: f64, y: f64) -> (f64, f64) {
        (x * self.sx + self.ox, y * self.sy + self.oy)
    }

    pub fn to_tensor(&self, x: f64, y: f64) -> (f64, f64) {
        ((x - self.ox) / self.sx, (y - self.oy) / self.sy)
    }

    /// This mapping followed by a uniform scale of the image (decoded size → original video size).
    pub fn then_scale(&self, kx: f64, ky: f64) -> Self {
        Self { sx: self.sx * kx, sy: self.sy * ky, ox: self.ox * kx, oy: self.oy * ky }
    }

    /// `[x0, y0, x1, y1]` in tensor coordinates → image coordinates.
    pub fn box_to_image(&self, b: [f64; 4]) -> [f64; 4] {
        let (x0, y0) = self.to_image(b[0], b[1]);
        let (x1, y1) = self.to_image(b[2], b[3]);
        [x0, y0, x1, y1]
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResizeMode {
    /// Keep the aspect ratio, fit inside, pad the rest (centred).
    Letterbox,
    /// Scale each axis independently to the tensor size.
    Stretch,
    /// Keep the aspect ratio, fill the tensor, cut the overhang (centred).
    Crop,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    Nchw,
    Nhwc,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DType {
    F32,
    U8,
    I32,
}

/// The tensor's spatial size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputSize {
    /// Width × height.
    Fixed(u32, u32),
    /// Keep the frame's aspect: the long side becomes `long_side`, each side rounded to a multiple
    /// of `multiple_of` (for models with dynamic spatial axes).
    LongSide { long_side: u32, multiple_of: u32 },
}

/// How pixels become tensor values: `(pixel · scale − mean[c]) / std[c]`, channels in RGB order
/// (or BGR), then cast to `dtype` (rounded for the integer types).
#[derive(Debug, Clone, PartialEq)]
pub struct TensorFormat {
    pub layout: Layout,
    pub dtype: DType,
    pub scale: f32,
    pub mean: [f32; 3],
    pub std: [f32; 3],
    pub bgr: bool,
    /// Pixel value (0..255, all channels) of the letterbox padding and of crops beyond the image.
    pub pad: u8,
}

/// Tensor size and mapping for a whole frame.
pub fn plan_frame(width: u32, height: u32, size: InputSize, mode: ResizeMode) -> ((u32, u32), Affine) {
    let (w, h) = (f64::from(width), f64::from(height));
    let (tw, th) = match size {
        InputSize::Fixed(tw, th) => (tw, th),
        InputSize::LongSide { long_side, multiple_of } => {
            let scale = f64::from(long_side) / w.max(h);
            let m = f64::from(multiple_of.max(1));
            let side = |v: f64| (((v * scale) / m).round().max(1.0) * m) as u32;
            (side(w), side(h))
        }
    };
    let affine = fit_region([0.0, 0.0, w, h], tw, th, mode);
    ((tw, th), affine)
}

/// The mapping that puts the image region `[x0, y0, x1, y1]` into a `tw × th` tensor.
pub fn fit_region(region: [f64; 4], tw: u32, th: u32, mode: ResizeMode) -> Affine {
    let (rw, rh) = ((region[2] - region[0]).max(1e-6), (region[3] - region[1]).max(1e-6));
    let (tw, th) = (f64::from(tw), f64::from(th));
    let (kx, ky) = match mode {
        ResizeMode::Stretch => (tw / rw, th / rh),
        ResizeMode::Letterbox => {
            let k = (tw / rw).min(th / rh);
            (k, k)
        }
        ResizeMode::Crop => {
            let k = (tw / rw).max(th / rh);
            (k, k)
        }
    };
    // Centre the region in the tensor: tensor centre ↔ region centre.
    let (pad_x, pad_y) = ((tw - rw * kx) / 2.0, (th - rh * ky) / 2.0);
    Affine { sx: 1.0 / kx, sy: 1.0 / ky, ox: region[0] - pad_x / kx, oy: region[1] - pad_y / ky }
}

/// The square crop a top-down model gets for a person box: centred on the box, side =
/// `expand` × the longer box side.
pub fn square_around(b: [f64; 4], expand: f64) -> [f64; 4] {
    let (cx, cy) = ((b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0);
    let half = (b[2] - b[0]).max(b[3] - b[1]).max(1.0) * expand / 2.0;
    [cx - half, cy - half, cx + half, cy + half]
}

/// A batch of input tensors being filled.
pub struct TensorBatch {
    pub shape: Vec<i64>,
    pub values: Vec<f32>,
    width: usize,
    height: usize,
}

impl TensorBatch {
    pub fn new(batch: usize, width: u32, height: u32, layout: Layout) -> Self {
        let (w, h) = (width as usize, height as usize);
        let shape = match layout {
            Layout::Nchw => vec![batch as i64, 3, h as i64, w as i64],
            Layout::Nhwc => vec![batch as i64, h as i64, w as i64, 3],
        };
        Self { shape, values: vec![0.0; batch * 3 * w * h], width: w, height: h }
    }

    /// A batch from values already laid out (golden tensors, tests). Values of integer-typed
    /// inputs are given as f32 and rounded when the batch is cast.
    pub fn from_values(shape: Vec<i64>, values: Vec<f32>) -> Self {
        let (height, width) = match shape[..] {
            [_, 3, h, w] => (h as usize, w as usize),
            [_, h, w, _] => (h as usize, w as usize),
            _ => (0, 0),
        };
        Self { shape, values, width, height }
    }

    /// Samples `image` through `affine` into batch item `item`.
    pub fn fill(&mut self, item: usize, image: &RgbImage, affine: &Affine, format: &TensorFormat) {
        let (w, h) = (self.width, self.height);
        let plane = w * h;
        let out = &mut self.values[item * 3 * plane..(item + 1) * 3 * plane];
        let xs = axis_taps(w, affine.sx, affine.ox, image.width());
        let ys = axis_taps(h, affine.sy, affine.oy, image.height());
        let raw = image.as_raw();
        let stride = image.width() as usize * 3;
        let pad = f32::from(format.pad);
        let channel_of = |c: usize| if format.bgr { 2 - c } else { c };
        // Per tensor channel: (p·scale − mean)/std = p·gain − offset.
        let normalise: [(f32, f32); 3] =
            std::array::from_fn(|c| (format.scale / format.std[c], format.mean[c] / format.std[c]));
        for (y, ty) in ys.iter().enumerate() {
            for (x, tx) in xs.iter().enumerate() {
                let mut rgb = [pad; 3];
                if let (Some(ty), Some(tx)) = (ty, tx) {
                    for (c, value) in rgb.iter_mut().enumerate() {
                        let at = |row: usize, col: usize| f32::from(raw[row * stride + col * 3 + c]);
                        let top = at(ty.i0, tx.i0) * (1.0 - tx.f) + at(ty.i0, tx.i1) * tx.f;
                        let bottom = at(ty.i1, tx.i0) * (1.0 - tx.f) + at(ty.i1, tx.i1) * tx.f;
                        *value = top * (1.0 - ty.f) + bottom * ty.f;
                    }
                }
                for (c, (gain, offset)) in normalise.iter().enumerate() {
                    let v = rgb[channel_of(c)] * gain - offset;
                    let index = match format.layout {
                        Layout::Nchw => c * plane + y * w + x,
                        Layout::Nhwc => (y * w + x) * 3 + c,
                    };
                    out[index] = v;
                }
            }
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Tap {
    i0: usize,
    i1: usize,
    f: f32,
}

/// Per tensor column (or row): the two source pixels and the weight, or `None` outside the image.
fn axis_taps(n: usize, scale: f64, offset: f64, source_len: u32) -> Vec<Option<Tap>> {
    let len = f64::from(source_len);
    (0..n)
        .map(|i| {
            let x = (i as f64 + 0.5) * scale + offset;
            if !(0.0..=len).contains(&x) {
                return None;
            }
            let p = (x - 0.5).clamp(0.0, len - 1.0);
            let i0 = p.floor() as usize;
            let i1 = (i0 + 1).min(source_len as usize - 1);
            Some(Tap { i0, i1, f: (p - i0 as f64) as f32 })
        })
        .collect()
}

/// A tensor in the dtype the model wants.
pub enum TensorData {
    F32(Vec<f32>),
    U8(Vec<u8>),
    I32(Vec<i32>),
}

impl TensorBatch {
    pub fn into_dtype(self, dtype: DType) -> (Vec<i64>, TensorData) {
        let data = match dtype {
            DType::F32 => TensorData::F32(self.values),
            DType::U8 => {
                TensorData::U8(self.values.iter().map(|v| v.round().clamp(0.0, 255.0) as u8).collect())
            }
            DType::I32 => TensorData::I32(self.values.iter().map(|v| v.round() as i32).collect()),
        };
        (self.shape, data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn format(layout: Layout) -> TensorFormat {
        TensorFormat {
            layout,
            dtype: DType::F32,
            scale: 1.0,
            mean: [0.0; 3],
            std: [1.0; 3],
            bgr: false,
            pad: 114,
        }
    }

    #[test]
    fn letterbox_inverse_is_exact() {
        let ((tw, th), a) = plan_frame(640, 480, InputSize::Fixed(320, 320), ResizeMode::Letterbox);
        assert_eq!((tw, th), (320, 320));
        // 640x480 → 320x240 content, 40 px bands above and below.
        assert_eq!(a.to_tensor(0.0, 0.0), (0.0, 40.0));
        assert_eq!(a.to_tensor(640.0, 480.0), (320.0, 280.0));
        let (x, y) = a.to_image(a.to_tensor(123.25, 77.5).0, a.to_tensor(123.25, 77.5).1);
        assert!((x - 123.25).abs() < 1e-9 && (y - 77.5).abs() < 1e-9);
    }

    #[test]
    fn crop_and_stretch_mappings() {
        let (_, crop) = plan_frame(200, 100, InputSize::Fixed(50, 50), ResizeMode::Crop);
        // Scale 0.5, the middle 100x100 of the image fills the tensor.
        assert_eq!(crop.to_image(0.0, 0.0), (50.0, 0.0));
        assert_eq!(crop.to_image(50.0, 50.0), (150.0, 100.0));
        let (_, stretch) = plan_frame(200, 100, InputSize::Fixed(50, 50), ResizeMode::Stretch);
        assert_eq!(stretch.to_image(50.0, 50.0), (200.0, 100.0));
        let ((w, h), _) = plan_frame(
            1920,
            1080,
            InputSize::LongSide { long_side: 256, multiple_of: 32 },
            ResizeMode::Stretch,
        );
        assert_eq!((w, h), (256, 160));
    }

    #[test]
    fn fill_pads_normalises_and_lays_out() {
        // 4x2 image, pixel (x, y) = (10x, 20y, 100).
        let image = RgbImage::from_fn(4, 2, |x, y| image::Rgb([10 * x as u8, 20 * y as u8, 100]));
        let ((tw, th), a) = plan_frame(4, 2, InputSize::Fixed(4, 4), ResizeMode::Letterbox);
        let mut f = format(Layout::Nchw);
        f.scale = 0.5;
        f.mean = [1.0, 2.0, 3.0];
        f.std = [1.0, 2.0, 4.0];
        let mut batch = TensorBatch::new(1, tw, th, Layout::Nchw);
        batch.fill(0, &image, &a, &f);
        let v = |c: usize, y: usize, x: usize| batch.values[c * 16 + y * 4 + x];
        // Row 0 is padding: (114·0.5 − mean)/std.
        assert_eq!(v(0, 0, 0), 56.0);
        assert_eq!(v(2, 0, 3), (57.0 - 3.0) / 4.0);
        // Rows 1..3 are the image at scale 1: pixel (3, 1) → R = 30·0.5 − 1, G = (20·0.5 − 2)/2.
        assert_eq!(v(0, 2, 3), 14.0);
        assert_eq!(v(1, 2, 3), 4.0);
        let mut nhwc = TensorBatch::new(1, tw, th, Layout::Nhwc);
        let mut g = f.clone();
        g.layout = Layout::Nhwc;
        g.bgr = true;
        nhwc.fill(0, &image, &a, &g);
        // BGR: tensor channel 0 is the blue source channel, normalised with mean[0]/std[0].
        assert_eq!(nhwc.values[(2 * 4 + 3) * 3], 100.0 * 0.5 - 1.0);
    }

    #[test]
    fn bilinear_matches_half_pixel_resize() {
        // Downscale 4→2 columns: tensor column 0 samples at image x = 1.0 (between pixels 0 and 1).
        let image = RgbImage::from_fn(4, 1, |x, _| image::Rgb([40 * x as u8, 0, 0]));
        let (_, a) = plan_frame(4, 1, InputSize::Fixed(2, 1), ResizeMode::Stretch);
        let mut batch = TensorBatch::new(1, 2, 1, Layout::Nhwc);
        batch.fill(0, &image, &a, &format(Layout::Nhwc));
        assert_eq!(batch.values[0], 20.0);
        assert_eq!(batch.values[3], 100.0);
    }
}
