//! E57 point clouds (ASTM E2807), the format scanner software exchanges, with the `e57` crate.
//!
//! One scan, in metres as the standard wants (the cloud's length unit is converted with
//! `metres_per_unit`), in the camera frame (x right, y down, z forward) with an identity
//! pose: the camera frame is the data frame. Each point has `cartesianX/Y/Z` (double),
//! `intensity` (single, 0..=1), and when the cloud has them `colorRed/Green/Blue`
//! (integers 0..=255) and `rowIndex`/`columnIndex` (the camera pixel's row and column).
//! Normals are written with libE57's surface-normal extension (`nor:normalX/Y/Z`, which
//! CloudCompare reads); σ, quality and the filled flag with lumetric's own extension
//! (`lumetric:sigma` in metres, `lumetric:quality`, `lumetric:filled`). Readers ignore
//! extensions they do not know, but pye57's `read_scan_raw` refuses fields it does not
//! know: use its `read_scan` (as scripts/check_outputs.py does).

use std::io::Cursor;
use std::path::Path;

use e57::{
    CartesianBounds, ColorLimits, E57Reader, E57Writer, Extension, IndexBounds, IntensityLimits, Record,
    RecordDataType, RecordName, RecordValue,
};

use super::ply::Fields;
use super::{write_atomic, IoError};
use crate::cloud::PointCloud;

/// The namespace prefix and URL of libE57's surface-normal extension.
const NOR: (&str, &str) = ("nor", "http://www.libe57.org/E57_NOR_surface_normals.txt");
/// The namespace prefix and URL of lumetric's per-point fields.
const LUMETRIC: (&str, &str) = ("lumetric", "urn:lumetric:e57:point-fields:1");

fn unknown(ns: &str, name: &str) -> RecordName {
    RecordName::Unknown { namespace: ns.to_string(), name: name.to_string() }
}

fn single(min: f32, max: f32) -> RecordDataType {
    RecordDataType::Single { min: Some(min), max: Some(max) }
}

fn e57_err(path: &Path, e: e57::Error) -> IoError {
    IoError::bad_data(path, format!("E57: {e}"))
}

/// Checks a length scale: a positive finite number.
fn check_scale(path: &Path, metres_per_unit: f64) -> Result<(), IoError> {
    if !(metres_per_unit.is_finite() && metres_per_unit > 0.0) {
        return Err(IoError::bad_data(
            path,
            format!("metres per length unit must be a positive number, got {metres_per_unit}"),
        ));
    }
    Ok(())
}

