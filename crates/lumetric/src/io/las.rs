//! LAS 1.4 point clouds (and LAZ, the compressed form), with the `las` crate.
//!
//! Coordinates are in metres (the cloud's length unit converted with
//! `metres_per_unit`), in the camera frame (x right, y down, z forward); the header has
//! no coordinate reference system, and says so in its system identifier
//! (`lumetric camera frame, metres`) and in a `lumetric` VLR whose text spells it out.
//! The scale is the finest power of ten from 1 µm up at which every coordinate fits the
//! format's 32-bit integers; the offset is the middle of the cloud. Point format 2:
//! intensity (0..=1 as 0..=65535) and colour (8-bit × 257; grey from the intensity when
//! the cloud has no colour). The other per-point fields the cloud has are extra bytes,
//! described by the standard Extra Bytes VLR so that laspy, PDAL and CloudCompare name
//! them: `nx ny nz` (float), `sigma_m` (float, σ along the camera ray in metres, NaN:
//! none), `quality` (float), `cam_x cam_y` (uint32, the camera pixel), `filled` (uint8).

use std::io::Cursor;
use std::path::Path;

use las::point::Format;
use las::{Builder, Color, Point, Reader, Transform, Vector, Version, Vlr, Writer};

use super::ply::Fields;
use super::{write_atomic, IoError};
use crate::cloud::PointCloud;

/// The system identifier written in the header (32 characters at most).
pub const SYSTEM_IDENTIFIER: &str = "lumetric camera frame, metres";

/// An extra-bytes field: name, LAS data type (1 = uint8, 5 = uint32, 9 = float), size, description.
struct Extra {
    name: &'static str,
    data_type: u8,
    size: usize,
    description: &'static str,
}

const NORMALS: [Extra; 3] = [
    Extra { name: "nx", data_type: 9, size: 4, description: "unit normal x, towards camera" },
    Extra { name: "ny", data_type: 9, size: 4, description: "unit normal y, towards camera" },
    Extra { name: "nz", data_type: 9, size: 4, description: "unit normal z, towards camera" },
];
const SIGMA: Extra = Extra { name: "sigma_m", data_type: 9, size: 4, description: "sigma along camera ray, metres" };
const QUALITY: Extra = Extra { name: "quality", data_type: 9, size: 4, description: "decoding quality 0..1" };
const CAM: [Extra; 2] = [
    Extra { name: "cam_x", data_type: 5, size: 4, description: "camera pixel column" },
    Extra { name: "cam_y", data_type: 5, size: 4, description: "camera pixel row" },
];
const FILLED: Extra = Extra { name: "filled", data_type: 1, size: 1, description: "1: hole filling, 0: measured" };

/// The 192-byte Extra Bytes descriptor of LAS 1.4 (R15, table 24).
fn descriptor(e: &Extra) -> [u8; 192] {
    let mut d = [0u8; 192];
    d[2] = e.data_type;
    d[4..4 + e.name.len()].copy_from_slice(e.name.as_bytes());
    d[160..160 + e.description.len()].copy_from_slice(e.description.as_bytes());
    d
}

/// The size in bytes of an extra-bytes data type (1..=10), if known.
fn type_size(t: u8) -> Option<usize> {
    match t {
        1 | 2 => Some(1),
        3 | 4 => Some(2),
        5 | 6 | 9 => Some(4),
        7 | 8 | 10 => Some(8),
        _ => None,
    }
}

fn las_err(path: &Path, e: las::Error) -> IoError {
    IoError::bad_data(path, format!("LAS: {e}"))
}

/// The scale: the finest of 1e-6, 1e-5, … 1e3 metres at which `half_span` fits an i32.
fn scale_for(half_span: f64) -> Option<f64> {
    (0..10).map(|k| 10f64.powi(k - 6)).find(|s| half_span / s < 2.0e9)
}

