//! The ROS 2 message definitions (`ros2msg`) of the recorded messages.
//!
//! Each message is recorded as CDR (little endian): a 4-byte encapsulation
//! header, then the fields in order, each aligned to its own size from the
//! start of the data. Every message of `vm-msgs` is `#[repr(C)]` with only
//! `u32`, `u64` and `f64` fields and no implicit padding (their size
//! assertions say so), so its CDR is its bytes as they are in memory. The
//! definitions below name those fields in order; a test checks each
//! field's offset against the struct's.

macro_rules! def {
    ($($part:expr),* $(,)?) => { concat!($($part),*) };
}

macro_rules! header {
    () => {
        "MSG: visuomotor_msgs/MsgHeader\n\
         uint64 seq\n\
         uint64 stamp_ns\n\
         uint64 input_ns\n\
         uint64 run_id\n\
         uint32 sender\n\
         uint32 protocol\n"
    };
}

macro_rules! trace {
    () => {
        "MSG: visuomotor_msgs/Trace\n\
         uint64 state_sent_ns\n\
         uint64[3] camera_in_ns\n\
         uint64[3] camera_sent_ns\n\
         uint64[3] camera_exec_ns\n\
         uint64 tracker_in_ns\n\
         uint64 tracker_sent_ns\n\
         uint64 tracker_exec_ns\n\
         uint64 controller_in_ns\n\
         uint64 controller_sent_ns\n\
         uint64 controller_exec_ns\n\
         uint64 command_in_ns\n\
         uint64 servo_exec_ns\n"
    };
}

macro_rules! sep {
    () => {
        "================================================================================\n"
    };
}

/// `JointState`.
pub const JOINT_STATE: &str = def!(
    "# The arm's state at one tick (servo_sim).\n",
    "visuomotor_msgs/MsgHeader header\n",
    "float64[8] joint_rad\n",
    "float64[8] joint_velocity_radps\n",
    "float64[8] clearance_m\n",
    "float64[3] goal_m\n",
    "uint32 n_joints\n",
    "uint32 collision\n",
    "uint64 rejected_commands\n",
    "uint64 deadline_misses\n",
    "uint64 goal_id\n",
    sep!(),
    header!(),
);

/// `Observation`.
pub const OBSERVATION: &str = def!(
    "# What the tracker found in one tick's frames.\n",
    "visuomotor_msgs/MsgHeader header\n",
    "visuomotor_msgs/Trace trace\n",
    "visuomotor_msgs/MarkerSighting[3] end_effector\n",
    "visuomotor_msgs/MarkerSighting[3] target\n",
    "uint32[3] stale\n",
    "uint32 reserved\n",
    sep!(),
    header!(),
    sep!(),
    trace!(),
    sep!(),
    "MSG: visuomotor_msgs/MarkerSighting\n",
    "float64[2] uv_px\n",
    "uint32 seen\n",
    "uint32 partial\n",
);

/// `JointCommand`.
pub const JOINT_COMMAND: &str = def!(
    "# The controller's command for one tick.\n",
    "visuomotor_msgs/MsgHeader header\n",
    "visuomotor_msgs/Trace trace\n",
    "float64[8] joint_rad\n",
    "uint32 n_joints\n",
    "uint32 map\n",
    sep!(),
    header!(),
    sep!(),
    trace!(),
);

/// `ControllerStatus`.
pub const CONTROLLER_STATUS: &str = def!(
    "# The controller's state each tick (state, map and hold are codes: see vm_msgs).\n",
    "visuomotor_msgs/MsgHeader header\n",
    "float64 error_px\n",
    "float64 last_plan_ms\n",
    "float64 changeover_jump_rad\n",
    "uint64 map_switches\n",
    "uint64 learn_moves\n",
    "uint64 learn_target\n",
    "uint64 joint_state_seq\n",
    "uint64 routes_taken\n",
    "uint32 state\n",
    "uint32 map\n",
    "uint32 hold\n",
    "uint32 stale_cameras\n",
    "uint32 frames_wanted\n",
    "uint32 reserved\n",
    sep!(),
    header!(),
);

/// `SceneGoal`.
pub const SCENE_GOAL: &str = def!(
    "# A new goal: where the target marker stands, world m.\n",
    "visuomotor_msgs/MsgHeader header\n",
    "float64[3] goal_m\n",
    "uint64 goal_id\n",
    sep!(),
    header!(),
);