/// Writes a point cloud as E57 (atomically): one scan, coordinates in metres
/// (`metres_per_unit` is the size of the cloud's length unit in metres: 0.001 for mm).
/// `description` goes into the scan's description (e.g. the rig file).
pub fn write_cloud_e57(
    path: &Path,
    cloud: &PointCloud,
    metres_per_unit: f64,
    description: &str,
) -> Result<(), IoError> {
    check_scale(path, metres_per_unit)?;
    let f = Fields::of_cloud(cloud);
    f.check(path)?;
    let s = metres_per_unit;
    let mut proto = vec![
        Record { name: RecordName::CartesianX, data_type: RecordDataType::Double { min: None, max: None } },
        Record { name: RecordName::CartesianY, data_type: RecordDataType::Double { min: None, max: None } },
        Record { name: RecordName::CartesianZ, data_type: RecordDataType::Double { min: None, max: None } },
        Record { name: RecordName::Intensity, data_type: single(0.0, 1.0) },
    ];
    let colour_type = RecordDataType::Integer { min: 0, max: 255 };
    if !f.colour.is_empty() {
        for name in [RecordName::ColorRed, RecordName::ColorGreen, RecordName::ColorBlue] {
            proto.push(Record { name, data_type: colour_type.clone() });
        }
    }
    let (max_col, max_row) = f.pixel.iter().fold((0u32, 0u32), |(c, r), p| (c.max(p[0]), r.max(p[1])));
    if !f.pixel.is_empty() {
        proto.push(Record {
            name: RecordName::RowIndex,
            data_type: RecordDataType::Integer { min: 0, max: i64::from(max_row) },
        });
        proto.push(Record {
            name: RecordName::ColumnIndex,
            data_type: RecordDataType::Integer { min: 0, max: i64::from(max_col) },
        });
    }
    if !f.normals.is_empty() {
        for n in ["normalX", "normalY", "normalZ"] {
            proto.push(Record { name: unknown(NOR.0, n), data_type: single(-1.0, 1.0) });
        }
    }
    if !f.sigma_mm.is_empty() {
        proto.push(Record {
            name: unknown(LUMETRIC.0, "sigma"),
            data_type: RecordDataType::Single { min: None, max: None },
        });
    }
    if !f.quality.is_empty() {
        proto.push(Record { name: unknown(LUMETRIC.0, "quality"), data_type: single(0.0, 1.0) });
    }
    if !f.filled.is_empty() {
        proto.push(Record {
            name: unknown(LUMETRIC.0, "filled"),
            data_type: RecordDataType::Integer { min: 0, max: 1 },
        });
    }
    // Bounds for readers that show them (metres).
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in f.points {
        for k in 0..3 {
            let v = f64::from(p[k]) * s;
            lo[k] = lo[k].min(v);
            hi[k] = hi[k].max(v);
        }
    }
    let mut buf = Cursor::new(Vec::new());
    {
        let guid = format!("lumetric-{}-{}", std::process::id(), f.points.len());
        let mut w = E57Writer::new(&mut buf, &guid).map_err(|e| e57_err(path, e))?;
        w.register_extension(Extension::new(NOR.0, NOR.1)).map_err(|e| e57_err(path, e))?;
        w.register_extension(Extension::new(LUMETRIC.0, LUMETRIC.1)).map_err(|e| e57_err(path, e))?;
        w.set_coordinate_metadata(Some(
            "lumetric camera frame: x right, y down, z forward, metres; no geographic reference".into(),
        ));
        let mut pc = w.add_pointcloud(&format!("{guid}-scan"), proto).map_err(|e| e57_err(path, e))?;
        pc.set_name(Some("lumetric scan".into()));
        // The camera frame is the data frame: an identity pose, written out (pye57 needs one).
        pc.set_transform(Some(e57::Transform::default()));
        let d = description.replace(['\n', '\r'], " ");
        pc.set_description(Some(format!(
            "lumetric point cloud, camera frame (x right, y down, z forward), metres{}{d}",
            if d.is_empty() { "" } else { "; " }
        )));
        pc.set_intensity_limits(Some(IntensityLimits {
            intensity_min: Some(RecordValue::Single(0.0)),
            intensity_max: Some(RecordValue::Single(1.0)),
        }));
        if !f.colour.is_empty() {
            pc.set_color_limits(Some(ColorLimits {
                red_min: Some(RecordValue::Integer(0)),
                red_max: Some(RecordValue::Integer(255)),
                green_min: Some(RecordValue::Integer(0)),
                green_max: Some(RecordValue::Integer(255)),
                blue_min: Some(RecordValue::Integer(0)),
                blue_max: Some(RecordValue::Integer(255)),
            }));
        }
        if !f.pixel.is_empty() {
            pc.set_index_bounds(Some(IndexBounds {
                row_min: Some(0),
                row_max: Some(i64::from(max_row)),
                column_min: Some(0),
                column_max: Some(i64::from(max_col)),
                return_min: None,
                return_max: None,
            }));
        }
        if !f.points.is_empty() {
            pc.set_cartesian_bounds(Some(CartesianBounds {
                x_min: Some(lo[0]),
                x_max: Some(hi[0]),
                y_min: Some(lo[1]),
                y_max: Some(hi[1]),
                z_min: Some(lo[2]),
                z_max: Some(hi[2]),
            }));
        }
        for (k, p) in f.points.iter().enumerate() {
            let i = f.intensity.get(k).copied().unwrap_or(0.0);
            let mut v = vec![
                RecordValue::Double(f64::from(p[0]) * s),
                RecordValue::Double(f64::from(p[1]) * s),
                RecordValue::Double(f64::from(p[2]) * s),
                RecordValue::Single(if i.is_finite() { i.clamp(0.0, 1.0) } else { 0.0 }),
            ];
            if let Some(c) = f.colour.get(k) {
                v.extend(c.iter().map(|&b| RecordValue::Integer(i64::from(b))));
            }
            if let Some(px) = f.pixel.get(k) {
                v.push(RecordValue::Integer(i64::from(px[1])));
                v.push(RecordValue::Integer(i64::from(px[0])));
            }
            if let Some(n) = f.normals.get(k) {
                v.extend(n.iter().map(|&c| RecordValue::Single(if c.is_finite() { c.clamp(-1.0, 1.0) } else { 0.0 })));
            }
            if let Some(&sg) = f.sigma_mm.get(k) {
                v.push(RecordValue::Single((f64::from(sg) * s) as f32));
            }
            if let Some(&q) = f.quality.get(k) {
                v.push(RecordValue::Single(if q.is_finite() { q.clamp(0.0, 1.0) } else { 0.0 }));
            }
            if let Some(&b) = f.filled.get(k) {
                v.push(RecordValue::Integer(i64::from(b)));
            }
            pc.add_point(v).map_err(|e| e57_err(path, e))?;
        }
        pc.finalize().map_err(|e| e57_err(path, e))?;
        w.finalize().map_err(|e| e57_err(path, e))?;
    }
    let bytes = buf.into_inner();
    write_atomic(path, |out| std::io::Write::write_all(out, &bytes))
}

