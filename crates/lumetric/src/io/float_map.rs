//! Float maps (height, phase, correspondence) as 32-bit float grey TIFF and PFM.
//!
//! The `image` crate cannot write or read float grey TIFF, so the `tiff` crate
//! is used directly. PFM is read both grey (`Pf`) and colour (`PF`); its rows
//! are stored bottom to top and the sign of the scale gives the byte order
//! (negative: little-endian). Row 0 of every [`Image`] here is the top row.

use std::fs::File;
use std::io::{self, BufReader, Write};
use std::path::Path;

use tiff::decoder::{Decoder, DecodingResult};
use tiff::encoder::{colortype, TiffEncoder};
use tiff::{ColorType, TiffError};

use super::{write_atomic, IoError};
use crate::image::Image;

/// Writes a 32-bit float grey TIFF (uncompressed, one strip per few rows), atomically.
pub fn write_tiff_f32(path: &Path, map: &Image<f32>) -> Result<(), IoError> {
    let (w, h) = match (u32::try_from(map.width()), u32::try_from(map.height())) {
        (Ok(w), Ok(h)) if w > 0 && h > 0 => (w, h),
        _ => {
            return Err(IoError::bad_data(
                path,
                format!("a {}x{} map cannot be stored as TIFF", map.width(), map.height()),
            ))
        }
    };
    write_atomic(path, |out| {
        let mut enc = TiffEncoder::new(out).map_err(io::Error::other)?;
        enc.write_image::<colortype::Gray32Float>(w, h, map.as_slice()).map_err(io::Error::other)
    })
}

fn tiff_err(path: &Path, e: TiffError) -> IoError {
    match e {
        TiffError::UnsupportedError(u) => IoError::Unsupported {
            path: path.to_path_buf(),
            got: format!("TIFF with {u}"),
            want: "a one-channel grey TIFF".into(),
        },
        TiffError::IoError(e) if e.kind() != io::ErrorKind::UnexpectedEof => IoError::read(path, e),
        other => IoError::corrupt(path, "TIFF", other.to_string()),
    }
}

/// A TIFF colour type in words, for messages.
fn describe_colour(ct: ColorType) -> String {
    match ct {
        ColorType::Gray(b) => format!("{b}-bit grey"),
        ColorType::GrayA(b) => format!("{b}-bit grey+alpha"),
        ColorType::RGB(b) => format!("{b}-bit RGB"),
        ColorType::RGBA(b) => format!("{b}-bit RGBA"),
        ColorType::CMYK(b) => format!("{b}-bit CMYK"),
        ColorType::YCbCr(b) => format!("{b}-bit YCbCr"),
        ColorType::Palette(b) => format!("{b}-bit palette"),
        _ => "multi-channel".into(),
    }
}

