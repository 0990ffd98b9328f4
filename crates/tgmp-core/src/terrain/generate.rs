//! Terrain generators for the kinds of docs/specification.md section 4.
//!
//! Every kind builds one tile in its own frame: x from 0 to `size_x` is the direction of
//! travel, y from 0 to `size_y` across; the ground where the robot starts is at z = 0. The
//! robot starts on a flat platform at `x = platform / 2` (centred in y, facing +x) and must
//! cross the goal line `x = size_x - platform / 2`. The returned terrain's single
//! [`TileInfo`](super::TileInfo) says so; [`Terrain::translated`](super::Terrain::translated)
//! and [`Terrain::grid`](super::Terrain::grid) move it with the tile.
//!
//! | kind | geometry | main parameter (default = evaluation value) |
//! |---|---|---|
//! | `flat` | one slab | `mode`: forward, backward, turn_left, turn_right |
//! | `gap` | platforms with `count` bottomless gaps `spacing` apart | `width` 0.4 m |
//! | `beam` | start and end platforms joined by a beam over a void | `width` 0.35 m |
//! | `stage` | a raised block to climb onto and off | `height` 0.3 m |
//! | `stairs_up`, `stairs_down` | straight flight of `tread`-deep steps, then a landing | `step_height` 0.13 m |
//! | `slope_up`, `slope_down` | ramp (one rotated box) between two platforms | `angle` 15 deg |
//! | `wavy_slope` | height field: ramp plus two random-phase sine waves | `angle` 10 deg |
//! | `wavy_beam` | beam of short boxes following a vertical and lateral sine | `width` 0.35 m |
//! | `irregular_gaps` | random-width gaps whose edges are jagged across lanes | `max_width` 0.4 m |
//! | `course` | flat, wavy slope up, wavy beam, irregular gaps, wavy beam down, flat | `slope_angle` 8 deg |
//!
//! Solid parts reach `depth` below the lowest top; gaps and the void around beams have no floor
//! (a ray into them misses). [`kind_params`] lists every parameter with its default, range and
//! meaning. Random choices come from `ChaCha8Rng::seed_from_u64(seed)` and geometry uses only
//! IEEE-exact arithmetic ([`super::detmath`]), so a kind, its parameters and a seed give the same
//! geometry on every machine.
//!
//! [`TRAINING_SETTINGS`] and [`EVALUATION_SETTINGS`] hold the paper's data-collection table and
//! evaluation values.

mod kinds;
mod params;

pub use params::{ParamDefault, ParamSpec, ParamValue, Params};

use params::{Resolved, num};

use super::Terrain;
use super::error::TerrainError;
use super::tile::Command;

/// Every kind [`generate`] knows, in table order.
pub const KIND_NAMES: [&str; 12] = [
    "flat",
    "gap",
    "beam",
    "stage",
    "stairs_up",
    "stairs_down",
    "slope_up",
    "slope_down",
    "wavy_slope",
    "wavy_beam",
    "irregular_gaps",
    "course",
];

/// The paper's data-collection settings: (kind, parameter, values). The `flat` kind's settings
/// are its four `mode`s ([`Command::NAMES`]).
pub const TRAINING_SETTINGS: [(&str, &str, &[f64]); 7] = [
    ("gap", "width", &[0.1, 0.2, 0.3, 0.4]),
    ("beam", "width", &[0.2, 0.3, 0.4]),
    ("stage", "height", &[0.1, 0.2, 0.3]),
    ("stairs_up", "step_height", &[0.05, 0.10, 0.15, 0.20]),
    ("stairs_down", "step_height", &[0.05, 0.10, 0.15, 0.20]),
    ("slope_up", "angle", &[5.0, 10.0, 15.0, 20.0]),
    ("slope_down", "angle", &[5.0, 10.0, 15.0, 20.0]),
];

