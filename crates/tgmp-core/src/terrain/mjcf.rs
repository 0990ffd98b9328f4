//! MJCF export: the same surfaces for MuJoCo.
//!
//! [`to_mjcf`] writes a complete, self-contained model:
//!
//! ```xml
//! <mujoco model="tgmp_terrain">
//!   <asset> <hfield name="terrain_hfield_0" nrow=".." ncol=".." size=".." elevation=".."/> </asset>
//!   <worldbody>
//!     <geom name="terrain_box_0" type="box" pos=".." size=".." quat=".."/>
//!     <geom name="terrain_hfield_0" type="hfield" hfield="terrain_hfield_0" pos=".."/>
//!   </worldbody>
//! </mujoco>
//! ```
//!
//! Every geom is static (a child of the world body), so `mj_ray` sees it only with
//! `flg_static = 1`. To use it, load it as the scene and attach the robot, e.g. in Python
//! `scene = mujoco.MjSpec.from_string(terrain.to_mjcf())`, then
//! `scene.worldbody.add_frame().attach_body(robot_spec.body("base_link"), "robot/", "")`; or
//! attach the terrain into a robot scene with `robot_spec.attach(mujoco.MjSpec.from_string(..),
//! frame=robot_spec.worldbody.add_frame(), prefix="terrain/")`. Names start with `terrain_`.
//!
//! Exactness: numbers are written as the shortest decimal that parses back to the same `f64`
//! (Rust's `{:?}`), so MuJoCo reads bit-identical box poses and sizes. A height field is written
//! with its minimum elevation as the geom's z, its range as `size[2]` and its float32
//! normalised samples (min exactly 0, max exactly 1, so MuJoCo's own normalisation leaves them
//! unchanged) printed via `f64`, so MuJoCo's `hfield_data` equals [`HeightField::normalized`]
//! bit for bit. MuJoCo's row index is the terrain's `j` (y) and its column index `i` (x); the
//! `elevation` text lists rows from y max down to y min, because MuJoCo stores the first text
//! row as its last data row (image order).

use std::fmt::Write;

use super::{HeightField, Terrain, TerrainBox};

/// The colour of terrain geoms (opaque: `mj_ray` skips transparent geoms).
const RGBA: &str = "0.55 0.55 0.5 1";

/// Writes the MJCF document of `terrain` (see the module docs).
pub fn to_mjcf(terrain: &Terrain) -> String {
    let mut out = String::new();
    out.push_str("<mujoco model=\"tgmp_terrain\">\n  <asset>\n");
    for (k, field) in terrain.heightfields().iter().enumerate() {
        write_hfield_asset(&mut out, k, field);
    }
    out.push_str("  </asset>\n  <worldbody>\n");
    for (k, b) in terrain.boxes().iter().enumerate() {
        write_box(&mut out, k, b);
    }
    for (k, field) in terrain.heightfields().iter().enumerate() {
        let [cx, cy] = field.center();
        // Writing to a String cannot fail.
        let _ = writeln!(
            out,
            "    <geom name=\"terrain_hfield_{k}\" type=\"hfield\" hfield=\"terrain_hfield_{k}\" \
             pos=\"{cx:?} {cy:?} {:?}\" rgba=\"{RGBA}\"/>",
            field.z_min()
        );
    }
    out.push_str("  </worldbody>\n</mujoco>\n");
    out
}

fn write_box(out: &mut String, k: usize, b: &TerrainBox) {
    let c = b.center();
    let h = b.half_extents();
    let q = b.rotation();
    let _ = writeln!(
        out,
        "    <geom name=\"terrain_box_{k}\" type=\"box\" pos=\"{:?} {:?} {:?}\" \
         size=\"{:?} {:?} {:?}\" quat=\"{:?} {:?} {:?} {:?}\" rgba=\"{RGBA}\"/>",
        c.x, c.y, c.z, h.x, h.y, h.z, q.w, q.i, q.j, q.k
    );
}

fn write_hfield_asset(out: &mut String, k: usize, field: &HeightField) {
    let [sx, sy] = field.half_size();
    let (rows, cols) = (field.rows(), field.cols());
    let _ = write!(
        out,
        "    <hfield name=\"terrain_hfield_{k}\" nrow=\"{cols}\" ncol=\"{rows}\" \
         size=\"{sx:?} {sy:?} {:?} {:?}\" elevation=\"",
        field.z_scale(),
        field.base_depth()
    );
    let values = field.normalized();
    // MuJoCo reads the first row of `elevation` as its last data row (y max), like an image.
    for (n, j) in (0..cols).rev().enumerate() {
        for i in 0..rows {
            if n + i > 0 {
                out.push(' ');
            }
            let v = f64::from(values[i * cols + j]);
            let _ = write!(out, "{v:?}");
        }
    }
    out.push_str("\"/>\n");
}
