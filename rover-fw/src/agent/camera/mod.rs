//! The camera the picture routine captures with: a trait with two backends,
//! hal-sim's cameras through its control socket ([`sim`]) and a Video4Linux2
//! device ([`v4l2`], behind the `v4l2` cargo feature), and the frame they give.
//!
//! Frames travel as binary PPM (P6): the thesis sends "image data (pixels)", and a
//! PPM is those pixels with a 15-byte header any viewer opens.

pub mod sim;
#[cfg(feature = "v4l2")]
pub mod v4l2;

/// Largest frame side accepted from a camera, pixels.
pub const MAX_SIDE: u32 = 4096;

/// Why a capture failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CameraError {
    /// The camera or its socket could not be reached.
    #[error("camera {path}: {reason}")]
    Unreachable {
        /// The device or socket.
        path: String,
        /// What failed.
        reason: String,
    },
    /// The camera answered with something that is not a frame.
    #[error("camera gave no usable frame: {0}")]
    BadFrame(String),
    /// No frame came in time.
    #[error("camera gave no frame within {0} ms")]
    Timeout(u32),
}

/// An RGB frame, 8 bits a channel, rows top to bottom.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width * height * 3` bytes.
    pub rgb: Vec<u8>,
}

/// A camera that takes one picture when asked.
pub trait Camera: Send {
    /// Captures a frame now.
    fn capture(&mut self) -> Result<Frame, CameraError>;
}

/// A boxed camera is one too.
impl<C: Camera + ?Sized> Camera for Box<C> {
    fn capture(&mut self) -> Result<Frame, CameraError> {
        (**self).capture()
    }
}

impl Frame {
    /// A frame of `rgb`, checked for its size.
    pub fn new(width: u32, height: u32, rgb: Vec<u8>) -> Result<Self, CameraError> {
        if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
            return Err(CameraError::BadFrame(format!(
                "{width}x{height} is outside 1x1..{MAX_SIDE}x{MAX_SIDE}"
            )));
        }
        let expected = width as usize * height as usize * 3;
        if rgb.len() != expected {
            return Err(CameraError::BadFrame(format!(
                "{width}x{height} needs {expected} bytes, got {}",
                rgb.len()
            )));
        }
        Ok(Self { width, height, rgb })
    }

    /// Reads a binary PPM (P6, maxval 255, one whitespace after the maxval).
    pub fn from_ppm(bytes: &[u8]) -> Result<Self, CameraError> {
        let bad = |why: &str| CameraError::BadFrame(format!("not a P6 PPM: {why}"));
        let mut fields = Vec::new();
        let mut at = 0;
        while fields.len() < 4 {
            while at < bytes.len() && bytes[at].is_ascii_whitespace() {
                at += 1;
            }
            if bytes.get(at) == Some(&b'#') {
                while at < bytes.len() && bytes[at] != b'\n' {
                    at += 1;
                }
                continue;
            }
            let start = at;
            while at < bytes.len() && !bytes[at].is_ascii_whitespace() {
                at += 1;
            }
            if start == at || at - start > 8 {
                return Err(bad("short or garbled header"));
            }
            fields.push(&bytes[start..at]);
        }
        if fields[0] != b"P6" {
            return Err(bad("magic is not P6"));
        }
        let number = |field: &[u8]| -> Result<u32, CameraError> {
            std::str::from_utf8(field)
                .ok()
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| bad("a size is not a number"))
        };
        let (width, height, maxval) = (number(fields[1])?, number(fields[2])?, number(fields[3])?);
        if maxval != 255 {
            return Err(bad("maxval is not 255"));
        }
        // Exactly one whitespace byte separates the header from the pixels.
        let pixels = bytes.get(at + 1..).ok_or_else(|| bad("no pixels"))?;
        Self::new(width, height, pixels.to_vec())
    }

    /// The frame as a binary PPM.
    pub fn to_ppm(&self) -> Vec<u8> {
        let mut out = format!("P6\n{} {}\n255\n", self.width, self.height).into_bytes();
        out.extend_from_slice(&self.rgb);
        out
    }

    /// Each side divided by `factor` (1 keeps the frame), every pixel the mean of
    /// its `factor x factor` block.
    pub fn downscaled(&self, factor: u32) -> Frame {
        let factor = factor.max(1);
        if factor == 1 {
            return self.clone();
        }
        let (w, h) = ((self.width / factor).max(1), (self.height / factor).max(1));
        let mut rgb = Vec::with_capacity(w as usize * h as usize * 3);
        for y in 0..h {
            for x in 0..w {
                let mut sum = [0u32; 3];
                let mut n = 0u32;
                for dy in 0..factor {
                    for dx in 0..factor {
                        let (sx, sy) = (x * factor + dx, y * factor + dy);
                        if sx < self.width && sy < self.height {
                            let i = (sy as usize * self.width as usize + sx as usize) * 3;
                            for (c, s) in sum.iter_mut().enumerate() {
                                *s += u32::from(self.rgb[i + c]);
                            }
                            n += 1;
                        }
                    }
                }
                rgb.extend(sum.iter().map(|&s| (s / n.max(1)) as u8));
            }
        }
        Frame {
            width: w,
            height: h,
            rgb,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_survives_ppm_and_downscaling_averages_blocks() {
        let rgb: Vec<u8> = (0..4 * 2 * 3).map(|i| (i * 10) as u8).collect();
        let frame = Frame::new(4, 2, rgb).expect("frame");
        let ppm = frame.to_ppm();
        assert!(ppm.starts_with(b"P6\n4 2\n255\n"));
        assert_eq!(Frame::from_ppm(&ppm).expect("parses"), frame);
        let half = frame.downscaled(2);
        assert_eq!((half.width, half.height), (2, 1));
        // Pixels (0,0) (1,0) (0,1) (1,1), red channel: 0, 30, 120, 150.
        assert_eq!(half.rgb[0], 75);
    }

    #[test]
    fn a_ppm_with_a_wrong_size_or_header_is_refused() {
        assert!(Frame::from_ppm(b"P6\n4 2\n255\nabc").is_err());
        assert!(Frame::from_ppm(b"P5\n1 1\n255\n\0").is_err());
        assert!(Frame::from_ppm(b"P6\n99999 1\n255\n").is_err());
        assert!(Frame::from_ppm(b"P6 1").is_err());
        let with_comment = b"P6\n# made here\n1 1\n255\n\x01\x02\x03";
        assert_eq!(
            Frame::from_ppm(with_comment).expect("comment").rgb,
            vec![1, 2, 3]
        );
    }
}