/// The evaluation settings on 8 m x 8 m tiles: (kind, parameter, value). These are also the
/// parameters' defaults.
pub const EVALUATION_SETTINGS: [(&str, &str, f64); 7] = [
    ("gap", "width", 0.4),
    ("beam", "width", 0.35),
    ("stage", "height", 0.3),
    ("stairs_up", "step_height", 0.13),
    ("stairs_down", "step_height", 0.13),
    ("slope_up", "angle", 15.0),
    ("slope_down", "angle", 15.0),
];

/// The tile length and width of the evaluation protocol, metres.
pub const EVALUATION_TILE_SIZE: f64 = 8.0;

/// Most height-field samples a generator builds.
pub const MAX_HEIGHTFIELD_SAMPLES: usize = 4_000_000;

const SIZE_X: ParamSpec = num(
    "size_x",
    EVALUATION_TILE_SIZE,
    1.0,
    200.0,
    "tile length along x (travel), m",
);
const SIZE_Y: ParamSpec = num(
    "size_y",
    EVALUATION_TILE_SIZE,
    0.5,
    200.0,
    "tile width along y, m",
);
const DEPTH: ParamSpec = num(
    "depth",
    1.0,
    0.05,
    20.0,
    "thickness of solids below the lowest top, m",
);
const PLATFORM: ParamSpec = num(
    "platform",
    1.5,
    0.2,
    20.0,
    "length of the flat start and end platforms, m",
);

const FLAT: &[ParamSpec] = &[
    ParamSpec {
        name: "mode",
        default: ParamDefault::Choice {
            value: "forward",
            choices: &Command::NAMES,
        },
        doc: "command mode: forward, backward, turn_left or turn_right",
    },
    SIZE_X,
    SIZE_Y,
    DEPTH,
];
const GAP: &[ParamSpec] = &[
    num("width", 0.4, 0.01, 5.0, "gap width along x, m"),
    num("count", 1.0, 1.0, 100.0, "number of gaps (an integer)"),
    num("spacing", 1.5, 0.1, 50.0, "platform length between gaps, m"),
    PLATFORM,
    SIZE_X,
    SIZE_Y,
    DEPTH,
];
const BEAM: &[ParamSpec] = &[
    num("width", 0.35, 0.01, 20.0, "beam width along y, m"),
    PLATFORM,
    SIZE_X,
    SIZE_Y,
    DEPTH,
];
const STAGE: &[ParamSpec] = &[
    num("height", 0.3, 0.01, 5.0, "stage height above the ground, m"),
    num("stage_length", 2.0, 0.2, 100.0, "stage length along x, m"),
    PLATFORM,
    SIZE_X,
    SIZE_Y,
    DEPTH,
];
const STAIRS: &[ParamSpec] = &[
    num("step_height", 0.13, 0.005, 1.0, "riser height, m"),
    num("tread", 0.28, 0.05, 5.0, "tread depth along x, m"),
    num(
        "steps",
        0.0,
        0.0,
        1000.0,
        "number of risers (an integer); 0 fills the tile",
    ),
    PLATFORM,
    SIZE_X,
    SIZE_Y,
    DEPTH,
];
const SLOPE: &[ParamSpec] = &[
    num("angle", 15.0, 0.0, 80.0, "ramp inclination, degrees"),
    num("thickness", 0.5, 0.01, 10.0, "ramp slab thickness, m"),
    PLATFORM,
    SIZE_X,
    SIZE_Y,
    DEPTH,
];
const WAVY_SLOPE: &[ParamSpec] = &[
    num(
        "angle",
        10.0,
        -45.0,
        45.0,
        "mean inclination, degrees (negative descends)",
    ),
    num("amplitude", 0.05, 0.0, 2.0, "wave amplitude, m"),
    num("wavelength", 1.0, 0.1, 100.0, "wave length, m"),
    num("cell", 0.05, 0.01, 1.0, "height-field spacing, m"),
    PLATFORM,
    SIZE_X,
    SIZE_Y,
    DEPTH,
];
const WAVY_BEAM: &[ParamSpec] = &[
    num("width", 0.35, 0.01, 20.0, "beam width, m"),
    num("amplitude", 0.08, 0.0, 2.0, "vertical wave amplitude, m"),
    num("lateral", 0.1, 0.0, 5.0, "lateral wave amplitude, m"),
    num("wavelength", 2.0, 0.2, 100.0, "wave length along x, m"),
    num(
        "angle",
        0.0,
        -30.0,
        30.0,
        "mean inclination, degrees (negative descends)",
    ),
    num(
        "segment",
        0.1,
        0.02,
        5.0,
        "length of one beam box along x, m",
    ),
    num("thickness", 0.3, 0.02, 10.0, "beam thickness, m"),
    PLATFORM,
    SIZE_X,
    SIZE_Y,
    DEPTH,
];
const IRREGULAR_GAPS: &[ParamSpec] = &[
    num("min_width", 0.1, 0.01, 5.0, "narrowest gap, m"),
    num("max_width", 0.4, 0.01, 5.0, "widest gap, m"),
    num(
        "min_spacing",
        0.5,
        0.1,
        20.0,
        "shortest platform between gaps, m",
    ),
    num(
        "max_spacing",
        1.0,
        0.1,
        20.0,
        "longest platform between gaps, m",
    ),
    num(
        "lanes",
        4.0,
        1.0,
        64.0,
        "strips across y whose gap edges differ (an integer)",
    ),
    num(
        "jitter",
        0.1,
        0.0,
        2.0,
        "largest shift of a gap's edges in one lane, m",
    ),
    num(
        "height_jitter",
        0.03,
        0.0,
        1.0,
        "largest height offset of a platform, m",
    ),
    PLATFORM,
    SIZE_X,
    SIZE_Y,
    DEPTH,
];
const COURSE: &[ParamSpec] = &[
    num(
        "slope_angle",
        8.0,
        0.0,
        30.0,
        "inclination of the wavy slope and descending beam, degrees",
    ),
    num("beam_width", 0.35, 0.05, 5.0, "width of the wavy beams, m"),
    num("max_width", 0.4, 0.01, 3.0, "widest irregular gap, m"),
    num(
        "section_length",
        8.0,
        4.0,
        50.0,
        "length of each unseen section along x, m",
    ),
    num("size_y", 4.0, 1.0, 50.0, "course width along y, m"),
    DEPTH,
];

