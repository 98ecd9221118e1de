//! Writes the mean face and a few expressions of the procedural morphable model as OBJ files
//! (plus a PLY coloured by region), for a look in Blender or MeshLab.
//!
//! `cargo run --release -p facecap-synth --example model_obj -- out_dir`

use facecap::face3d::{write_obj, write_ply};
use facecap_synth::mesh::Region;
use facecap_synth::morphable::{IdentityParams, MorphableModel, EXPRESSIONS};

fn main() -> facecap::Result<()> {
    let dir = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "model_obj".into()));
    std::fs::create_dir_all(&dir).map_err(|e| facecap::Error::io(&dir, e))?;
    let model = MorphableModel::new(7);
    let topo = &model.topology;
    let mean = IdentityParams::mean();
    let neutral = model.neutral(&mean);
    println!(
        "{} vertices, {} triangles",
        topo.n_vertices(),
        topo.triangles.len()
    );
    write_obj(
        dir.join("mean_neutral.obj"),
        &neutral,
        &topo.triangles,
        Some(&topo.uv),
    )?;
    let colors: Vec<[u8; 3]> = topo
        .regions
        .iter()
        .map(|r| match r {
            Region::Skin => [220, 180, 150],
            Region::Brow => [90, 60, 40],
            Region::Lips => [190, 90, 90],
            Region::Nostril => [80, 40, 40],
            Region::MouthInterior => [60, 10, 20],
            Region::Sclera => [240, 240, 235],
            Region::Iris => [70, 110, 60],
            Region::Pupil => [10, 10, 10],
        })
        .collect();
    write_ply(
        dir.join("mean_regions.ply"),
        &neutral,
        &topo.triangles,
        Some(&colors),
    )?;
    for name in ["jaw_open", "smile", "kiss", "eyes_closed_left", "brow_raise"] {
        let mut w = [0.0f32; EXPRESSIONS.len()];
        if let Some(k) = EXPRESSIONS.iter().position(|&n| n == name) {
            w[k] = 1.0;
        }
        write_obj(
            dir.join(format!("mean_{name}.obj")),
            &model.face(&mean, &w),
            &topo.triangles,
            Some(&topo.uv),
        )?;
    }
    for (i, id) in MorphableModel::sample_identities(3, 11).iter().enumerate() {
        write_obj(
            dir.join(format!("identity{i}_neutral.obj")),
            &model.neutral(id),
            &topo.triangles,
            Some(&topo.uv),
        )?;
    }
    println!("wrote {}", dir.display());
    Ok(())
}