/// Reads a one-channel TIFF into an `f32` map: 32/64-bit float samples as they are,
/// 8/16-bit integer samples converted to their grey level.
pub fn read_tiff_f32(path: &Path) -> Result<Image<f32>, IoError> {
    let mut file = File::open(path).map_err(|e| IoError::read(path, e))?;
    let mut magic = [0u8; 4];
    let is_tiff = io::Read::read_exact(&mut file, &mut magic).is_ok() && (magic == *b"II*\0" || magic == *b"MM\0*");
    if !is_tiff {
        return Err(IoError::Unsupported {
            path: path.to_path_buf(),
            got: "not a TIFF file".into(),
            want: "a 32-bit float grey TIFF".into(),
        });
    }
    io::Seek::rewind(&mut file).map_err(|e| IoError::read(path, e))?;
    let mut dec = Decoder::new(BufReader::new(file)).map_err(|e| tiff_err(path, e))?;
    let (w, h) = dec.dimensions().map_err(|e| tiff_err(path, e))?;
    // The header's size is checked before any sample is read; the decoder's own
    // buffer limit then follows the policy (8 bytes a sample at most: f64).
    crate::limits::check_pixels(&path.display().to_string(), u64::from(w), u64::from(h))?;
    let mut tl = tiff::decoder::Limits::default();
    tl.decoding_buffer_size = usize::try_from(u64::from(w) * u64::from(h) * 8).unwrap_or(usize::MAX);
    tl.intermediate_buffer_size = tl.decoding_buffer_size;
    let mut dec = dec.with_limits(tl);
    let ct = dec.colortype().map_err(|e| tiff_err(path, e))?;
    if !matches!(ct, ColorType::Gray(_)) {
        return Err(IoError::Unsupported {
            path: path.to_path_buf(),
            got: format!("{} TIFF", describe_colour(ct)),
            want: "a one-channel grey TIFF".into(),
        });
    }
    let data: Vec<f32> = match dec.read_image().map_err(|e| tiff_err(path, e))? {
        DecodingResult::F32(v) => v,
        DecodingResult::F64(v) => v.into_iter().map(|x| x as f32).collect(),
        DecodingResult::U8(v) => v.into_iter().map(f32::from).collect(),
        DecodingResult::U16(v) => v.into_iter().map(f32::from).collect(),
        _ => {
            return Err(IoError::Unsupported {
                path: path.to_path_buf(),
                got: format!("{} TIFF", describe_colour(ct)),
                want: "32/64-bit float or 8/16-bit grey samples".into(),
            })
        }
    };
    Image::from_vec(w as usize, h as usize, data).map_err(|e| IoError::corrupt(path, "TIFF", e.to_string()))
}

/// Writes a grey PFM (`Pf`, little-endian, rows bottom to top as the format wants), atomically.
pub fn write_pfm(path: &Path, map: &Image<f32>) -> Result<(), IoError> {
    write_atomic(path, |w| {
        write!(w, "Pf\n{} {}\n-1\n", map.width(), map.height())?;
        for y in (0..map.height()).rev() {
            for v in map.row(y) {
                w.write_all(&v.to_le_bytes())?;
            }
        }
        Ok(())
    })
}

/// Reads a grey PFM (`Pf`); a colour PFM (`PF`) is an error pointing to [`read_pfm_channels`].
pub fn read_pfm(path: &Path) -> Result<Image<f32>, IoError> {
    let mut planes = read_pfm_channels(path)?;
    if planes.len() != 1 {
        return Err(IoError::Unsupported {
            path: path.to_path_buf(),
            got: "colour PFM (PF)".into(),
            want: "grey PFM (Pf); read_pfm_channels reads colour".into(),
        });
    }
    Ok(planes.remove(0))
}

/// Reads a grey (`Pf`, one plane) or colour (`PF`, three planes R, G, B) PFM.
pub fn read_pfm_channels(path: &Path) -> Result<Vec<Image<f32>>, IoError> {
    let file = File::open(path).map_err(|e| IoError::read(path, e))?;
    // A PFM holds at most the pixel limit's three-channel floats plus a short header: read no more.
    let max = crate::limits::get().max(crate::limits::Limit::FramePixels).saturating_mul(12).saturating_add(4096);
    let mut bytes = Vec::new();
    io::Read::read_to_end(&mut io::Read::take(file, max), &mut bytes).map_err(|e| IoError::read(path, e))?;
    pfm_from_bytes(path, &bytes)
}

/// Splits the PFM header into its four tokens and returns them with the data offset.
fn pfm_header(bytes: &[u8]) -> Option<([&str; 4], usize)> {
    let mut tokens = [""; 4];
    let mut i = 0;
    for t in &mut tokens {
        while bytes.get(i)?.is_ascii_whitespace() {
            i += 1;
        }
        let start = i;
        while !bytes.get(i)?.is_ascii_whitespace() {
            i += 1;
        }
        *t = std::str::from_utf8(&bytes[start..i]).ok()?;
    }
    // Exactly one whitespace byte separates the scale from the data.
    Some((tokens, i + 1))
}

