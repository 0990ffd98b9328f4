//! The tile builders, one function per kind.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::MAX_HEIGHTFIELD_SAMPLES;
use super::params::Resolved;
use crate::terrain::detmath;
use crate::terrain::error::TerrainError;
use crate::terrain::tile::{Command, TileInfo};
use crate::terrain::{HeightField, Params, Terrain, TerrainBox};

/// Overlap added at both ends of each wavy-beam box along its axis, metres, so consecutive
/// boxes leave no notch in the top surface where the beam bends.
const SEGMENT_OVERLAP: f64 = 0.005;

/// Builds the tile for the checked parameters `p`.
pub(super) fn build(p: &Resolved<'_>, seed: u64) -> Result<Terrain, TerrainError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    match p.kind() {
        "flat" => flat(p),
        "gap" => gap(p),
        "beam" => beam(p),
        "stage" => stage(p),
        "stairs_up" => stairs(p, 1.0),
        "stairs_down" => stairs(p, -1.0),
        "slope_up" => slope(p, 1.0),
        "slope_down" => slope(p, -1.0),
        "wavy_slope" => wavy_slope(p, &mut rng),
        "wavy_beam" => wavy_beam(p, &mut rng),
        "irregular_gaps" => irregular_gaps(p, &mut rng),
        _ => course(p, &mut rng),
    }
}

/// An axis-aligned box over `[x0, x1] x [y0, y1]` with top `top` and bottom `bottom`.
fn slab(
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    bottom: f64,
    top: f64,
) -> Result<TerrainBox, TerrainError> {
    TerrainBox::from_min_max([x0, y0, bottom], [x1, y1, top])
}

/// The start/goal of a tile crossed along +x from `x = platform / 2` to `size_x - platform / 2`.
fn forward_info(p: &Resolved<'_>, platform: f64, start_z: f64, goal_z: f64) -> TileInfo {
    let (sx, sy) = (p.num("size_x"), p.num("size_y"));
    TileInfo {
        kind: p.kind(),
        command: Command::Forward,
        origin: [0.0, 0.0],
        size: [sx, sy],
        start: [0.5 * platform, 0.5 * sy, start_z],
        heading: 0.0,
        goal: [sx - 0.5 * platform, 0.5 * sy, goal_z],
        goal_direction: [1.0, 0.0],
    }
}

fn finish(
    boxes: Vec<TerrainBox>,
    fields: Vec<HeightField>,
    info: TileInfo,
) -> Result<Terrain, TerrainError> {
    Terrain::with_tiles(boxes, fields, vec![info])
}

/// The integer parameter `name`.
fn integer(p: &Resolved<'_>, name: &'static str) -> Result<usize, TerrainError> {
    let v = p.num(name);
    if v.fract() != 0.0 {
        return Err(TerrainError::ParameterType {
            kind: p.kind(),
            name,
            expected: format!("an integer, got {v}"),
        });
    }
    Ok(v as usize)
}

/// Checks that `needed` metres fit in `available`.
fn fits(
    p: &Resolved<'_>,
    what: &'static str,
    needed: f64,
    available: f64,
) -> Result<(), TerrainError> {
    if needed > available + 1e-9 {
        return Err(TerrainError::DoesNotFit {
            kind: p.kind(),
            what,
            needed,
            available,
        });
    }
    Ok(())
}

fn flat(p: &Resolved<'_>) -> Result<Terrain, TerrainError> {
    let (sx, sy, depth) = (p.num("size_x"), p.num("size_y"), p.num("depth"));
    let command = Command::from_name(p.text("mode")).unwrap_or_default();
    let margin = 0.1 * sx;
    let centre = [0.5 * sx, 0.5 * sy, 0.0];
    let (start, heading, goal) = match command {
        Command::Forward => ([margin, 0.5 * sy, 0.0], 0.0, [sx - margin, 0.5 * sy, 0.0]),
        // Facing -x, walking backwards towards +x.
        Command::Backward => (
            [margin, 0.5 * sy, 0.0],
            std::f64::consts::PI,
            [sx - margin, 0.5 * sy, 0.0],
        ),
        Command::TurnLeft | Command::TurnRight => (centre, 0.0, centre),
    };
    let info = TileInfo {
        kind: p.kind(),
        command,
        origin: [0.0, 0.0],
        size: [sx, sy],
        start,
        heading,
        goal,
        goal_direction: [1.0, 0.0],
    };
    finish(vec![slab(0.0, sx, 0.0, sy, -depth, 0.0)?], Vec::new(), info)
}

