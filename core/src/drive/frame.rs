//! Camera frame images: decoding with truncation and size checks, and header-only sizes.

use std::io::Cursor;
use std::path::Path;

use image::{ImageReader, RgbImage};

use super::DriveError;

const JPEG_SOI: [u8; 2] = [0xFF, 0xD8];
const JPEG_EOI: [u8; 2] = [0xFF, 0xD9];
const JPEG_SOS: u8 = 0xDA;

/// Decodes an image file to RGB and checks it is `expected` (width, height) pixels.
pub(super) fn decode_rgb(bytes: &[u8], path: &Path, expected: (u32, u32)) -> Result<RgbImage, DriveError> {
    let corrupt = |message: String| DriveError::Image { path: path.to_path_buf(), message };
    // The JPEG decoder fills a truncated image with grey instead of failing, so a missing
    // end-of-image marker is caught here.
    if bytes.starts_with(&JPEG_SOI) && !jpeg_is_complete(bytes) {
        return Err(corrupt("truncated or corrupt JPEG (no end-of-image marker after the image data)".into()));
    }
    let image = image::load_from_memory(bytes).map_err(|e| corrupt(format!("cannot decode image: {e}")))?;
    check_size(path, (image.width(), image.height()), expected)?;
    Ok(image.into_rgb8())
}

/// Reads only an image's header for its (width, height).
pub(super) fn dimensions(bytes: &[u8], path: &Path) -> Result<(u32, u32), DriveError> {
    let corrupt = |message: String| DriveError::Image { path: path.to_path_buf(), message };
    ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| corrupt(format!("cannot read image header: {e}")))?
        .into_dimensions()
        .map_err(|e| corrupt(format!("cannot read image header: {e}")))
}

/// Errors unless `found` equals the calibrated `expected` (width, height).
pub(super) fn check_size(path: &Path, found: (u32, u32), expected: (u32, u32)) -> Result<(), DriveError> {
    if found == expected {
        Ok(())
    } else {
        Err(DriveError::ImageSize {
            path: path.to_path_buf(),
            width: found.0,
            height: found.1,
            expected_width: expected.0,
            expected_height: expected.1,
        })
    }
}

/// Whether a JPEG's marker segments lead to a scan that is followed by an end-of-image marker.
/// Segments before the first scan are skipped by their lengths, so the end marker of an EXIF
/// thumbnail inside APP1 does not count.
fn jpeg_is_complete(bytes: &[u8]) -> bool {
    let mut i = JPEG_SOI.len();
    loop {
        match bytes.get(i..i + 2) {
            Some(&[0xFF, 0xFF]) => i += 1,
            Some(&[0xFF, JPEG_SOS]) => break,
            Some(&[0xFF, marker]) if (0xD0..=0xD8).contains(&marker) || marker == 0x01 => i += 2,
            Some(&[0xFF, _]) => match bytes.get(i + 2..i + 4) {
                Some(&[hi, lo]) => i += 2 + usize::from(u16::from_be_bytes([hi, lo])),
                _ => return false,
            },
            _ => return false,
        }
    }
    bytes[i..].windows(2).any(|w| w == JPEG_EOI)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::codecs::jpeg::JpegEncoder;

    fn jpeg() -> Vec<u8> {
        let mut bytes = Vec::new();
        let image = RgbImage::from_fn(32, 16, |x, y| image::Rgb([x as u8 * 8, y as u8 * 16, 90]));
        JpegEncoder::new_with_quality(&mut bytes, 90).encode_image(&image).unwrap();
        bytes
    }

    #[test]
    fn a_complete_jpeg_decodes_and_any_truncation_is_caught() {
        let bytes = jpeg();
        let path = Path::new("f.jpg");
        assert!(decode_rgb(&bytes, path, (32, 16)).is_ok());
        assert_eq!(dimensions(&bytes, path).unwrap(), (32, 16));
        for cut in [bytes.len() - 1, bytes.len() / 2, 200, 3] {
            let err = decode_rgb(&bytes[..cut], path, (32, 16)).unwrap_err();
            assert!(err.to_string().starts_with("f.jpg: "), "{err}");
        }
    }

    #[test]
    fn a_truncated_png_is_caught() {
        let mut bytes = Cursor::new(Vec::new());
        image::DynamicImage::ImageRgb8(RgbImage::from_fn(32, 16, |x, y| {
            image::Rgb([x as u8 * 8, y as u8 * 16, (x * y) as u8])
        }))
        .write_to(&mut bytes, image::ImageFormat::Png)
        .unwrap();
        let bytes = bytes.into_inner();
        let path = Path::new("f.png");
        assert!(decode_rgb(&bytes, path, (32, 16)).is_ok());
        for cut in [bytes.len() - 13, bytes.len() / 2] {
            assert!(decode_rgb(&bytes[..cut], path, (32, 16)).is_err(), "cut at {cut}");
        }
    }
}
