//! Pinhole camera intrinsics in the pixel convention used everywhere in mocap: continuous image
//! coordinates with the top-left corner of the image at (0, 0), so pixel (i, j) has its centre at
//! (i + 0.5, j + 0.5). In this convention resizing an image by (sx, sy) scales every intrinsic
//! parameter by the same factor, with no half-pixel terms.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// Focal lengths and principal point, in pixels of the image they belong to.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// The field of view assumed when the user gives no intrinsics, over the shorter image side.
    /// This is the reference implementation's default for internet videos.
    pub const DEFAULT_FOV_SHORTER_SIDE_DEG: f64 = 60.0;
    /// The largest focal length or principal point coordinate accepted, in pixels.
    pub const MAX_PIXELS: f64 = 1e7;

    /// A camera whose field of view over the shorter image side is `fov_deg`, principal point at
    /// the image centre.
    pub fn from_fov_shorter_side(width: u32, height: u32, fov_deg: f64) -> Self {
        let shorter = f64::from(width.min(height));
        let focal_px = 0.5 * shorter / (0.5 * fov_deg.to_radians()).tan();
        Self::from_focal(focal_px, width, height)
    }

    /// The default camera: 60° over the shorter side, i.e. f ≈ 0.866 · min(W, H).
    pub fn default_for(width: u32, height: u32) -> Self {
        Self::from_fov_shorter_side(width, height, Self::DEFAULT_FOV_SHORTER_SIDE_DEG)
    }

    /// Square pixels with focal length `focal_px`, principal point at the image centre.
    pub fn from_focal(focal_px: f64, width: u32, height: u32) -> Self {
        Self { fx: focal_px, fy: focal_px, cx: 0.5 * f64::from(width), cy: 0.5 * f64::from(height) }
    }

    /// The same camera for an image resized by (sx, sy), e.g. the working resolution.
    pub fn scaled(&self, sx: f64, sy: f64) -> Self {
        Self { fx: self.fx * sx, fy: self.fy * sy, cx: self.cx * sx, cy: self.cy * sy }
    }

    /// The horizontal and vertical fields of view of an image of this size, in degrees.
    pub fn fov_deg(&self, width: u32, height: u32) -> (f64, f64) {
        let h = 2.0 * (0.5 * f64::from(width) / self.fx).atan();
        let v = 2.0 * (0.5 * f64::from(height) / self.fy).atan();
        (h.to_degrees(), v.to_degrees())
    }

    /// Checks that the focal lengths are positive and everything is finite.
    pub fn validate(&self) -> Result<(), String> {
        let all = [self.fx, self.fy, self.cx, self.cy];
        if all.iter().any(|v| !v.is_finite()) {
            return Err(format!("intrinsics must be finite, got {self}"));
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(format!("focal lengths must be positive, got {self}"));
        }
        // Past these every projection underflows or overflows in f64 arithmetic downstream; no
        // real camera comes near them (a 1e7 px focal is a 0.0001° field of view on 4K).
        if all.iter().any(|v| v.abs() > Self::MAX_PIXELS) {
            return Err(format!("intrinsics must be at most {:e} pixels, got {self}", Self::MAX_PIXELS));
        }
        Ok(())
    }
}

impl fmt::Display for Intrinsics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Two decimals for a camera's values; an absurd one (in a refusal) in exponent form, not
        // as three hundred digits.
        let px = |v: f64| if v.abs() < 1e9 { format!("{v:.2}") } else { format!("{v:.3e}") };
        write!(f, "fx={} fy={} cx={} cy={}", px(self.fx), px(self.fy), px(self.cx), px(self.cy))
    }
}

/// Parses `fx,fy,cx,cy` (pixels of the original video).
impl FromStr for Intrinsics {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let values: Vec<f64> = s
            .split(',')
            .map(|v| v.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| format!("expected fx,fy,cx,cy as four numbers: {e}"))?;
        let [fx, fy, cx, cy] = values[..] else {
            return Err(format!("expected fx,fy,cx,cy as four numbers, got {} value(s)", values.len()));
        };
        let k = Self { fx, fy, cx, cy };
        k.validate()?;
        Ok(k)
    }
}

/// What the user asked for; resolved against the video's size by [`IntrinsicsSpec::resolve`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum IntrinsicsSpec {
    /// 60° over the shorter side.
    #[default]
    Default,
    /// `--focal F`: square pixels, principal point at the centre.
    Focal(f64),
    /// `--intrinsics fx,fy,cx,cy`.
    Full(Intrinsics),
}

/// Where the intrinsics in use came from (reported by `mocap info` and kept in provenance).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum IntrinsicsSource {
    /// Assumed: 60° field of view over the shorter image side.
    DefaultFov,
    /// Given by the user.
    User,
}

impl IntrinsicsSpec {
    /// The intrinsics for a (displayed) image of `width` × `height` pixels.
    pub fn resolve(&self, width: u32, height: u32) -> (Intrinsics, IntrinsicsSource) {
        match *self {
            Self::Default => (Intrinsics::default_for(width, height), IntrinsicsSource::DefaultFov),
            Self::Focal(f) => (Intrinsics::from_focal(f, width, height), IntrinsicsSource::User),
            Self::Full(k) => (k, IntrinsicsSource::User),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_sixty_degrees_over_the_shorter_side() {
        let k = Intrinsics::default_for(1920, 1080);
        let expected = 540.0 / 30f64.to_radians().tan();
        assert!((k.fx - expected).abs() < 1e-9 && (k.fy - expected).abs() < 1e-9);
        assert_eq!((k.cx, k.cy), (960.0, 540.0));
        let (_, vfov) = k.fov_deg(1920, 1080);
        assert!((vfov - 60.0).abs() < 1e-9);
        // Portrait: the shorter side is the width.
        let (hfov, _) = Intrinsics::default_for(1080, 1920).fov_deg(1080, 1920);
        assert!((hfov - 60.0).abs() < 1e-9);
    }

    #[test]
    fn scaling_keeps_the_principal_point_at_the_centre() {
        let k = Intrinsics::default_for(1920, 1080).scaled(0.125, 0.125);
        assert_eq!(k, Intrinsics::default_for(240, 135));
    }

    #[test]
    fn parses_four_numbers_and_rejects_the_rest() {
        let k: Intrinsics = "1000, 1001.5,640,360".parse().unwrap();
        assert_eq!(k, Intrinsics { fx: 1000.0, fy: 1001.5, cx: 640.0, cy: 360.0 });
        assert!("1000,1000,640".parse::<Intrinsics>().is_err());
        assert!("1000,x,640,360".parse::<Intrinsics>().is_err());
        assert!("-5,1000,640,360".parse::<Intrinsics>().is_err());
        assert!("NaN,1000,640,360".parse::<Intrinsics>().is_err());
    }
}