fn gap(p: &Resolved<'_>) -> Result<Terrain, TerrainError> {
    let (sx, sy, depth, platform) = (
        p.num("size_x"),
        p.num("size_y"),
        p.num("depth"),
        p.num("platform"),
    );
    let (width, spacing) = (p.num("width"), p.num("spacing"));
    let count = integer(p, "count")?;
    let total = count as f64 * width + (count - 1) as f64 * spacing;
    fits(p, "the gaps", total, sx - 2.0 * platform)?;
    let mut boxes = Vec::with_capacity(count + 1);
    let mut x = 0.5 * (sx - total);
    boxes.push(slab(0.0, x, 0.0, sy, -depth, 0.0)?);
    for k in 0..count {
        let next = x + width;
        let end = if k + 1 == count { sx } else { next + spacing };
        boxes.push(slab(next, end, 0.0, sy, -depth, 0.0)?);
        x = end;
    }
    finish(boxes, Vec::new(), forward_info(p, platform, 0.0, 0.0))
}

fn beam(p: &Resolved<'_>) -> Result<Terrain, TerrainError> {
    let (sx, sy, depth, platform) = (
        p.num("size_x"),
        p.num("size_y"),
        p.num("depth"),
        p.num("platform"),
    );
    let width = p.num("width");
    fits(p, "the beam", width, sy)?;
    fits(p, "the platforms", 2.0 * platform + 0.1, sx)?;
    let (y0, y1) = (0.5 * (sy - width), 0.5 * (sy + width));
    let boxes = vec![
        slab(0.0, platform, 0.0, sy, -depth, 0.0)?,
        slab(platform, sx - platform, y0, y1, -depth, 0.0)?,
        slab(sx - platform, sx, 0.0, sy, -depth, 0.0)?,
    ];
    finish(boxes, Vec::new(), forward_info(p, platform, 0.0, 0.0))
}

fn stage(p: &Resolved<'_>) -> Result<Terrain, TerrainError> {
    let (sx, sy, depth, platform) = (
        p.num("size_x"),
        p.num("size_y"),
        p.num("depth"),
        p.num("platform"),
    );
    let (height, length) = (p.num("height"), p.num("stage_length"));
    fits(p, "the stage", length, sx - 2.0 * platform)?;
    let (x0, x1) = (0.5 * (sx - length), 0.5 * (sx + length));
    let boxes = vec![
        slab(0.0, x0, 0.0, sy, -depth, 0.0)?,
        slab(x0, x1, 0.0, sy, -depth, height)?,
        slab(x1, sx, 0.0, sy, -depth, 0.0)?,
    ];
    finish(boxes, Vec::new(), forward_info(p, platform, 0.0, 0.0))
}

/// Stairs: `direction` +1 climbs, -1 descends.
fn stairs(p: &Resolved<'_>, direction: f64) -> Result<Terrain, TerrainError> {
    let (sx, sy, depth, platform) = (
        p.num("size_x"),
        p.num("size_y"),
        p.num("depth"),
        p.num("platform"),
    );
    let (rise, tread) = (p.num("step_height"), p.num("tread"));
    let available = sx - 2.0 * platform;
    fits(p, "one tread", tread, available)?;
    let steps = match integer(p, "steps")? {
        // Risers: n - 1 treads between the start platform and the landing.
        0 => (available / tread + 1e-9).floor() as usize + 1,
        n => n,
    };
    fits(p, "the treads", (steps - 1) as f64 * tread, available)?;
    let lowest = if direction > 0.0 {
        0.0
    } else {
        -(steps as f64) * rise
    };
    let bottom = lowest - depth;
    let mut boxes = Vec::with_capacity(steps + 1);
    boxes.push(slab(0.0, platform, 0.0, sy, bottom, 0.0)?);
    for k in 1..steps {
        let x0 = platform + (k - 1) as f64 * tread;
        boxes.push(slab(
            x0,
            x0 + tread,
            0.0,
            sy,
            bottom,
            direction * k as f64 * rise,
        )?);
    }
    let landing_x = platform + (steps - 1) as f64 * tread;
    let top = direction * steps as f64 * rise;
    boxes.push(slab(landing_x, sx, 0.0, sy, bottom, top)?);
    finish(boxes, Vec::new(), forward_info(p, platform, 0.0, top))
}

