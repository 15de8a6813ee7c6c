//! The mesh `reconstruct` writes holds together, checked by other people's
//! code: Open3D and trimesh (`scripts/mesh_check.py`, in the venv that
//! `scripts/setup_checks.sh` makes) read the small virtual rig's mesh and
//! count its pieces, unreferenced vertices and non-manifold vertices; the OBJ
//! holds the same vertices as the PLY; lumetric's own statistics agree.

mod support;
use support::{checks_python, lumetric, ok, repo_root, s};

use std::process::Command;

#[test]
fn the_small_rig_mesh_is_one_surface_per_shape_and_vertex_manifold() {
    let Some(py) = checks_python() else {
        eprintln!("skipped: no checks venv (run `bash scripts/setup_checks.sh`); Open3D and trimesh are needed");
        return;
    };
    let tmp = tempfile::tempdir().expect("temp");
    let (cap, dec, rec) = (tmp.path().join("cap"), tmp.path().join("dec"), tmp.path().join("rec"));
    ok(&lumetric(&["simulate", "--scene", "small", "--out", s(&cap)]));
    ok(&lumetric(&["decode", s(&cap), "--out", s(&dec)]));
    ok(&lumetric(&["reconstruct", s(&dec), "--rig", s(&cap.join("rig.toml")), "--out", s(&rec), "--obj"]));
    let script = repo_root().join("scripts/mesh_check.py");
    let out = Command::new(&py)
        .arg(&script)
        .arg(rec.join("mesh.ply"))
        .arg("--compare")
        .arg(rec.join("mesh.obj"))
        .output()
        .expect("python runs");
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        if err.contains("ModuleNotFoundError") {
            eprintln!("skipped: the checks venv lacks Open3D or trimesh ({})", err.lines().last().unwrap_or(""));
            return;
        }
        panic!("mesh_check.py failed: {err}");
    }
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).expect("mesh_check prints JSON");
    println!("small rig mesh, Open3D/trimesh: {m}");
    // The demo scene: a plane, a box, a step and a sphere, each a surface of its own
    // where a depth jump separates it; a piece more or less where the box's side shows.
    let pieces = m["pieces"].as_u64().unwrap();
    assert!((1..=8).contains(&pieces), "{pieces} pieces");
    assert!(m["largest_piece_fraction"].as_f64().unwrap() > 0.5, "{m}");
    assert_eq!(m["unreferenced_vertices"], 0, "{m}");
    assert_eq!(m["non_manifold_vertices"], 0, "{m}");
    assert_eq!(m["non_manifold_edges"], 0, "{m}");
    assert_eq!(m["vertex_manifold"], true, "{m}");
    assert_eq!(m["winding_consistent"], true, "{m}");
    assert!(m["facing_camera_fraction"].as_f64().unwrap() > 0.999, "{m}");
    assert_eq!(m["obj_ply_same_vertices"], true, "OBJ and PLY hold the same vertices in the same order: {m}");
    // lumetric's own statistics say the same.
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rec.join("reconstruct.json")).expect("json")).expect("json");
    assert_eq!(j["mesh"]["pieces"].as_u64(), Some(pieces), "{}", j["mesh"]);
    assert_eq!(j["mesh"]["unreferenced_vertices"], 0, "{}", j["mesh"]);
    assert_eq!(j["mesh"]["boundary_edges"], m["boundary_edges"], "{}", j["mesh"]);
}
