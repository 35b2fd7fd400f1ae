//! The rover's picture for the approval dialog, in a form a browser shows. A picture
//! already in a web format (PNG, JPEG, GIF, BMP, WebP) goes out as it came; a binary
//! PPM or PGM (what the rover's cameras write) becomes a 24-bit BMP; anything else is
//! served as bytes of unknown type, which the page reports instead of showing.

use std::borrow::Cow;

/// Largest picture converted, pixels (a 2048 x 2048 frame).
pub const MAX_PIXELS: usize = 2048 * 2048;

/// The content type and bytes to serve for a picture of `bytes`.
pub fn for_browser(bytes: &[u8]) -> (&'static str, Cow<'_, [u8]>) {
    let web = [
        (&b"\x89PNG\r\n\x1a\n"[..], "image/png"),
        (&b"\xff\xd8\xff"[..], "image/jpeg"),
        (&b"GIF87a"[..], "image/gif"),
        (&b"GIF89a"[..], "image/gif"),
        (&b"BM"[..], "image/bmp"),
    ];
    for (magic, mime) in web {
        if bytes.starts_with(magic) {
            return (mime, Cow::Borrowed(bytes));
        }
    }
    if bytes.len() >= 12 && &bytes[..4] == b"RIFF" && &bytes[8..12] == b"WEBP" {
        return ("image/webp", Cow::Borrowed(bytes));
    }
    match parse_pnm(bytes) {
        Some(p) => ("image/bmp", Cow::Owned(to_bmp(&p))),
        None => ("application/octet-stream", Cow::Borrowed(bytes)),
    }
}

/// A decoded binary PNM.
#[derive(Debug, Clone, PartialEq)]
pub struct Pnm<'a> {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// 3 for PPM (P6), 1 for PGM (P5).
    pub channels: usize,
    /// Largest sample value, 1..=255.
    pub max: u8,
    /// Samples, row by row from the top.
    pub data: &'a [u8],
}

/// Reads a binary PPM (P6) or PGM (P5) with 8-bit samples; `None` for anything else,
/// a picture over [`MAX_PIXELS`], or too few samples.
pub fn parse_pnm(b: &[u8]) -> Option<Pnm<'_>> {
    let channels = match b.get(..2)? {
        b"P6" => 3,
        b"P5" => 1,
        _ => return None,
    };
    let mut at = 2;
    let mut fields = [0usize; 3];
    for f in &mut fields {
        // Whitespace and comments between fields (netpbm: `#` to the end of a line).
        loop {
            match b.get(at)? {
                c if c.is_ascii_whitespace() => at += 1,
                b'#' => {
                    while *b.get(at)? != b'\n' {
                        at += 1;
                    }
                }
                _ => break,
            }
        }
        let start = at;
        while b.get(at).is_some_and(u8::is_ascii_digit) {
            at += 1;
        }
        if at == start || at - start > 7 {
            return None;
        }
        *f = std::str::from_utf8(&b[start..at]).ok()?.parse().ok()?;
    }
    // Exactly one whitespace byte before the samples.
    if !b.get(at)?.is_ascii_whitespace() {
        return None;
    }
    at += 1;
    let [width, height, max] = fields;
    let pixels = width.checked_mul(height)?;
    if width == 0 || height == 0 || pixels > MAX_PIXELS || !(1..=255).contains(&max) {
        return None;
    }
    let data = b.get(at..at + pixels * channels)?;
    Some(Pnm {
        width,
        height,
        channels,
        max: max as u8,
        data,
    })
}

/// A 24-bit uncompressed BMP of `p` (rows bottom-up, each padded to 4 bytes).
pub fn to_bmp(p: &Pnm<'_>) -> Vec<u8> {
    let row = (p.width * 3).div_ceil(4) * 4;
    let image = row * p.height;
    let mut out = Vec::with_capacity(54 + image);
    let u32le = |v: usize| (v as u32).to_le_bytes();
    out.extend_from_slice(b"BM");
    out.extend_from_slice(&u32le(54 + image));
    out.extend_from_slice(&[0; 4]);
    out.extend_from_slice(&u32le(54));
    out.extend_from_slice(&u32le(40));
    out.extend_from_slice(&u32le(p.width));
    out.extend_from_slice(&u32le(p.height));
    out.extend_from_slice(&1u16.to_le_bytes());
    out.extend_from_slice(&24u16.to_le_bytes());
    out.extend_from_slice(&[0; 4]);
    out.extend_from_slice(&u32le(image));
    out.extend_from_slice(&u32le(2835));
    out.extend_from_slice(&u32le(2835));
    out.extend_from_slice(&[0; 8]);
    let scale = |v: u8| (u16::from(v.min(p.max)) * 255 / u16::from(p.max)) as u8;
    for y in (0..p.height).rev() {
        let start = out.len();
        for x in 0..p.width {
            let i = (y * p.width + x) * p.channels;
            let (r, g, b) = if p.channels == 3 {
                (p.data[i], p.data[i + 1], p.data[i + 2])
            } else {
                (p.data[i], p.data[i], p.data[i])
            };
            out.extend_from_slice(&[scale(b), scale(g), scale(r)]);
        }
        out.resize(start + row, 0);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ppm_becomes_a_bmp_with_its_pixels_bottom_up_in_bgr() {
        // 2 x 2: red, green on top; blue, white below.
        let mut ppm = b"P6\n# a comment\n2 2\n255\n".to_vec();
        ppm.extend_from_slice(&[255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255]);
        let (mime, bmp) = for_browser(&ppm);
        assert_eq!(mime, "image/bmp");
        assert_eq!(&bmp[..2], b"BM");
        assert_eq!(bmp.len(), 54 + 2 * 8, "rows of 6 bytes padded to 8");
        assert_eq!(u32::from_le_bytes(bmp[2..6].try_into().unwrap()), 70);
        // First stored row is the bottom one: blue then white, as BGR.
        assert_eq!(&bmp[54..60], &[255, 0, 0, 255, 255, 255]);
        assert_eq!(&bmp[62..68], &[0, 0, 255, 0, 255, 0]);
    }

    #[test]
    fn a_pgm_with_a_small_maximum_is_scaled_to_full_range() {
        let pgm = b"P5 1 1 15 \x0f";
        let p = parse_pnm(pgm).expect("a pgm");
        assert_eq!((p.width, p.height, p.channels, p.max), (1, 1, 1, 15));
        let bmp = to_bmp(&p);
        assert_eq!(&bmp[54..57], &[255, 255, 255]);
    }

    #[test]
    fn web_formats_pass_and_anything_else_is_served_as_unknown_bytes() {
        assert_eq!(for_browser(b"\x89PNG\r\n\x1a\nrest").0, "image/png");
        assert_eq!(for_browser(b"\xff\xd8\xff\xe0").0, "image/jpeg");
        for bad in [
            &b""[..],
            b"P6",
            b"P6 2 2 255 \x00",
            b"P6 99999999 1 255 ",
            b"P6 4096 4096 255 ",
            b"P6 0 1 255 ",
            b"P6 1 1 256 \x00\x00\x00",
            b"P3 1 1 255 0 0 0",
            b"P6 # unterminated comment",
            &[0u8; 700],
        ] {
            let (mime, bytes) = for_browser(bad);
            assert_eq!(mime, "application/octet-stream", "{bad:?}");
            assert_eq!(&*bytes, bad);
        }
    }
}
