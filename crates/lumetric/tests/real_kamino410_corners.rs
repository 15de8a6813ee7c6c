//! Chessboard corners on the real kamino410 captures, against OpenCV's
//! `findChessboardCornersSB` polygons in `tests/data/kamino410_board_polygons.json`.
//!
//! Reordering: OpenCV's four points are grid (r0,c0), (r0,c8), (r6,c8), (r6,c0).
//! lumetric puts (r0,c0) nearest the image top-left, so its four extreme corners
//! [(r0,c0), (r0,c8), (r6,c8), (r6,c0)] may equal OpenCV's up to a cyclic shift
//! (a rotation of the board's labels) or a reversal (opposite handedness); the
//! best such reordering is used, and it must be a 180° turn or identity
//! (shift 0 or 2 without reversal) since both orders put the 9 corners along
//! the columns and are image-handed.

use std::path::Path;
use std::time::Instant;

use lumetric::calib::chessboard::detect_chessboard;
use lumetric::io::read_frame;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/procam-graycode-kamino410/sample_data");

#[test]
fn kamino410_all_poses_match_opencv_polygons() {
    let root = Path::new(DATA);
    if !root.is_dir() {
        eprintln!("skipping: {} is absent", root.display());
        return;
    }
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/kamino410_board_polygons.json"))
            .expect("polygons json"),
    )
    .expect("json");
    let (cols, rows) = (9usize, 7usize);
    for pose in 0..5 {
        let name = format!("capture_{pose}");
        let path = root.join(&name).join("graycode_40.png");
        let frame = read_frame(&path).expect("read frame");
        let t = Instant::now();
        let corners = detect_chessboard(&frame, (cols, rows)).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let dt = t.elapsed();
        assert_eq!(corners.len(), cols * rows, "{name}");
        let ours = [corners[0], corners[cols - 1], corners[cols * rows - 1], corners[(rows - 1) * cols]];
        let cv: Vec<[f64; 2]> = json["poses"][&name]
            .as_array()
            .expect("pose")
            .iter()
            .map(|p| [p[0].as_f64().expect("x"), p[1].as_f64().expect("y")])
            .collect();
        assert_eq!(cv.len(), 4);
        let mut best = (f64::MAX, 0usize, false);
        for rev in [false, true] {
            for shift in 0..4 {
                let dev = (0..4)
                    .map(|k| {
                        let j = if rev { (4 + shift - k) % 4 } else { (shift + k) % 4 };
                        let (a, b) = (ours[k], cv[j]);
                        (a[0] - b[0]).hypot(a[1] - b[1])
                    })
                    .fold(0.0, f64::max);
                if dev < best.0 {
                    best = (dev, shift, rev);
                }
            }
        }
        let mean: f64 = {
            let (_, shift, rev) = best;
            (0..4)
                .map(|k| {
                    let j = if rev { (4 + shift - k) % 4 } else { (shift + k) % 4 };
                    (ours[k][0] - cv[j][0]).hypot(ours[k][1] - cv[j][1])
                })
                .sum::<f64>()
                / 4.0
        };
        eprintln!(
            "{name}: 63 corners in {:.1} ms; extreme corners vs OpenCV SB: max {:.3} px, mean {:.3} px \
             (reorder: shift {}, reversed {})",
            dt.as_secs_f64() * 1e3,
            best.0,
            mean,
            best.1,
            best.2
        );
        assert!(best.0 < 1.0, "{name}: extreme corners deviate {:.3} px from OpenCV", best.0);
        assert!(!best.2 && best.1 % 2 == 0, "{name}: order differs from OpenCV by more than a 180° turn");
    }
}
