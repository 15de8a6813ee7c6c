//! `--make-corpus DIR`: writes the seed inputs that lumetric's own writers make
//! (small images, float maps, PLY/OBJ, LUTs, OpenCV files of a rig) and the
//! hand-made text seeds. The capture.toml and rig.toml seeds come from
//! `lumetric patterns` and `lumetric simulate` (see fuzz/README.md).

use std::path::Path;

use lumetric::cloud::{Mesh, PointCloud};
use lumetric::geom::rig::Rig;
use lumetric::image::Image;
use lumetric::io::ply::{write_cloud_ply, write_mesh_ply, PlyFormat};
use lumetric::photometry::Lut;

fn io(e: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

fn map(w: usize, h: usize, f: impl Fn(usize, usize) -> f32) -> Image<f32> {
    let mut img = Image::new(w, h, 0.0f32);
    for y in 0..h {
        for x in 0..w {
            img[(x, y)] = f(x, y);
        }
    }
    img
}

fn grey(w: usize, h: usize) -> Image<u8> {
    let mut img = Image::new(w, h, 0u8);
    for y in 0..h {
        for x in 0..w {
            img[(x, y)] = ((x * 40 + y * 70) % 256) as u8;
        }
    }
    img
}

/// A valid grey PNG of an odd size (1 to 4096 pixels a side, thin strips included) and
/// random content: byte mutation of a seed's header cannot make these, since the
/// compressed pixels would no longer fit the new size.
pub fn random_png(rng: &mut crate::rng::Rng) -> Vec<u8> {
    const SIDES: [u32; 14] = [1, 2, 3, 4, 5, 7, 8, 9, 15, 16, 31, 64, 1000, 4096];
    let w = SIDES[rng.below(SIDES.len())];
    let h = SIDES[rng.below(SIDES.len())].min(if w > 64 { 64 } else { 4096 });
    let level = u8::try_from(rng.below(256)).unwrap_or(0);
    let stripes = rng.one_in(2);
    let img = image::GrayImage::from_fn(w, h, |x, y| {
        image::Luma([if stripes {
            if (x / 4 + y / 4) % 2 == 0 {
                230
            } else {
                20
            }
        } else {
            level
        }])
    });
    let mut out = std::io::Cursor::new(Vec::new());
    if img.write_to(&mut out, image::ImageFormat::Png).is_err() {
        return Vec::new();
    }
    out.into_inner()
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> std::io::Result<()> {
    std::fs::write(dir.join(name), bytes)
}

/// Writes every generated seed under `root/<target>/`, leaving other files alone.
///
/// # Errors
/// A file cannot be written.
pub fn make(root: &Path) -> std::io::Result<()> {
    let d = |t: &str| -> std::io::Result<std::path::PathBuf> {
        let p = root.join(t);
        std::fs::create_dir_all(&p)?;
        Ok(p)
    };

    // Images: grey 8- and 16-bit PNG, palette and RGB BMP, TIFF, colour PNG.
    let img = d("image")?;
    lumetric::io::write_png_u8(&img.join("grey8.png"), &grey(5, 3)).map_err(io)?;
    let mut g16 = Image::new(3, 2, 0u16);
    g16[(1, 1)] = 65535;
    g16[(2, 0)] = 300;
    lumetric::io::write_png_u16(&img.join("grey16.png"), &g16).map_err(io)?;
    let rgb = image::RgbImage::from_fn(3, 2, |x, y| image::Rgb([x as u8 * 80, y as u8 * 90, 7]));
    rgb.save_with_format(img.join("rgb.png"), image::ImageFormat::Png).map_err(io)?;
    rgb.save_with_format(img.join("rgb.bmp"), image::ImageFormat::Bmp).map_err(io)?;
    let luma = image::GrayImage::from_fn(4, 3, |x, y| image::Luma([(x * 60 + y * 20) as u8]));
    luma.save_with_format(img.join("grey8.bmp"), image::ImageFormat::Bmp).map_err(io)?;
    luma.save_with_format(img.join("grey8.tiff"), image::ImageFormat::Tiff).map_err(io)?;
    let luma16 = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(3, 3, |x, y| {
        image::Luma([(x * 9000 + y * 100) as u16])
    });
    luma16.save_with_format(img.join("grey16.tiff"), image::ImageFormat::Tiff).map_err(io)?;
    let la = image::GrayAlphaImage::from_fn(2, 2, |x, _| image::LumaA([x as u8 * 200, 128]));
    la.save_with_format(img.join("grey_alpha.png"), image::ImageFormat::Png).map_err(io)?;

    // Float maps: TIFF and PFM (grey, colour, big-endian).
    let m = map(4, 3, |x, y| x as f32 * 0.5 - y as f32);
    let tf = d("tiff_f32")?;
    lumetric::io::write_tiff_f32(&tf.join("map4x3.tiff"), &m).map_err(io)?;
    lumetric::io::write_tiff_f32(&tf.join("map1x1.tiff"), &map(1, 1, |_, _| 2.0)).map_err(io)?;
    let se = d("sensitivity")?;
    lumetric::io::write_tiff_f32(&se.join("slope.tiff"), &map(6, 4, |x, _| 0.3 + x as f32 * 0.01)).map_err(io)?;
    lumetric::io::write_tiff_f32(&se.join("with_nan.tiff"), &map(3, 3, |x, y| if x == y { f32::NAN } else { -0.2 }))
        .map_err(io)?;
    let pf = d("pfm")?;
    lumetric::io::write_pfm(&pf.join("grey.pfm"), &m).map_err(io)?;
    let mut colour = b"PF\n2 1\n-1.0\n".to_vec();
    for v in [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0] {
        colour.extend_from_slice(&v.to_le_bytes());
    }
    write(&pf, "colour.pfm", &colour)?;
    let mut be = b"Pf\n2 2\n1.0\n".to_vec();
    for v in [0.5f32, -1.5, 1e-3, 7.0] {
        be.extend_from_slice(&v.to_be_bytes());
    }
    write(&pf, "big_endian.pfm", &be)?;

    // Point clouds and meshes.
    let cloud = PointCloud {
        points: vec![[0.0, 0.0, 800.0], [1.0, 0.5, 801.0], [-2.0, 3.0, 799.5]],
        intensity: vec![0.1, 0.5, 0.9],
        pixel: vec![[0, 0], [1, 0], [0, 1]],
        colour: Vec::new(),
        ..Default::default()
    };
    let mesh = Mesh {
        vertices: vec![[0.0, 0.0, 800.0], [1.0, 0.0, 800.0], [0.0, 1.0, 801.0], [1.0, 1.0, 802.0]],
        intensity: vec![0.2, 0.4, 0.6, 0.8],
        faces: vec![[0, 1, 2], [1, 3, 2]],
        colour: Vec::new(),
        ..Default::default()
    };
    let ply = d("ply")?;
    write_cloud_ply(&ply.join("cloud_ascii.ply"), &cloud, PlyFormat::Ascii).map_err(io)?;
    write_cloud_ply(&ply.join("cloud_binary.ply"), &cloud, PlyFormat::BinaryLittleEndian).map_err(io)?;
    write_mesh_ply(&ply.join("mesh_ascii.ply"), &mesh, PlyFormat::Ascii).map_err(io)?;
    write_mesh_ply(&ply.join("mesh_binary.ply"), &mesh, PlyFormat::BinaryLittleEndian).map_err(io)?;
    let obj = d("obj")?;
    lumetric::io::obj::write_mesh_obj(&obj.join("mesh.obj"), &mesh).map_err(io)?;

    // LUTs: identity and a gamma-like monotone table.
    let lut = d("lut")?;
    write(&lut, "identity.toml", Lut::identity().to_toml().as_bytes())?;
    let mut table = [0u8; 256];
    for (i, t) in table.iter_mut().enumerate() {
        *t = (255.0 * (i as f64 / 255.0).powf(0.45)).round() as u8;
    }
    write(&lut, "gamma.toml", Lut::from_table(table).map_err(io)?.to_toml().as_bytes())?;

    // OpenCV FileStorage files of the simulated rig (when its TOML seed is there).
    if let Ok(rig) = Rig::load(&root.join("rig_toml").join("simulate_small.toml")) {
        write(&d("fs_yaml")?, "rig.yml", rig.to_opencv_yaml().map_err(io)?.as_bytes())?;
        write(&d("fs_xml")?, "rig.xml", rig.to_opencv_xml().map_err(io)?.as_bytes())?;
    }

    // Hand-made text seeds.
    write(
        &d("integral_set")?,
        "explicit.toml",
        b"focal_mm = 50.0\npixel_pitch_um = 5.5\nreference = \"view_1.png\"\n\n[[view]]\nimage = \"view_0.png\"\nx_m = 0.0\n\n[[view]]\nimage = \"view_1.png\"\nx_m = 0.01\ny_m = 0.0\ndx_px = 0.25\ndy_px = -0.5\n\n[[view]]\nimage = \"view_2.png\"\nx_m = 0.02\ny_m = 0.001\n",
    )?;
    write(
        &d("integral_set")?,
        "grid.toml",
        b"focal_mm = 35\npixel_pitch_um = 3.45\nreference = 4\n\n[grid]\npitch_m = 0.002\npattern = \"g_{x}_{y}.png\"\ncols = 3\nrows = 3\n",
    )?;
    write(
        &d("hci_cfg")?,
        "parameters.cfg",
        b"[intrinsics]\nfocal_length_mm = 50.0\nimage_resolution_x_px = 64\nimage_resolution_y_px = 48\nsensor_size_mm = 20.0\n\n[extrinsics]\nnum_cams_x = 9\nnum_cams_y = 9\nbaseline_mm = 10.0\nfocus_distance_m = 2.5\n\n[meta]\ndisp_min = -1.0\ndisp_max = 1.5\n",
    )?;
    let mut lim = String::new();
    for l in lumetric::limits::Limit::ALL {
        lim.push_str(&format!("{}={}\n", l.name(), l.default_max()));
    }
    lim.push_str("views = 100000\nframe_pixels=1e6\nsteps=0\n");
    write(&d("limits")?, "all.lim", lim.as_bytes())?;
    Ok(())
}
