//! The shared layout as module constants: sizes, joint names, the default pose, the actor-frame
//! terms and the privileged-term table, read by the training code instead of retyping them.

use pyo3::prelude::*;

use tgmp_core::kuavo;
use tgmp_core::obs::{
    ACTOR_FRAME_DIM, COMMAND_DIM, DEFAULT_HEIGHT_SCAN_CLIP, DEFAULT_OBS_CLIP, EXPERT_STATE_DIM,
    FRAME_TERMS, GAIT_CLOCK_DIM, HISTORY_DIM, HISTORY_LEN, NUM_ACTIONS, NUM_END_EFFECTORS,
    NUM_MOTORS, PRIVILEGED_CLIP, PRIVILEGED_DIM, PRIVILEGED_TERMS, PROPRIO_DIM, SCAN_LEN, SCAN_NX,
    SCAN_NY,
};

/// Adds the layout constants to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("NUM_ACTIONS", NUM_ACTIONS)?;
    m.add("NUM_MOTORS", NUM_MOTORS)?;
    m.add("ACTOR_FRAME_DIM", ACTOR_FRAME_DIM)?;
    m.add("FRAME_TERMS", FRAME_TERMS.to_vec())?;
    m.add("HISTORY_LEN", HISTORY_LEN)?;
    m.add("HISTORY_DIM", HISTORY_DIM)?;
    m.add("COMMAND_DIM", COMMAND_DIM)?;
    m.add("GAIT_CLOCK_DIM", GAIT_CLOCK_DIM)?;
    m.add("PROPRIO_DIM", PROPRIO_DIM)?;
    m.add("SCAN_SHAPE", (SCAN_NX, SCAN_NY))?;
    m.add("SCAN_LEN", SCAN_LEN)?;
    m.add("NUM_END_EFFECTORS", NUM_END_EFFECTORS)?;
    m.add("EXPERT_STATE_DIM", EXPERT_STATE_DIM)?;
    m.add("OBS_CLIP", DEFAULT_OBS_CLIP)?;
    m.add(
        "HEIGHT_SCAN_CLIP",
        (DEFAULT_HEIGHT_SCAN_CLIP[0], DEFAULT_HEIGHT_SCAN_CLIP[1]),
    )?;
    m.add("POLICY_JOINTS", kuavo::POLICY_JOINTS.to_vec())?;
    m.add("HEAD_JOINTS", kuavo::HEAD_JOINTS.to_vec())?;
    m.add("BASE_LINK", kuavo::BASE_LINK)?;
    m.add("FOOT_LINKS", kuavo::FOOT_LINKS.to_vec())?;
    m.add("HAND_LINKS", kuavo::HAND_LINKS.to_vec())?;
    m.add("SOLE_CENTER", kuavo::SOLE_CENTER.to_vec())?;
    m.add("DEFAULT_Q0", kuavo::DEFAULT_Q0.to_vec())?;
    m.add("DEFAULT_BASE_HEIGHT", kuavo::DEFAULT_BASE_HEIGHT)?;
    m.add("DEFAULT_HEAD_PITCH", kuavo::DEFAULT_HEAD_PITCH)?;
    let terms: Vec<(&str, usize, f64, &str)> = PRIVILEGED_TERMS
        .iter()
        .map(|t| (t.name, t.size, t.scale, t.unit))
        .collect();
    m.add("PRIVILEGED_TERMS", terms)?;
    m.add("PRIVILEGED_DIM", PRIVILEGED_DIM)?;
    m.add("PRIVILEGED_CLIP", PRIVILEGED_CLIP)?;
    Ok(())
}