/// `CycleReport`.
pub const CYCLE_REPORT: &str = def!(
    "# One finished cycle: its stamps and the ground truth (servo_sim).\n",
    "visuomotor_msgs/MsgHeader header\n",
    "visuomotor_msgs/Trace trace\n",
    "float64[8] joint_rad\n",
    "float64[8] command_rad\n",
    "float64 min_clearance_m\n",
    "float64[3] goal_m\n",
    "uint64 goal_id\n",
    "uint64 rejected_commands\n",
    "uint64 deadline_misses\n",
    "uint32 collision\n",
    "uint32 missed\n",
    "uint32 n_joints\n",
    "uint32 map\n",
    "uint64 tick_late_ns\n",
    "uint32 late_command_age\n",
    "uint32 reserved\n",
    sep!(),
    header!(),
    sep!(),
    trace!(),
);

/// `TrackerReport`.
pub const TRACKER_REPORT: &str = def!(
    "# The tracker's error against ground truth, px (end effector, then target, per camera).\n",
    "visuomotor_msgs/MsgHeader header\n",
    "float64[6] error_px\n",
    "uint32 partial\n",
    "uint32 stale_mask\n",
    "# ns each camera spent rendering its frame ahead of the tick (0: at the tick).\n",
    "uint32[3] ahead_ns\n",
    "uint32 reserved\n",
    sep!(),
    header!(),
);

/// The camera frames: ROS 2's own compressed image, which Foxglove shows.
pub const COMPRESSED_IMAGE: &str = def!(
    "std_msgs/Header header\n",
    "string format\n",
    "uint8[] data\n",
    sep!(),
    "MSG: std_msgs/Header\n",
    "builtin_interfaces/Time stamp\n",
    "string frame_id\n",
    sep!(),
    "MSG: builtin_interfaces/Time\n",
    "int32 sec\n",
    "uint32 nanosec\n",
);

/// The separator between a definition and the ones it uses.
pub const SEPARATOR: &str = sep!();

#[cfg(test)]
pub(crate) mod layout {
    //! Field offsets by the CDR rules, from a definition's text.
    use std::collections::HashMap;

    /// A definition's fields: (type, name) each.
    type Fields = Vec<(String, String)>;

    fn sections(def: &str) -> (Fields, HashMap<String, Fields>) {
        let mut parts = def.split(super::SEPARATOR);
        let fields = |s: &str| -> Vec<(String, String)> {
            s.lines()
                .filter(|l| !l.starts_with('#') && !l.starts_with("MSG:") && !l.is_empty())
                .map(|l| {
                    let mut w = l.split_whitespace();
                    (w.next().unwrap().to_string(), w.next().unwrap().to_string())
                })
                .collect()
        };
        let top = fields(parts.next().unwrap());
        let mut named = HashMap::new();
        for p in parts {
            let name = p
                .lines()
                .find_map(|l| l.strip_prefix("MSG: "))
                .expect("MSG line")
                .to_string();
            named.insert(name, fields(p));
        }
        (top, named)
    }

    fn primitive(t: &str) -> Option<usize> {
        Some(match t {
            "uint32" | "int32" | "float32" => 4,
            "uint64" | "int64" | "float64" => 8,
            "uint8" | "int8" => 1,
            _ => return None,
        })
    }

    fn walk(ty: &str, named: &HashMap<String, Vec<(String, String)>>, offset: &mut usize) {
        let (base, count) = match ty.split_once('[') {
            Some((b, n)) => (b, n.trim_end_matches(']').parse::<usize>().unwrap()),
            None => (ty, 1),
        };
        for _ in 0..count {
            match primitive(base) {
                Some(size) => {
                    *offset = offset.div_ceil(size) * size;
                    *offset += size;
                }
                None => {
                    for (t, _) in &named[base] {
                        walk(t, named, offset);
                    }
                }
            }
        }
    }

    /// The top-level fields' names and CDR offsets, and the total size.
    pub fn offsets(def: &str) -> (Vec<(String, usize)>, usize) {
        let (top, named) = sections(def);
        let mut offset: usize = 0;
        let mut out = Vec::new();
        for (t, name) in top {
            // The offset of a field is where its first primitive lands.
            let mut probe = offset;
            let first = first_primitive(&t, &named);
            probe = probe.div_ceil(first) * first;
            out.push((name, probe));
            walk(&t, &named, &mut offset);
        }
        (out, offset)
    }

    fn first_primitive(ty: &str, named: &HashMap<String, Vec<(String, String)>>) -> usize {
        let base = ty.split('[').next().unwrap();
        match primitive(base) {
            Some(s) => s,
            None => first_primitive(&named[base][0].0, named),
        }
    }
}