/// Writes a point cloud as LAS 1.4 (or LAZ when `compressed`), atomically, in metres
/// (`metres_per_unit`: the size of the cloud's length unit in metres, 0.001 for mm).
pub fn write_cloud_las(path: &Path, cloud: &PointCloud, metres_per_unit: f64, compressed: bool) -> Result<(), IoError> {
    if !(metres_per_unit.is_finite() && metres_per_unit > 0.0) {
        return Err(IoError::bad_data(
            path,
            format!("metres per length unit must be a positive number, got {metres_per_unit}"),
        ));
    }
    let f = Fields::of_cloud(cloud);
    f.check(path)?;
    let s = metres_per_unit;
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in f.points {
        for k in 0..3 {
            lo[k] = lo[k].min(f64::from(p[k]) * s);
            hi[k] = hi[k].max(f64::from(p[k]) * s);
        }
    }
    let mut transforms = [Transform { scale: 1e-6, offset: 0.0 }; 3];
    if !f.points.is_empty() {
        for k in 0..3 {
            let half = (hi[k] - lo[k]) / 2.0;
            let Some(scale) = scale_for(half) else {
                return Err(IoError::bad_data(
                    path,
                    format!("the cloud spans {} m along one axis, more than LAS holds at 1 km resolution", 2.0 * half),
                ));
            };
            let mid = (lo[k] + hi[k]) / 2.0;
            transforms[k] = Transform { scale, offset: (mid / scale).round() * scale };
        }
    }
    let mut extras: Vec<&Extra> = Vec::new();
    if !f.normals.is_empty() {
        extras.extend(NORMALS.iter());
    }
    if !f.sigma_mm.is_empty() {
        extras.push(&SIGMA);
    }
    if !f.quality.is_empty() {
        extras.push(&QUALITY);
    }
    if !f.pixel.is_empty() {
        extras.extend(CAM.iter());
    }
    if !f.filled.is_empty() {
        extras.push(&FILLED);
    }
    let extra_len: usize = extras.iter().map(|e| e.size).sum();
    let mut builder = Builder::from(Version::new(1, 4));
    let mut format = Format::new(2).map_err(|e| las_err(path, e))?;
    // At most 3 + 1 + 1 + 2 + 1 fields of at most 4 bytes: fits u16.
    format.extra_bytes = u16::try_from(extra_len).unwrap_or(u16::MAX);
    format.is_compressed = compressed;
    builder.point_format = format;
    builder.transforms = Vector { x: transforms[0], y: transforms[1], z: transforms[2] };
    builder.system_identifier = SYSTEM_IDENTIFIER.into();
    builder.generating_software = format!("lumetric {}", env!("CARGO_PKG_VERSION"));
    builder.vlrs.push(Vlr {
        user_id: "lumetric".into(),
        record_id: 1,
        description: "units: metres; camera frame".into(),
        data: b"Coordinates in metres in the camera frame of the scanner (x right, y down, z forward, \
            origin at the camera's centre); no geographic coordinate reference system."
            .to_vec(),
    });
    if !extras.is_empty() {
        builder.vlrs.push(Vlr {
            user_id: "LASF_Spec".into(),
            record_id: 4,
            description: "Extra Bytes Record".into(),
            data: extras.iter().flat_map(|e| descriptor(e)).collect(),
        });
    }
    let header = builder.into_header().map_err(|e| las_err(path, e))?;
    let mut w = Writer::new(Cursor::new(Vec::new()), header).map_err(|e| las_err(path, e))?;
    for (k, p) in f.points.iter().enumerate() {
        let i = f.intensity.get(k).copied().unwrap_or(0.0);
        let i = if i.is_finite() { i.clamp(0.0, 1.0) } else { 0.0 };
        let g = (i * 255.0).round() as u8;
        let [r, gr, b] = f.colour.get(k).copied().unwrap_or([g, g, g]).map(|c| u16::from(c) * 257);
        let mut extra = Vec::with_capacity(extra_len);
        if let Some(n) = f.normals.get(k) {
            n.iter().for_each(|c| extra.extend_from_slice(&c.to_le_bytes()));
        }
        if let Some(&sg) = f.sigma_mm.get(k) {
            extra.extend_from_slice(&((f64::from(sg) * s) as f32).to_le_bytes());
        }
        if let Some(q) = f.quality.get(k) {
            extra.extend_from_slice(&q.to_le_bytes());
        }
        if let Some(px) = f.pixel.get(k) {
            extra.extend_from_slice(&px[0].to_le_bytes());
            extra.extend_from_slice(&px[1].to_le_bytes());
        }
        if let Some(&b) = f.filled.get(k) {
            extra.push(u8::from(b));
        }
        let point = Point {
            x: f64::from(p[0]) * s,
            y: f64::from(p[1]) * s,
            z: f64::from(p[2]) * s,
            intensity: (f64::from(i) * 65535.0).round() as u16,
            color: Some(Color::new(r, gr, b)),
            extra_bytes: extra,
            ..Point::default()
        };
        w.write_point(point).map_err(|e| las_err(path, e))?;
    }
    let bytes = w.into_inner().map_err(|e| las_err(path, e))?.into_inner();
    write_atomic(path, |out| std::io::Write::write_all(out, &bytes))
}