/// Reads the first scan of an E57 file back into a cloud in the length unit of which
/// `metres_per_unit` metres make one (0.001: mm): coordinates, intensity, colour,
/// camera pixel (row/column index), and lumetric's normals, σ, quality and filled
/// fields when present. The scan's pose is not applied. The file size is checked
/// against the capture-bytes limit first.
pub fn read_cloud_e57(path: &Path, metres_per_unit: f64) -> Result<PointCloud, IoError> {
    check_scale(path, metres_per_unit)?;
    let size = std::fs::metadata(path).map_err(|e| IoError::read(path, e))?.len();
    crate::limits::check(&path.display().to_string(), size, crate::limits::Limit::CaptureBytes)?;
    let bad = |e: e57::Error| IoError::corrupt(path, "E57", e.to_string());
    let mut r = E57Reader::from_file(path).map_err(bad)?;
    let pcs = r.pointclouds();
    let Some(pc) = pcs.first() else {
        return Err(IoError::corrupt(path, "E57", "no scan in the file"));
    };
    let proto: Vec<(RecordName, RecordDataType)> =
        pc.prototype.iter().map(|p| (p.name.clone(), p.data_type.clone())).collect();
    let find = |n: &RecordName| proto.iter().position(|(m, _)| m == n);
    let xyz = [find(&RecordName::CartesianX), find(&RecordName::CartesianY), find(&RecordName::CartesianZ)];
    let [Some(ix), Some(iy), Some(iz)] = xyz else {
        return Err(IoError::corrupt(path, "E57", "the first scan has no cartesianX/Y/Z"));
    };
    let inten = find(&RecordName::Intensity);
    let rgb = [find(&RecordName::ColorRed), find(&RecordName::ColorGreen), find(&RecordName::ColorBlue)];
    let (row, col) = (find(&RecordName::RowIndex), find(&RecordName::ColumnIndex));
    let nor = ["normalX", "normalY", "normalZ"].map(|n| find(&unknown(NOR.0, n)));
    let sigma = find(&unknown(LUMETRIC.0, "sigma"));
    let quality = find(&unknown(LUMETRIC.0, "quality"));
    let filled = find(&unknown(LUMETRIC.0, "filled"));
    let inv = 1.0 / metres_per_unit;
    let mut cloud = PointCloud::default();
    let reader = r.pointcloud_raw(pc).map_err(bad)?;
    for (k, values) in reader.enumerate() {
        let values = values.map_err(bad)?;
        let get = |i: usize| -> Result<f64, IoError> {
            let (v, (_, t)) = values.get(i).zip(proto.get(i)).ok_or_else(|| {
                IoError::corrupt(
                    path,
                    "E57",
                    format!("point {k} has {} values, expected {}", values.len(), proto.len()),
                )
            })?;
            v.to_f64(t).map_err(bad)
        };
        let mut p = [0f32; 3];
        for (slot, i) in p.iter_mut().zip([ix, iy, iz]) {
            let v = (get(i)? * inv) as f32;
            if !v.is_finite() {
                return Err(IoError::corrupt(path, "E57", format!("point {k}: coordinate {v}, expected finite")));
            }
            *slot = v;
        }
        cloud.points.push(p);
        cloud.intensity.push(match inten {
            Some(i) => get(i)? as f32,
            None => 0.0,
        });
        if let [Some(r), Some(g), Some(b)] = rgb {
            let mut c = [0u8; 3];
            for (slot, i) in c.iter_mut().zip([r, g, b]) {
                let v = get(i)?;
                *slot = if (0.0..=255.0).contains(&v) { v.round() as u8 } else { 0 };
            }
            cloud.colour.push(c);
        }
        if let (Some(r), Some(c)) = (row, col) {
            let to_u32 = |v: f64| if v >= 0.0 && v <= f64::from(u32::MAX) { v as u32 } else { 0 };
            cloud.pixel.push([to_u32(get(c)?), to_u32(get(r)?)]);
        }
        if let [Some(a), Some(b), Some(c)] = nor {
            cloud.normals.push([get(a)? as f32, get(b)? as f32, get(c)? as f32]);
        }
        if let Some(i) = sigma {
            cloud.sigma_mm.push((get(i)? * inv) as f32);
        }
        if let Some(i) = quality {
            cloud.quality.push(get(i)? as f32);
        }
        if let Some(i) = filled {
            cloud.filled.push(get(i)? != 0.0);
        }
    }
    Ok(cloud)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cloud_round_trips_through_e57_in_metres() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.e57");
        let c = crate::io::ply::tests::full_cloud();
        write_cloud_e57(&p, &c, 0.001, "rig.toml").unwrap();
        let back = read_cloud_e57(&p, 0.001).unwrap();
        assert_eq!(back.len(), 3);
        for (a, b) in back.points.iter().zip(&c.points) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() <= 1e-6 * b[k].abs().max(1e-3), "{a:?} vs {b:?}");
            }
        }
        assert_eq!(back.colour, c.colour);
        assert_eq!(back.pixel, c.pixel);
        assert_eq!(back.intensity, c.intensity);
        assert_eq!(back.normals, c.normals);
        assert_eq!(back.quality, c.quality);
        assert_eq!(back.filled, c.filled);
        assert!((back.sigma_mm[0] - 0.01).abs() < 1e-8 && back.sigma_mm[1].is_nan());
        // In metres on disk: read with a metre unit, the coordinates are 1000 times smaller.
        let m = read_cloud_e57(&p, 1.0).unwrap();
        assert!((m.points[0][2] - 0.3).abs() < 1e-7, "{:?}", m.points[0]);
        let xml = String::from_utf8_lossy(&E57Reader::raw_xml(std::fs::File::open(&p).unwrap()).unwrap()).into_owned();
        assert!(xml.contains("camera frame (x right, y down, z forward), metres; rig.toml"), "{xml}");
        assert!(xml.contains("xmlns:nor=\"http://www.libe57.org/E57_NOR_surface_normals.txt\""), "{xml}");
        let mut r = E57Reader::from_file(&p).unwrap();
        let pose = r.pointclouds()[0].transform.clone().expect("a pose");
        assert_eq!((pose.rotation.w, pose.rotation.x, pose.translation.z), (1.0, 0.0, 0.0));
        let _ = r.pointcloud_simple(&r.pointclouds()[0]).unwrap();
    }

    #[test]
    fn a_grey_cloud_without_optional_fields_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("g.e57");
        let c = PointCloud { points: vec![[1.0, 2.0, 3.0]], intensity: vec![f32::NAN], ..PointCloud::default() };
        write_cloud_e57(&p, &c, 0.01, "").unwrap();
        let back = read_cloud_e57(&p, 0.01).unwrap();
        assert_eq!(back.points, c.points);
        assert_eq!(back.intensity, vec![0.0]);
        assert!(back.colour.is_empty() && back.pixel.is_empty() && back.normals.is_empty());
    }

    #[test]
    fn bad_clouds_scales_and_files_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("b.e57");
        let mut c = crate::io::ply::tests::full_cloud();
        for s in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = write_cloud_e57(&p, &c, s, "").unwrap_err().to_string();
            assert!(e.contains("metres per length unit must be a positive number"), "{e}");
        }
        c.normals.pop();
        let e = write_cloud_e57(&p, &c, 0.001, "").unwrap_err().to_string();
        assert!(e.contains("b.e57: cannot write: 2 normals for 3 points"), "{e}");
        assert!(!p.exists());
        std::fs::write(&p, b"not an e57 file at all").unwrap();
        let e = read_cloud_e57(&p, 0.001).unwrap_err().to_string();
        assert!(e.starts_with(&format!("{}: corrupt or truncated E57 file", p.display())), "{e}");
    }
}