/// A box whose top face's centre line runs from `a` to `b` (its x axis), `width` wide across a
/// horizontal y axis, `thickness` deep below; `overlap` lengthens it at both ends.
fn box_along(
    a: Vector3<f64>,
    b: Vector3<f64>,
    width: f64,
    thickness: f64,
    overlap: f64,
) -> Result<TerrainBox, TerrainError> {
    let d = b - a;
    let length = d.norm();
    let u = d / length;
    let horizontal = (u.x * u.x + u.y * u.y).sqrt();
    let v = Vector3::new(-u.y / horizontal, u.x / horizontal, 0.0);
    let w = u.cross(&v);
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        Matrix3::from_columns(&[u, v, w]),
    ));
    let centre = 0.5 * (a + b) - 0.5 * thickness * w;
    let q = rotation.quaternion();
    TerrainBox::new(
        centre.into(),
        [0.5 * length + overlap, 0.5 * width, 0.5 * thickness],
        [q.w, q.i, q.j, q.k],
    )
}

/// Slopes: `direction` +1 climbs, -1 descends.
fn slope(p: &Resolved<'_>, direction: f64) -> Result<Terrain, TerrainError> {
    let (sx, sy, depth, platform) = (
        p.num("size_x"),
        p.num("size_y"),
        p.num("depth"),
        p.num("platform"),
    );
    let (angle, thickness) = (p.num("angle"), p.num("thickness"));
    let run = sx - 2.0 * platform;
    fits(p, "the ramp", 0.1, run)?;
    let rise = direction * run * detmath::tan(detmath::to_radians(angle));
    let lowest = rise.min(0.0);
    let bottom = lowest - depth;
    let mut boxes = vec![slab(0.0, platform, 0.0, sy, bottom, 0.0)?];
    if angle > 0.0 {
        let half_y = 0.5 * sy;
        boxes.push(box_along(
            Vector3::new(platform, half_y, 0.0),
            Vector3::new(sx - platform, half_y, rise),
            sy,
            thickness.min(depth),
            0.0,
        )?);
    } else {
        boxes.push(slab(platform, sx - platform, 0.0, sy, bottom, 0.0)?);
    }
    boxes.push(slab(sx - platform, sx, 0.0, sy, bottom, rise)?);
    finish(boxes, Vec::new(), forward_info(p, platform, 0.0, rise))
}

/// A uniform phase in [0, 2π).
fn phase(rng: &mut ChaCha8Rng) -> f64 {
    std::f64::consts::TAU * rng.random::<f64>()
}

/// 0 on the platforms, rising as a half sine over the run in between: fades waves in and out.
fn envelope(x: f64, platform: f64, run: f64) -> f64 {
    let t = ((x - platform) / run).clamp(0.0, 1.0);
    detmath::sin(std::f64::consts::PI * t)
}

