//! Netpbm images: the header tokens shared by the map's PGM ([`super::map_file`])
//! and the binary PPM (P6) colour frames that training reads.
//!
//! A PPM is `P6`, whitespace, width, height and maximum value as ASCII decimals
//! (with `#` comments to the end of a line anywhere between them), exactly one
//! whitespace byte, then `width x height` pixels of three bytes (R, G, B), rows top
//! to bottom. A frame comes from outside: the size is checked against
//! [`MAX_PPM_PIXELS`] before any buffer is allocated, the file is read with a
//! bound, and every malformed header is an error, never a panic.

use std::fmt;
use std::io::Read as _;
use std::path::{Path, PathBuf};

use super::features::{ImageError, MAX_IMAGE_SIDE_PX, RgbImage};

/// Most pixels a PPM may hold (4096 x 4096; the rover's cameras give 640 x 480).
pub const MAX_PPM_PIXELS: usize = 4096 * 4096;

/// Longest header accepted, bytes (comments included).
pub const MAX_HEADER_BYTES: usize = 4096;

/// Why a PPM could not be read.
#[derive(Debug)]
#[non_exhaustive]
pub enum PpmError {
    /// The file could not be opened or read.
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The bytes are not a PPM this reader takes; the text says what is wrong.
    Format(String),
    /// The file is not a PPM this reader takes.
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
}

impl fmt::Display for PpmError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { path, source } => write!(f, "cannot read {}: {source}", path.display()),
            Self::Format(why) => write!(f, "not a usable binary PPM (P6): {why}"),
            Self::File { path, why } => {
                write!(
                    f,
                    "{} is not a usable binary PPM (P6): {why}",
                    path.display()
                )
            }
        }
    }
}

impl std::error::Error for PpmError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            Self::Format(_) | Self::File { .. } => None,
        }
    }
}

/// An owned RGB8 image decoded from a PPM.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PpmImage {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Row-major, three bytes per pixel, scaled to a maximum of 255.
    pub data: Vec<u8>,
}

impl PpmImage {
    /// The image as the detector takes it.
    pub fn as_rgb(&self) -> Result<RgbImage<'_>, ImageError> {
        RgbImage::new(self.width, self.height, &self.data)
    }
}

/// Skips whitespace and `#` comments, then reads one decimal header token of at
/// most nine digits (so it cannot overflow); `None` when there is none.
pub(crate) fn header_number(bytes: &[u8], pos: &mut usize) -> Option<usize> {
    loop {
        match bytes.get(*pos) {
            Some(b) if b.is_ascii_whitespace() => *pos += 1,
            Some(b'#') => {
                while bytes.get(*pos).is_some_and(|&b| b != b'\n') {
                    *pos += 1;
                }
            }
            _ => break,
        }
    }
    let start = *pos;
    while bytes.get(*pos).is_some_and(u8::is_ascii_digit) {
        *pos += 1;
    }
    let digits = &bytes[start..*pos];
    if digits.is_empty() || digits.len() > 9 {
        return None;
    }
    // Nine ASCII digits always fit a usize.
    Some(digits.iter().fold(0, |n, d| n * 10 + usize::from(d - b'0')))
}

/// Decodes a binary PPM (P6) with a maximum value of 1 to 255 (scaled to 255).
pub fn parse_ppm(bytes: &[u8]) -> Result<PpmImage, PpmError> {
    let bad = |why: String| Err(PpmError::Format(why));
    match bytes.get(..2) {
        Some(b"P6") => {}
        Some(b"P3") => return bad("ASCII PPM (P3) is not supported, save it as P6".into()),
        _ => return bad("it does not start with P6".into()),
    }
    let mut pos = 2;
    let mut field = |what: &str| {
        header_number(bytes, &mut pos)
            .filter(|_| pos <= MAX_HEADER_BYTES)
            .ok_or_else(|| {
                PpmError::Format(format!(
                    "the header's {what} is missing or not a number \
                     (within the first {MAX_HEADER_BYTES} bytes)"
                ))
            })
    };
    let width = field("width")?;
    let height = field("height")?;
    let maxval = field("maximum value")?;
    let side_ok = |s: usize| (1..=MAX_IMAGE_SIDE_PX).contains(&s);
    if !side_ok(width) || !side_ok(height) || width * height > MAX_PPM_PIXELS {
        return bad(format!(
            "size {width}x{height} is outside 1..={MAX_IMAGE_SIDE_PX} a side \
             or {MAX_PPM_PIXELS} pixels"
        ));
    }
    if !(1..=255).contains(&maxval) {
        return bad(format!(
            "maximum value {maxval} is outside 1..=255 (16-bit PPM is not supported)"
        ));
    }
    // Exactly one whitespace byte separates the header from the data.
    if !bytes.get(pos).is_some_and(u8::is_ascii_whitespace) {
        return bad("the header does not end in whitespace".into());
    }
    let data = &bytes[pos + 1..];
    let expected = width * height * 3;
    if data.len() != expected {
        return bad(format!(
            "{} data bytes for {width}x{height} pixels (expected {expected})",
            data.len()
        ));
    }
    let data = if maxval == 255 {
        data.to_vec()
    } else {
        let top = maxval as u8;
        data.iter()
            .map(|&v| (u16::from(v.min(top)) * 255 / u16::from(top)) as u8)
            .collect()
    };
    Ok(PpmImage {
        width,
        height,
        data,
    })
}