/// Parses PFM `bytes` (grey or colour) into planes; `path` only names the file in errors.
///
/// The header's width and height are checked against the pixel limit before
/// anything is allocated.
pub fn pfm_from_bytes(path: &Path, bytes: &[u8]) -> Result<Vec<Image<f32>>, IoError> {
    let bad = |reason: String| IoError::corrupt(path, "PFM", reason);
    if !(bytes.starts_with(b"Pf") || bytes.starts_with(b"PF")) {
        return Err(IoError::Unsupported {
            path: path.to_path_buf(),
            got: "not a PFM file".into(),
            want: "a PFM starting with 'Pf' or 'PF'".into(),
        });
    }
    let ([magic, w, h, scale], offset) =
        pfm_header(bytes).ok_or_else(|| bad("header ends early, expected 'Pf', width, height, scale".into()))?;
    let channels = match magic {
        "Pf" => 1,
        "PF" => 3,
        m => return Err(bad(format!("magic '{m}', expected 'Pf' or 'PF'"))),
    };
    let w: u32 = w.parse().map_err(|_| bad(format!("width '{w}', expected a whole number")))?;
    let h: u32 = h.parse().map_err(|_| bad(format!("height '{h}', expected a whole number")))?;
    let scale: f32 = scale.parse().map_err(|_| bad(format!("scale '{scale}', expected a number")))?;
    if scale == 0.0 || !scale.is_finite() {
        return Err(bad(format!("scale {scale}, expected a non-zero number (its sign gives the byte order)")));
    }
    let little = scale < 0.0;
    if w == 0 || h == 0 {
        return Err(bad(format!("{w}x{h}, expected a width and height of at least 1")));
    }
    crate::limits::check_pixels(&path.display().to_string(), u64::from(w), u64::from(h))?;
    // Within the pixel limit (< 2^40), so these products fit in usize on 64-bit targets.
    let (w, h) = (w as usize, h as usize);
    let n = w * h * channels;
    let data = bytes.get(offset..).unwrap_or(&[]);
    if data.len() / 4 < n {
        return Err(bad(format!("{} data bytes, {w}x{h}x{channels} needs {}", data.len(), n as u64 * 4)));
    }
    let mut planes: Vec<Image<f32>> = (0..channels).map(|_| Image::new(w, h, 0.0)).collect();
    for (i, b) in data[..n * 4].chunks_exact(4).enumerate() {
        let b = [b[0], b[1], b[2], b[3]];
        let v = if little { f32::from_le_bytes(b) } else { f32::from_be_bytes(b) };
        let (pixel, c) = (i / channels, i % channels);
        let (x, file_row) = (pixel % w, pixel / w);
        planes[c][(x, h - 1 - file_row)] = v;
    }
    Ok(planes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map() -> Image<f32> {
        Image::from_fn(7, 4, |x, y| if (x, y) == (3, 2) { f32::NAN } else { x as f32 * 0.5 - y as f32 * 10.25 })
    }

    fn same(a: &Image<f32>, b: &Image<f32>) -> bool {
        a.size() == b.size() && a.as_slice().iter().zip(b.as_slice()).all(|(x, y)| x.to_bits() == y.to_bits())
    }

    #[test]
    fn tiff_f32_round_trips_bit_exact_with_nan() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("h.tiff");
        write_tiff_f32(&p, &map()).unwrap();
        assert!(same(&read_tiff_f32(&p).unwrap(), &map()));
    }

    #[test]
    fn tiff_f32_reads_8_bit_grey_and_rejects_colour_and_non_tiff() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("g.tif");
        image::GrayImage::from_fn(3, 2, |x, _| image::Luma([x as u8 * 100])).save(&p).unwrap();
        assert_eq!(read_tiff_f32(&p).unwrap().row(1), &[0.0, 100.0, 200.0]);
        let c = dir.path().join("c.tif");
        image::RgbImage::new(2, 2).save(&c).unwrap();
        let e = read_tiff_f32(&c).unwrap_err();
        assert!(e.to_string().contains("c.tif: 8-bit RGB TIFF, expected a one-channel grey TIFF"), "{e}");
        let t = dir.path().join("t.tif");
        std::fs::write(&t, "hello").unwrap();
        assert!(read_tiff_f32(&t).unwrap_err().to_string().contains("t.tif: not a TIFF file"));
        let bytes = {
            write_tiff_f32(&p, &Image::new(64, 64, 1.0)).unwrap();
            std::fs::read(&p).unwrap()
        };
        std::fs::write(&t, &bytes[..bytes.len() / 2]).unwrap();
        assert!(read_tiff_f32(&t).is_err());
    }

    #[test]
    fn pfm_round_trips_and_row_zero_is_top() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.pfm");
        write_pfm(&p, &map()).unwrap();
        assert!(same(&read_pfm(&p).unwrap(), &map()));
        // The first stored row is the bottom image row.
        let bytes = std::fs::read(&p).unwrap();
        let first = f32::from_le_bytes(bytes[b"Pf\n7 4\n-1\n".len()..][..4].try_into().unwrap());
        assert_eq!(first, map()[(0, 3)]);
    }

    #[test]
    fn pfm_big_endian_colour_parses() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.pfm");
        let mut bytes = b"PF\n2 2\n1.0\n".to_vec();
        // bottom row then top row, RGB interleaved, big-endian
        for v in 0..12 {
            bytes.extend_from_slice(&(v as f32).to_be_bytes());
        }
        std::fs::write(&p, &bytes).unwrap();
        let planes = read_pfm_channels(&p).unwrap();
        assert_eq!(planes.len(), 3);
        assert_eq!(planes[0].row(1), &[0.0, 3.0]); // bottom row: first stored
        assert_eq!(planes[2].row(0), &[8.0, 11.0]);
        assert!(read_pfm(&p).unwrap_err().to_string().contains("colour PFM (PF), expected grey PFM"));
    }

    #[test]
    fn pfm_bad_headers_and_truncation_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("b.pfm");
        for (content, want) in [
            (&b"Pf\n2 x\n-1\n"[..], "height 'x', expected a whole number"),
            (b"Pf\n2 2\n0\n", "scale 0, expected a non-zero number"),
            (b"Pf\n2 2\n-1\n\0\0\0\0", "4 data bytes, 2x2x1 needs 16"),
            (b"Pf\n2", "header ends early"),
            (b"P6\n", "not a PFM file"),
            // width·height·4 wraps 64 bits: over the limit, never an allocation.
            (b"Pf\n4294967295 4294967295\n-1\n\0\0\0\0", "over the limit"),
            (b"PF\n100000 100000\n-1\n\0\0\0\0", "over the limit"),
            (b"Pf\n0 5\n-1\n", "0x5, expected a width and height of at least 1"),
            (b"Pf\n99999999999 1\n-1\n", "width '99999999999', expected a whole number"),
        ] {
            std::fs::write(&p, content).unwrap();
            let e = read_pfm(&p).unwrap_err().to_string();
            assert!(e.starts_with(&p.display().to_string()) && e.contains(want), "{e} lacks {want}");
        }
    }

    #[test]
    fn real_data_hci_pfm_parses() {
        let p = Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../../shared/data/hci/backgammon-cross/gt_disp_lowres.pfm"
        ));
        if !p.exists() {
            eprintln!("skipping: {} is absent", p.display());
            return;
        }
        let m = read_pfm(p).unwrap();
        assert_eq!(m.size(), (512, 512));
        assert!(m.as_slice().iter().all(|v| v.is_finite()));
        let (lo, hi) = m.as_slice().iter().fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(lo < hi && hi - lo < 10.0, "disparity range {lo}..{hi} is not a light-field disparity");
        // Row 0 is the top: the far board at the top right (as in input_Cam040.png) has the lower disparity.
        let (top_right, bottom_right) = (m[(505, 60)], m[(505, 400)]);
        assert!(top_right < bottom_right - 0.3, "image upside down? {top_right} vs {bottom_right}");
    }
}