fn wavy_slope(p: &Resolved<'_>, rng: &mut ChaCha8Rng) -> Result<Terrain, TerrainError> {
    let (sx, sy, depth, platform) = (
        p.num("size_x"),
        p.num("size_y"),
        p.num("depth"),
        p.num("platform"),
    );
    let (angle, amplitude, wavelength, cell) = (
        p.num("angle"),
        p.num("amplitude"),
        p.num("wavelength"),
        p.num("cell"),
    );
    let run = sx - 2.0 * platform;
    fits(p, "the slope", 0.1, run)?;
    let rows = (sx / cell + 1e-9).floor() as usize + 1;
    let cols = (sy / cell + 1e-9).floor() as usize + 1;
    if rows.saturating_mul(cols) > MAX_HEIGHTFIELD_SAMPLES {
        return Err(TerrainError::TooManySamples {
            kind: p.kind(),
            samples: rows.saturating_mul(cols),
            max: MAX_HEIGHTFIELD_SAMPLES,
        });
    }
    let slope = detmath::tan(detmath::to_radians(angle));
    let (phase_x, phase_d) = (phase(rng), phase(rng));
    // Direction of the second wave: within 45 degrees of the x axis.
    let theta = (rng.random::<f64>() - 0.5) * std::f64::consts::FRAC_PI_2;
    let (sin_t, cos_t) = detmath::sin_cos(theta);
    let k = std::f64::consts::TAU / wavelength;
    let height = |x: f64, y: f64| {
        let ramp = slope * (x - platform).clamp(0.0, run);
        let wave = 0.5 * detmath::sin(k * x + phase_x)
            + 0.5 * detmath::sin(k * (x * cos_t + y * sin_t) + phase_d);
        ramp + amplitude * envelope(x, platform, run) * wave
    };
    let mut heights = Vec::with_capacity(rows * cols);
    for i in 0..rows {
        for j in 0..cols {
            heights.push(height(i as f64 * cell, j as f64 * cell));
        }
    }
    let field = HeightField::new(&heights, rows, cols, cell, [0.0, 0.0], depth)?;
    let start_x = 0.5 * platform;
    let goal_x = sx - 0.5 * platform;
    let start_z = field.surface_z(start_x, 0.5 * sy).unwrap_or(0.0);
    let goal_z = field.surface_z(goal_x, 0.5 * sy).unwrap_or(slope * run);
    let mut info = forward_info(p, platform, start_z, goal_z);
    // The field covers whole cells only.
    info.size = [(rows - 1) as f64 * cell, (cols - 1) as f64 * cell];
    finish(Vec::new(), vec![field], info)
}

fn wavy_beam(p: &Resolved<'_>, rng: &mut ChaCha8Rng) -> Result<Terrain, TerrainError> {
    let (sx, sy, depth, platform) = (
        p.num("size_x"),
        p.num("size_y"),
        p.num("depth"),
        p.num("platform"),
    );
    let (width, amplitude, lateral, wavelength) = (
        p.num("width"),
        p.num("amplitude"),
        p.num("lateral"),
        p.num("wavelength"),
    );
    let (angle, segment, thickness) = (p.num("angle"), p.num("segment"), p.num("thickness"));
    let run = sx - 2.0 * platform;
    fits(p, "the beam", segment, run)?;
    fits(p, "the beam and its sway", width + 2.0 * lateral, sy)?;
    let slope = detmath::tan(detmath::to_radians(angle));
    let (phase_z, phase_y) = (phase(rng), phase(rng));
    let k = std::f64::consts::TAU / wavelength;
    let rise = slope * run;
    let point = |x: f64| {
        let env = envelope(x, platform, run);
        Vector3::new(
            x,
            0.5 * sy + lateral * env * detmath::sin(k * x + phase_y),
            slope * (x - platform) + amplitude * env * detmath::sin(k * x + phase_z),
        )
    };
    let n = (run / segment).ceil() as usize;
    let step = run / n as f64;
    let lowest = (0..=n)
        .map(|s| point(platform + s as f64 * step).z)
        .fold(0.0_f64, f64::min)
        .min(rise);
    let bottom = lowest - thickness.max(depth);
    let mut boxes = Vec::with_capacity(n + 2);
    boxes.push(slab(0.0, platform, 0.0, sy, bottom, 0.0)?);
    for s in 0..n {
        let a = point(platform + s as f64 * step);
        let b = point(platform + (s + 1) as f64 * step);
        boxes.push(box_along(a, b, width, thickness, SEGMENT_OVERLAP)?);
    }
    boxes.push(slab(sx - platform, sx, 0.0, sy, bottom, rise)?);
    finish(boxes, Vec::new(), forward_info(p, platform, 0.0, rise))
}

