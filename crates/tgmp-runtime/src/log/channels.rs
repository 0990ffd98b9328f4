//! The MCAP channels of a runtime log: one per service (topics named after the services), plus
//! the per-tick policy record and the transition events. Every channel is JSON with a JSON
//! Schema, which Foxglove shows without ROS; the elevation map uses `foxglove.Grid`.

/// Topic of the per-tick record (tick time, mode, policy inputs and output).
pub const TICK_TOPIC: &str = "tgmp/runtime/tick";
/// Topic of the transition events.
pub const EVENTS_TOPIC: &str = "tgmp/runtime/events";
/// MCAP metadata record that holds the run's resolved config and the policy contract.
pub const RUN_METADATA: &str = "tgmp.run";

/// One logged channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelSpec {
    /// Schema name.
    pub schema_name: &'static str,
    /// JSON Schema text.
    pub schema: &'static str,
}

macro_rules! array_of_numbers {
    () => {
        r#"{"type":"array","items":{"type":["number","string"]}}"#
    };
}

/// `tgmp.RobotState`.
pub const STATE: ChannelSpec = ChannelSpec {
    schema_name: "tgmp.RobotState",
    schema: concat!(
        r#"{"type":"object","properties":{"time_ns":{"type":"integer"},"sequence":{"type":"integer"},"#,
        r#""q":"#,
        array_of_numbers!(),
        r#","qdot":"#,
        array_of_numbers!(),
        r#","tau":"#,
        array_of_numbers!(),
        r#","base_quat":"#,
        array_of_numbers!(),
        r#","gyro":"#,
        array_of_numbers!(),
        r#","accel":"#,
        array_of_numbers!(),
        r#","has_base_estimate":{"type":"integer"},"base_pos":"#,
        array_of_numbers!(),
        r#","base_lin_vel":"#,
        array_of_numbers!(),
        "}}"
    ),
};

/// `tgmp.RobotCommand`.
pub const COMMAND: ChannelSpec = ChannelSpec {
    schema_name: "tgmp.RobotCommand",
    schema: concat!(
        r#"{"type":"object","properties":{"time_ns":{"type":"integer"},"sequence":{"type":"integer"},"#,
        r#""q_target":"#,
        array_of_numbers!(),
        r#","qdot_target":"#,
        array_of_numbers!(),
        r#","kp":"#,
        array_of_numbers!(),
        r#","kd":"#,
        array_of_numbers!(),
        r#","tau_ff":"#,
        array_of_numbers!(),
        r#","mode":{"type":"integer"}}}"#
    ),
};

/// `tgmp.OperatorCommand`.
pub const OPERATOR: ChannelSpec = ChannelSpec {
    schema_name: "tgmp.OperatorCommand",
    schema: concat!(
        r#"{"type":"object","properties":{"time_ns":{"type":"integer"},"sequence":{"type":"integer"},"#,
        r#""velocity":"#,
        array_of_numbers!(),
        r#","request":{"type":"integer"}}}"#
    ),
};

/// `tgmp.RuntimeStatus`.
pub const STATUS: ChannelSpec = ChannelSpec {
    schema_name: "tgmp.RuntimeStatus",
    schema: concat!(
        r#"{"type":"object","properties":{"time_ns":{"type":"integer"},"sequence":{"type":"integer"},"#,
        r#""tick":{"type":"integer"},"mode":{"type":"integer"},"mode_name":{"type":"string"},"#,
        r#""previous_mode":{"type":"integer"},"active_faults":{"type":"integer"},"#,
        r#""active_fault_names":{"type":"array","items":{"type":"string"}},"seen_faults":{"type":"integer"},"#,
        r#""seen_fault_names":{"type":"array","items":{"type":"string"}},"last_reason":{"type":"integer"},"#,
        r#""transitions":{"type":"integer"},"clamped_targets":{"type":"integer"},"clamped_torques":{"type":"integer"},"#,
        r#""deadline_misses":{"type":"integer"},"log_drops":{"type":"integer"},"last_tick_ns":{"type":"integer"},"#,
        r#""max_tick_ns":{"type":"integer"}}}"#
    ),
};

/// `tgmp.Tick`.
pub const TICK: ChannelSpec = ChannelSpec {
    schema_name: "tgmp.Tick",
    schema: concat!(
        r#"{"type":"object","properties":{"time_ns":{"type":"integer"},"dt_s":{"type":["number","string"]},"#,
        r#""tick":{"type":"integer"},"mode":{"type":"integer"},"policy_ran":{"type":"boolean"},"#,
        r#""proprio":"#,
        array_of_numbers!(),
        r#","height_scan":"#,
        array_of_numbers!(),
        r#","action":"#,
        array_of_numbers!(),
        "}}"
    ),
};

/// `tgmp.Transition`.
pub const EVENT: ChannelSpec = ChannelSpec {
    schema_name: "tgmp.Transition",
    schema: concat!(
        r#"{"type":"object","properties":{"time_ns":{"type":"integer"},"from":{"type":"string"},"#,
        r#""to":{"type":"string"},"reason":{"type":"string"},"reason_code":{"type":"integer"},"#,
        r#""faults":{"type":"integer"},"fault_names":{"type":"array","items":{"type":"string"}}}}"#
    ),
};

/// The `timestamp`, `frame_id` and `pose` properties shared by the foxglove schemas below.
macro_rules! stamped_pose {
    () => {
        concat!(
            r#""timestamp":{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0}}},"#,
            r#""frame_id":{"type":"string"},"#,
            r#""pose":{"type":"object","properties":{"position":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"#,
            r#""orientation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}},"#,
        )
    };
}

/// The packed-field description and base64 `data` that close the foxglove schemas below.
macro_rules! fields_and_data {
    () => {
        concat!(
            r#""fields":{"type":"array","items":{"type":"object","properties":{"name":{"type":"string"},"offset":{"type":"integer","minimum":0},"type":{"type":"integer"}}}},"#,
            r#""data":{"type":"string","contentEncoding":"base64"}}}"#
        )
    };
}

/// `foxglove.Grid` (the fields the elevation map uses).
pub const GRID: ChannelSpec = ChannelSpec {
    schema_name: "foxglove.Grid",
    schema: concat!(
        r#"{"title":"foxglove.Grid","type":"object","properties":{"#,
        stamped_pose!(),
        r#""column_count":{"type":"integer","minimum":0},"#,
        r#""cell_size":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"}}},"#,
        r#""row_stride":{"type":"integer","minimum":0},"cell_stride":{"type":"integer","minimum":0},"#,
        fields_and_data!()
    ),
};

/// `foxglove.PointCloud` (a LiDAR frame: float32 x, y, z in the sensor frame, with its pose).
pub const POINT_CLOUD: ChannelSpec = ChannelSpec {
    schema_name: "foxglove.PointCloud",
    schema: concat!(
        r#"{"title":"foxglove.PointCloud","type":"object","properties":{"#,
        stamped_pose!(),
        r#""point_stride":{"type":"integer","minimum":0},"#,
        fields_and_data!()
    ),
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_schema_is_valid_json() {
        for spec in [
            STATE,
            COMMAND,
            OPERATOR,
            STATUS,
            TICK,
            EVENT,
            GRID,
            POINT_CLOUD,
        ] {
            let v: serde_json::Value = serde_json::from_str(spec.schema)
                .unwrap_or_else(|e| panic!("{}: {e}", spec.schema_name));
            assert_eq!(v["type"], "object", "{}", spec.schema_name);
        }
    }
}