/// Reads a LAS or LAZ file into a cloud in the unit of which `metres_per_unit` metres make
/// one (0.001: mm): coordinates, intensity (÷ 65535), colour (÷ 257) and the extra-bytes
/// fields [`write_cloud_las`] writes, found by name in the Extra Bytes VLR. The file
/// size, and the points × record size of the header, are checked against the
/// capture-bytes limit before anything is read.
pub fn read_cloud_las(path: &Path, metres_per_unit: f64) -> Result<PointCloud, IoError> {
    if !(metres_per_unit.is_finite() && metres_per_unit > 0.0) {
        return Err(IoError::bad_data(
            path,
            format!("metres per length unit must be a positive number, got {metres_per_unit}"),
        ));
    }
    let name = path.display().to_string();
    let size = std::fs::metadata(path).map_err(|e| IoError::read(path, e))?.len();
    crate::limits::check(&name, size, crate::limits::Limit::CaptureBytes)?;
    let bad = |e: las::Error| IoError::corrupt(path, "LAS", e.to_string());
    let mut r = Reader::from_path(path).map_err(bad)?;
    let header = r.header().clone();
    let n = header.number_of_points();
    let rec = u64::from(header.point_format().len());
    crate::limits::check_product(
        &format!("{name}: points × record bytes"),
        &[n, rec],
        crate::limits::Limit::CaptureBytes,
    )?;
    // Where each named extra field sits in a point's extra bytes.
    let mut fields: Vec<(String, usize, u8)> = Vec::new();
    if let Some(v) = header.vlrs().iter().find(|v| v.user_id == "LASF_Spec" && v.record_id == 4) {
        let mut at = 0usize;
        for d in v.data.chunks_exact(192) {
            let t = d[2];
            let nm: String = d[4..36].iter().take_while(|&&b| b != 0).map(|&b| char::from(b)).collect();
            let Some(sz) = type_size(t) else { break };
            fields.push((nm, at, t));
            at += sz;
        }
    }
    let find = |nm: &str| fields.iter().find(|f| f.0 == nm).map(|f| (f.1, f.2));
    let nxyz = [find("nx"), find("ny"), find("nz")];
    let (sigma, quality, filled) = (find("sigma_m"), find("quality"), find("filled"));
    let cam = [find("cam_x"), find("cam_y")];
    let value = |bytes: &[u8], (at, t): (usize, u8)| -> Option<f64> {
        let b = bytes.get(at..at + type_size(t)?)?;
        Some(match t {
            1 => f64::from(b[0]),
            5 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            9 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            _ => return None,
        })
    };
    let inv = 1.0 / metres_per_unit;
    let mut cloud = PointCloud::default();
    let data = r.read_all().map_err(bad)?;
    for p in data.points() {
        let p = p.map_err(bad)?;
        let q = [(p.x * inv) as f32, (p.y * inv) as f32, (p.z * inv) as f32];
        if !q.iter().all(|c| c.is_finite()) {
            return Err(IoError::corrupt(path, "LAS", format!("point {}: a coordinate is not finite", cloud.len())));
        }
        cloud.points.push(q);
        cloud.intensity.push(f32::from(p.intensity) / 65535.0);
        if let Some(c) = p.color {
            cloud.colour.push([c.red, c.green, c.blue].map(|v| u8::try_from(v / 257).unwrap_or(u8::MAX)));
        }
        let e = &p.extra_bytes;
        if let [Some(a), Some(b), Some(c)] = nxyz {
            cloud.normals.push([a, b, c].map(|f| value(e, f).unwrap_or(f64::NAN) as f32));
        }
        if let Some(f) = sigma {
            cloud.sigma_mm.push((value(e, f).unwrap_or(f64::NAN) * inv) as f32);
        }
        if let Some(f) = quality {
            cloud.quality.push(value(e, f).unwrap_or(f64::NAN) as f32);
        }
        if let [Some(a), Some(b)] = cam {
            cloud.pixel.push([a, b].map(|f| value(e, f).map_or(0, |v| v as u32)));
        }
        if let Some(f) = filled {
            cloud.filled.push(value(e, f).is_some_and(|v| v != 0.0));
        }
    }
    Ok(cloud)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cloud_round_trips_through_las_and_laz_within_the_scale() {
        let dir = tempfile::tempdir().unwrap();
        let mut c = crate::io::ply::tests::full_cloud();
        // Camera-sized coordinates: the full_cloud's 1e6 mm would make the scale coarser.
        c.points[2] = [-1e-3, 1000.0, 123.456];
        for (name, compressed) in [("c.las", false), ("c.laz", true)] {
            let p = dir.path().join(name);
            write_cloud_las(&p, &c, 0.001, compressed).unwrap();
            let back = read_cloud_las(&p, 0.001).unwrap();
            assert_eq!(back.len(), 3, "{name}");
            // 1 m span: scale 1 µm = 0.001 mm; a coordinate is within half of it.
            for (a, b) in back.points.iter().zip(&c.points) {
                for k in 0..3 {
                    assert!((a[k] - b[k]).abs() <= 0.0005 + 1e-4, "{name}: {a:?} vs {b:?}");
                }
            }
            assert_eq!(back.colour, c.colour, "{name}");
            assert_eq!(back.pixel, c.pixel, "{name}");
            assert_eq!(back.normals, c.normals, "{name}");
            assert_eq!(back.quality, c.quality, "{name}");
            assert_eq!(back.filled, c.filled, "{name}");
            assert!((back.sigma_mm[0] - 0.01).abs() < 1e-8 && back.sigma_mm[1].is_nan());
            assert_eq!(back.intensity, vec![0.0, 32768.0 / 65535.0, 1.0]);
            let r = Reader::from_path(&p).unwrap();
            let h = r.header();
            assert_eq!(h.system_identifier(), SYSTEM_IDENTIFIER);
            assert_eq!(h.transforms().x.scale, 1e-6);
            assert!(h.vlrs().iter().any(|v| v.user_id == "lumetric" && v.description == "units: metres; camera frame"));
        }
    }

    #[test]
    fn scale_grows_with_the_span_and_bad_input_is_refused() {
        assert_eq!(scale_for(1.0), Some(1e-6));
        assert_eq!(scale_for(5000.0), Some(1e-5));
        assert_eq!(scale_for(1e15), None);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("b.las");
        // 2 km apart (seed 002's targets): written at 10 µm, read back within it.
        let far = PointCloud {
            points: vec![[0.0, 0.0, 200_000.0], [0.0, 0.0, 2_000_000.0]],
            intensity: vec![0.5; 2],
            ..PointCloud::default()
        };
        write_cloud_las(&p, &far, 0.001, false).unwrap();
        let back = read_cloud_las(&p, 1.0).unwrap();
        assert!((back.points[1][2] - 2000.0).abs() < 1e-5, "{:?}", back.points);
        assert!(back.colour.iter().all(|c| *c == [128; 3]), "grey from intensity: {:?}", back.colour);
        let e = write_cloud_las(&p, &far, -1.0, false).unwrap_err().to_string();
        assert!(e.contains("metres per length unit must be a positive number, got -1"), "{e}");
        let huge =
            PointCloud { points: vec![[0.0; 3], [3e30, 0.0, 0.0]], intensity: vec![0.0; 2], ..PointCloud::default() };
        let e = write_cloud_las(&p, &huge, 1.0, false).unwrap_err().to_string();
        assert!(e.contains("more than LAS holds at 1 km resolution"), "{e}");
        std::fs::write(&p, b"LASF but not really").unwrap();
        let e = read_cloud_las(&p, 0.001).unwrap_err().to_string();
        assert!(e.starts_with(&format!("{}: corrupt or truncated LAS file", p.display())), "{e}");
    }
}