/// The documented parameters of `kind` (defaults, ranges, meaning), or `None` for an unknown
/// kind.
pub fn kind_params(kind: &str) -> Option<&'static [ParamSpec]> {
    Some(match kind {
        "flat" => FLAT,
        "gap" => GAP,
        "beam" => BEAM,
        "stage" => STAGE,
        "stairs_up" | "stairs_down" => STAIRS,
        "slope_up" | "slope_down" => SLOPE,
        "wavy_slope" => WAVY_SLOPE,
        "wavy_beam" => WAVY_BEAM,
        "irregular_gaps" => IRREGULAR_GAPS,
        "course" => COURSE,
        _ => return None,
    })
}

/// Generates a tile of `kind` (see the module docs); [`Terrain::generate`] calls this.
///
/// # Errors
/// [`TerrainError::UnknownKind`], [`TerrainError::UnknownParameter`],
/// [`TerrainError::ParameterType`], [`TerrainError::ParameterOutOfRange`],
/// [`TerrainError::DoesNotFit`] or [`TerrainError::TooManySamples`].
pub fn generate(kind: &str, params: &Params, seed: u64) -> Result<Terrain, TerrainError> {
    let Some(name) = KIND_NAMES.iter().copied().find(|k| *k == kind) else {
        return Err(TerrainError::UnknownKind(kind.to_owned()));
    };
    let specs = kind_params(name).ok_or_else(|| TerrainError::UnknownKind(kind.to_owned()))?;
    let p = Resolved::check(name, specs, params)?;
    kinds::build(&p, seed)
}