/// Reads and decodes the PPM at `path`, reading no more than the largest PPM
/// accepted could need.
pub fn read_ppm(path: &Path) -> Result<PpmImage, PpmError> {
    let io = |source| PpmError::Io {
        path: path.to_owned(),
        source,
    };
    let limit = (MAX_HEADER_BYTES + 1 + MAX_PPM_PIXELS * 3) as u64;
    let file = std::fs::File::open(path).map_err(io)?;
    let mut bytes = Vec::new();
    file.take(limit + 1).read_to_end(&mut bytes).map_err(io)?;
    let in_file = |why: String| PpmError::File {
        path: path.to_owned(),
        why,
    };
    if bytes.len() as u64 > limit {
        return Err(in_file(format!(
            "larger than the {limit} bytes the largest accepted PPM needs"
        )));
    }
    parse_ppm(&bytes).map_err(|e| match e {
        PpmError::Format(why) => in_file(why),
        other => other,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ppm(header: &str, data: &[u8]) -> Vec<u8> {
        let mut bytes = header.as_bytes().to_vec();
        bytes.extend_from_slice(data);
        bytes
    }

    #[test]
    fn a_ppm_with_comments_decodes_to_its_pixels() {
        let pixels = [1, 2, 3, 4, 5, 6, 7, 8, 9, 250, 251, 252];
        let bytes = ppm("P6\n# made by hand\n2 # width\n2\n255\n", &pixels);
        let image = parse_ppm(&bytes).unwrap();
        assert_eq!((image.width, image.height), (2, 2));
        assert_eq!(image.data, pixels);
        assert_eq!(image.as_rgb().unwrap().width(), 2);
        // The byte after the header is data, even when it looks like whitespace.
        let image = parse_ppm(&ppm("P6 1 1 255 ", b"\n\n\n")).unwrap();
        assert_eq!(image.data, b"\n\n\n");
    }

    #[test]
    fn a_smaller_maximum_value_is_scaled_to_255() {
        let image = parse_ppm(&ppm("P6 2 1 15\n", &[0, 15, 7, 15, 20, 1])).unwrap();
        assert_eq!(image.data, [0, 255, 119, 255, 255, 17]);
    }

    #[test]
    fn hostile_and_malformed_ppms_are_refused_with_what_is_wrong() {
        let nines = format!("P6 999999999 999999999 255\n{}", "\0".repeat(10));
        let long_comment = format!("P6\n#{}\n1 1 255\n\0\0\0", "x".repeat(5000));
        let cases: [(Vec<u8>, &str); 14] = [
            (Vec::new(), "does not start with P6"),
            (b"P5 1 1 255\n\0".to_vec(), "does not start with P6"),
            (b"P3 1 1 255\n0 0 0".to_vec(), "ASCII PPM (P3)"),
            (b"P6".to_vec(), "width is missing"),
            (b"P6 2".to_vec(), "height is missing"),
            (b"P6 2 2".to_vec(), "maximum value is missing"),
            (b"P6 -2 2 255\n".to_vec(), "width is missing"),
            (b"P6 1234567890 2 255\n".to_vec(), "width is missing"),
            (nines.into_bytes(), "outside 1..=8192"),
            (b"P6 0 2 255\n".to_vec(), "size 0x2"),
            (
                b"P6 1 1 65535\n\0\0\0\0\0\0".to_vec(),
                "maximum value 65535",
            ),
            (b"P6 1 1 255".to_vec(), "does not end in whitespace"),
            (ppm("P6 2 1 255\n", &[0; 5]), "5 data bytes"),
            (long_comment.into_bytes(), "width is missing"),
        ];
        for (bytes, expected) in cases {
            let err = parse_ppm(&bytes).unwrap_err().to_string();
            assert!(err.contains(expected), "{expected:?} not in {err:?}");
        }
        let err = parse_ppm(&ppm("P6 1 1 255\n", &[0; 4])).unwrap_err();
        assert!(err.to_string().contains("4 data bytes"), "{err}");
    }

    #[test]
    fn a_missing_or_broken_file_is_named_in_the_error() {
        let err = read_ppm(Path::new("no-such-dir/frame_0000.ppm")).unwrap_err();
        assert!(err.to_string().contains("frame_0000.ppm"), "{err}");
        let path = std::env::temp_dir().join(format!("netpbm-{}.ppm", std::process::id()));
        std::fs::write(&path, "P6 2 2 255\n").unwrap();
        let err = read_ppm(&path).unwrap_err().to_string();
        std::fs::remove_file(&path).unwrap();
        assert!(
            err.contains(&format!("{} is not a usable", path.display())),
            "{err}"
        );
        assert!(err.contains("0 data bytes for 2x2 pixels"), "{err}");
    }
}