fn irregular_gaps(p: &Resolved<'_>, rng: &mut ChaCha8Rng) -> Result<Terrain, TerrainError> {
    let (sx, sy, depth, platform) = (
        p.num("size_x"),
        p.num("size_y"),
        p.num("depth"),
        p.num("platform"),
    );
    let (w_lo, w_hi) = (p.num("min_width"), p.num("max_width"));
    let (s_lo, s_hi) = (p.num("min_spacing"), p.num("max_spacing"));
    let (jitter, height_jitter) = (p.num("jitter"), p.num("height_jitter"));
    let lanes = integer(p, "lanes")?;
    for (low, low_value, high, high_value) in [
        ("min_width", w_lo, "max_width", w_hi),
        ("min_spacing", s_lo, "max_spacing", s_hi),
    ] {
        if low_value > high_value {
            return Err(TerrainError::ParameterOrder {
                kind: p.kind(),
                low,
                low_value,
                high,
                high_value,
            });
        }
    }
    // The gap sequence: (start, width) along x, leaving a jitter margin before the landing.
    let end = sx - platform - jitter;
    let mut gaps = Vec::new();
    let mut x = platform + jitter;
    loop {
        let width = w_lo + (w_hi - w_lo) * rng.random::<f64>();
        if x + width > end {
            break;
        }
        gaps.push((x, width));
        x += width + s_lo + (s_hi - s_lo) * rng.random::<f64>();
    }
    fits(p, "one gap", w_lo + 2.0 * jitter, sx - 2.0 * platform)?;
    if gaps.is_empty() {
        return Err(TerrainError::DoesNotFit {
            kind: p.kind(),
            what: "one gap",
            needed: w_hi + 2.0 * jitter,
            available: sx - 2.0 * platform,
        });
    }
    let tops: Vec<f64> = (0..gaps.len().saturating_sub(1))
        .map(|_| height_jitter * (2.0 * rng.random::<f64>() - 1.0))
        .collect();
    let lowest = tops.iter().copied().fold(0.0_f64, f64::min);
    let bottom = lowest - depth;
    let lane_width = sy / lanes as f64;
    let mut boxes = Vec::with_capacity(lanes * (gaps.len() + 1));
    for lane in 0..lanes {
        let (y0, y1) = (lane as f64 * lane_width, (lane + 1) as f64 * lane_width);
        let mut from = 0.0;
        for (g, &(start, width)) in gaps.iter().enumerate() {
            let shift = jitter * (2.0 * rng.random::<f64>() - 1.0);
            let top = if g == 0 { 0.0 } else { tops[g - 1] };
            boxes.push(slab(from, start + shift, y0, y1, bottom, top)?);
            from = start + shift + width;
        }
        boxes.push(slab(from, sx, y0, y1, bottom, 0.0)?);
    }
    finish(boxes, Vec::new(), forward_info(p, platform, 0.0, 0.0))
}

fn course(p: &Resolved<'_>, rng: &mut ChaCha8Rng) -> Result<Terrain, TerrainError> {
    let (sy, depth) = (p.num("size_y"), p.num("depth"));
    let (angle, beam_width, max_width, length) = (
        p.num("slope_angle"),
        p.num("beam_width"),
        p.num("max_width"),
        p.num("section_length"),
    );
    let common = |kind_length: f64| {
        Params::new()
            .with("size_x", kind_length)
            .with("size_y", sy)
            .with("depth", depth)
    };
    let sections: [(&str, Params); 6] = [
        ("flat", common(2.0)),
        ("wavy_slope", common(length).with("angle", angle)),
        ("wavy_beam", common(length).with("width", beam_width)),
        (
            "irregular_gaps",
            common(length)
                .with("max_width", max_width)
                .with("min_width", max_width.min(0.1)),
        ),
        (
            "wavy_beam",
            common(length)
                .with("width", beam_width)
                .with("angle", -angle),
        ),
        ("flat", common(2.0)),
    ];
    let mut parts = Vec::with_capacity(sections.len());
    let mut offset = [0.0, 0.0, 0.0];
    for (kind, params) in &sections {
        let section = super::generate(kind, params, rng.random::<u64>())?;
        let info = &section.tiles()[0];
        let next = [
            offset[0] + info.size[0],
            0.0,
            // Flat sections end where they start; the others report their goal height.
            offset[2]
                + if *kind == "flat" {
                    0.0
                } else {
                    info.goal[2] - info.start[2]
                },
        ];
        parts.push((section, offset));
        offset = next;
    }
    let refs: Vec<(&Terrain, [f64; 3])> = parts.iter().map(|(t, o)| (t, *o)).collect();
    let joined = Terrain::union(&refs)?;
    let info = TileInfo {
        kind: p.kind(),
        command: Command::Forward,
        origin: [0.0, 0.0],
        size: [offset[0], sy],
        start: [1.0, 0.5 * sy, 0.0],
        heading: 0.0,
        goal: [offset[0] - 1.0, 0.5 * sy, offset[2]],
        goal_direction: [1.0, 0.0],
    };
    Terrain::with_tiles(
        joined.boxes().to_vec(),
        joined.heightfields().to_vec(),
        vec![info],
    )
}
