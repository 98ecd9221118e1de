//! Wavefront OBJ and ASCII PLY writers for inspecting meshes in Blender / MeshLab. Files go
//! through `io::atomic`, so a reader never sees half a file.

use crate::{Error, Result};
use std::io::Write;
use std::path::Path;

fn write_atomically(path: &Path, body: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
    crate::io::atomic::write_atomic(path, body)
}

fn check_triangles(n_vertices: usize, triangles: &[[u32; 3]]) -> Result<()> {
    for t in triangles {
        for &v in t {
            if v as usize >= n_vertices {
                return Err(Error::invalid(
                    "triangle vertex",
                    v,
                    format!("mesh has {n_vertices} vertices"),
                ));
            }
        }
    }
    Ok(())
}

/// OBJ with optional per-vertex UVs (`vt` shares the vertex index). Faces are 1-based as the
/// format requires; winding is kept (counter-clockwise seen from outside).
pub fn write_obj(
    path: impl AsRef<Path>,
    vertices: &[[f32; 3]],
    triangles: &[[u32; 3]],
    uv: Option<&[[f32; 2]]>,
) -> Result<()> {
    let path = path.as_ref();
    check_triangles(vertices.len(), triangles)?;
    if let Some(uv) = uv {
        if uv.len() != vertices.len() {
            return Err(Error::Dimension {
                context: format!("{}: uv per vertex", path.display()),
                expected: vertices.len(),
                got: uv.len(),
            });
        }
    }
    write_atomically(path, |w| {
        writeln!(
            w,
            "# facecap mesh: {} vertices, {} triangles",
            vertices.len(),
            triangles.len()
        )?;
        for v in vertices {
            writeln!(w, "v {} {} {}", v[0], v[1], v[2])?;
        }
        if let Some(uv) = uv {
            for t in uv {
                writeln!(w, "vt {} {}", t[0], t[1])?;
            }
        }
        for t in triangles {
            let [a, b, c] = t.map(|v| v + 1);
            if uv.is_some() {
                writeln!(w, "f {a}/{a} {b}/{b} {c}/{c}")?;
            } else {
                writeln!(w, "f {a} {b} {c}")?;
            }
        }
        Ok(())
    })
}

/// ASCII PLY with optional per-vertex RGB colours.
pub fn write_ply(
    path: impl AsRef<Path>,
    vertices: &[[f32; 3]],
    triangles: &[[u32; 3]],
    colors: Option<&[[u8; 3]]>,
) -> Result<()> {
    let path = path.as_ref();
    check_triangles(vertices.len(), triangles)?;
    if let Some(c) = colors {
        if c.len() != vertices.len() {
            return Err(Error::Dimension {
                context: format!("{}: colour per vertex", path.display()),
                expected: vertices.len(),
                got: c.len(),
            });
        }
    }
    write_atomically(path, |w| {
        writeln!(w, "ply\nformat ascii 1.0\nelement vertex {}", vertices.len())?;
        writeln!(w, "property float x\nproperty float y\nproperty float z")?;
        if colors.is_some() {
            writeln!(w, "property uchar red\nproperty uchar green\nproperty uchar blue")?;
        }
        writeln!(
            w,
            "element face {}\nproperty list uchar int vertex_indices\nend_header",
            triangles.len()
        )?;
        for (i, v) in vertices.iter().enumerate() {
            match colors {
                Some(c) => writeln!(
                    w,
                    "{} {} {} {} {} {}",
                    v[0], v[1], v[2], c[i][0], c[i][1], c[i][2]
                )?,
                None => writeln!(w, "{} {} {}", v[0], v[1], v[2])?,
            }
        }
        for t in triangles {
            writeln!(w, "3 {} {} {}", t[0], t[1], t[2])?;
        }
        Ok(())
    })
}
