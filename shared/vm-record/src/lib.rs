//! [internal] The run recording: an MCAP file with one channel per
//! iceoryx2 service.
//!
//! - Small messages (joint state, observation, command, status, goals,
//!   cycle and tracker reports) are CDR with a ROS 2 message definition
//!   (`ros2msg`), so Foxglove decodes and plots every field. A message's
//!   CDR is its bytes in memory ([`schema`] says why), so recording one is
//!   a copy, and a replay gets the exact message back.
//! - Camera frames are ROS 2 `sensor_msgs/msg/CompressedImage` with a
//!   paletted PNG: Foxglove shows them in colour, and since the palette
//!   index is the pixel code, decoding gives the frame's bytes back. The
//!   message's sequence is the frame's tick, and its publish time the
//!   `JointState`'s send stamp, which together name the cycle.
//! - Times are `CLOCK_MONOTONIC` plus the offset to the wall clock taken
//!   when the recording starts (metadata `clock_offset_ns`), so Foxglove
//!   shows the run's real date.
//! - The file's metadata record `run` carries the config, the map file's
//!   checksum and the recorder's settings.
#![deny(missing_docs)]

pub mod schema;

use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::Path;
use vm_msgs::{
    service, CameraFrame, ControllerStatus, CycleReport, JointCommand, JointState, Message,
    Observation, SceneGoal, TrackerReport, FRAME_PIXELS, FRAME_SIDE_PX, NUM_CAMERAS,
};

/// Why a recording could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// MCAP's own error.
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    /// A frame's PNG.
    #[error("frame PNG: {0}")]
    Png(String),
    /// A message that is not what its channel says.
    #[error("{0}")]
    Format(String),
}

/// A message recorded on a channel of its own.
pub trait Recorded: Message {
    /// The channel's topic: the service's name.
    const TOPIC: &'static str;
    /// The schema's name.
    const SCHEMA: &'static str;
    /// The schema: its ROS 2 message definition.
    const DEFINITION: &'static str;
    /// Its place in [`SMALL_TOPICS`] (and its channel's in a [`Writer`]).
    const INDEX: usize;
}

macro_rules! recorded {
    ($($i:literal: $t:ty => $topic:expr, $name:literal, $def:expr;)*) => {$(
        impl Recorded for $t {
            const TOPIC: &'static str = $topic;
            const SCHEMA: &'static str = concat!("visuomotor_msgs/msg/", $name);
            const DEFINITION: &'static str = $def;
            const INDEX: usize = $i;
        }
    )*};
}

recorded! {
    0: JointState => service::JOINT_STATE, "JointState", schema::JOINT_STATE;
    1: Observation => service::OBSERVATION, "Observation", schema::OBSERVATION;
    2: JointCommand => service::JOINT_COMMAND, "JointCommand", schema::JOINT_COMMAND;
    3: ControllerStatus => service::CONTROLLER_STATUS, "ControllerStatus", schema::CONTROLLER_STATUS;
    4: SceneGoal => service::SCENE_GOAL, "SceneGoal", schema::SCENE_GOAL;
    5: CycleReport => service::CYCLE_REPORT, "CycleReport", schema::CYCLE_REPORT;
    6: TrackerReport => service::TRACKER_REPORT, "TrackerReport", schema::TRACKER_REPORT;
}

/// The small messages' topics, in channel order.
pub const SMALL_TOPICS: [&str; 7] = [
    JointState::TOPIC,
    Observation::TOPIC,
    JointCommand::TOPIC,
    ControllerStatus::TOPIC,
    SceneGoal::TOPIC,
    CycleReport::TOPIC,
    TrackerReport::TOPIC,
];

/// The schema name of the frame channels.
pub const FRAME_SCHEMA: &str = "sensor_msgs/msg/CompressedImage";

/// CDR's little-endian encapsulation header.
const CDR_LE: [u8; 4] = [0, 1, 0, 0];

/// A message's CDR: the encapsulation header and the message's bytes.
pub fn encode<T: vm_msgs::Message>(msg: &T, out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&CDR_LE);
    // SAFETY: `T` is `#[repr(C)]`, `Copy`, and made of integers and floats
    // with no padding (vm-msgs' size assertions), so all its bytes are
    // initialised.
    let bytes = unsafe {
        core::slice::from_raw_parts(msg as *const T as *const u8, core::mem::size_of::<T>())
    };
    out.extend_from_slice(bytes);
}

/// The message in a CDR payload written by [`encode`]; `None` when the
/// payload is not one (wrong size or encapsulation).
pub fn decode<T: vm_msgs::Message>(payload: &[u8]) -> Option<T> {
    let body = payload.strip_prefix(&CDR_LE)?;
    if body.len() != core::mem::size_of::<T>() {
        return None;
    }
    // SAFETY: `T` is made of integers and floats only, for which every bit
    // pattern is a value; the length was checked; the read is unaligned.
    Some(unsafe { core::ptr::read_unaligned(body.as_ptr() as *const T) })
}

/// The colour of each pixel code in the frames' palette (index = code).
pub fn palette() -> Vec<u8> {
    use vm_msgs::pixel;
    let mut p = Vec::with_capacity(256 * 3);
    for code in 0..=255u8 {
        let rgb: [u8; 3] = match code {
            pixel::BACKGROUND => [24, 26, 32],
            pixel::OBSTACLE => [200, 120, 40],
            pixel::ARM => [150, 160, 180],
            c if c >= pixel::TARGET_BASE => {
                let k = (pixel::coverage(c) * 200.0) as u8;
                [55 + k, 30, 40]
            }
            c if c >= pixel::END_EFFECTOR_BASE => {
                let k = (pixel::coverage(c) * 200.0) as u8;
                [30, 55 + k, 60]
            }
            c => [c, c, c],
        };
        p.extend_from_slice(&rgb);
    }
    p
}

/// A frame's pixel codes as a paletted PNG (lossless), appended to `out`.
pub fn frame_png(pixels: &[u8], palette: &[u8], out: &mut Vec<u8>) -> Result<(), RecordError> {
    let png_err = |e: png::EncodingError| RecordError::Png(e.to_string());
    let side = FRAME_SIDE_PX as u32;
    let mut enc = png::Encoder::new(&mut *out, side, side);
    enc.set_color(png::ColorType::Indexed);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_palette(palette);
    enc.set_compression(png::Compression::Fast);
    let mut w = enc.write_header().map_err(png_err)?;
    w.write_image_data(pixels).map_err(png_err)?;
    w.finish().map_err(png_err)
}

/// The pixel codes of a frame PNG written by [`frame_png`].
pub fn frame_pixels(png_bytes: &[u8]) -> Result<Vec<u8>, RecordError> {
    let err = |e: png::DecodingError| RecordError::Png(e.to_string());
    let dec = png::Decoder::new(std::io::Cursor::new(png_bytes));
    let mut reader = dec.read_info().map_err(err)?;
    let info = reader.info();
    let side = FRAME_SIDE_PX as u32;
    if info.width != side || info.height != side || info.color_type != png::ColorType::Indexed {
        return Err(RecordError::Png(format!(
            "{}×{} {:?}, expected a {side}×{side} paletted image",
            info.width, info.height, info.color_type
        )));
    }
    let mut buf = vec![0u8; FRAME_PIXELS];
    reader.next_frame(&mut buf).map_err(err)?;
    Ok(buf)
}

/// Appends a CDR string (length with its NUL, bytes, NUL), aligned to 4
/// from the data's start.
fn cdr_string(out: &mut Vec<u8>, s: &str) {
    cdr_align(out, 4);
    out.extend_from_slice(&(s.len() as u32 + 1).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
    out.push(0);
}

fn cdr_align(out: &mut Vec<u8>, n: usize) {
    // Alignment counts from after the encapsulation header.
    while !(out.len() - CDR_LE.len()).is_multiple_of(n) {
        out.push(0);
    }
}

/// The image message of a frame of camera `camera` (1–3), stamped
/// `stamp_ns` (wall clock), with its PNG.
pub fn encode_frame(camera: usize, stamp_ns: u64, png_bytes: &[u8], out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&CDR_LE);
    out.extend_from_slice(&((stamp_ns / 1_000_000_000) as i32).to_le_bytes());
    out.extend_from_slice(&((stamp_ns % 1_000_000_000) as u32).to_le_bytes());
    cdr_string(out, &format!("camera{camera}"));
    cdr_string(out, "png");
    cdr_align(out, 4);
    out.extend_from_slice(&(png_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(png_bytes);
}

/// The PNG inside an image message written by [`encode_frame`].
pub fn frame_png_of(payload: &[u8]) -> Result<&[u8], RecordError> {
    let bad = || RecordError::Format("a frame message that is not a CompressedImage".into());
    let body = payload.strip_prefix(&CDR_LE).ok_or_else(bad)?;
    let mut at: usize = 8;
    let u32_at = |at: usize| -> Option<u32> {
        Some(u32::from_le_bytes(body.get(at..at + 4)?.try_into().ok()?))
    };
    for _ in 0..2 {
        at = at.div_ceil(4) * 4;
        let n = u32_at(at).ok_or_else(bad)? as usize;
        at += 4 + n;
    }
    at = at.div_ceil(4) * 4;
    let n = u32_at(at).ok_or_else(bad)? as usize;
    body.get(at + 4..at + 4 + n).ok_or_else(bad)
}

/// `CLOCK_REALTIME` minus `CLOCK_MONOTONIC`, ns: what turns the messages'
/// stamps into wall-clock times.
pub fn clock_offset_ns() -> u64 {
    let now = |clock| {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `clock_gettime` writes the struct it is given.
        unsafe { libc::clock_gettime(clock, &mut ts) };
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    };
    now(libc::CLOCK_REALTIME).saturating_sub(now(libc::CLOCK_MONOTONIC))
}

/// FNV-1a, 64 bits: the map file's checksum in the metadata
/// (`maps_fnv1a64`, 16 hex digits).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// Where a [`Writer`] puts the file's bytes, in order (it never seeks).
pub type Sink = Box<dyn Write + Send>;

/// A recording being written.
pub struct Writer {
    mcap: mcap::Writer<mcap::write::NoSeek<Sink>>,
    small: [u16; SMALL_TOPICS.len()],
    frames: [u16; NUM_CAMERAS],
    offset_ns: u64,
    buf: Vec<u8>,
    png: Vec<u8>,
    palette: Vec<u8>,
    /// Messages written per channel, small topics first, then the frames.
    pub written: [u64; SMALL_TOPICS.len() + NUM_CAMERAS],
}

impl Writer {
    /// Creates the file at `path` with its channels, and the metadata
    /// record `run` (`clock_offset_ns` added).
    pub fn create(path: &Path, metadata: BTreeMap<String, String>) -> Result<Self, RecordError> {
        let file = std::fs::File::create(path)?;
        Self::to_sink(Box::new(BufWriter::with_capacity(1 << 20, file)), metadata)
    }

    /// A recording written to `sink` (the recorder's hands its bytes to a
    /// thread of their own, so a slow disk never stalls the writer), which
    /// gets whole chunks and a flush at each [`Writer::flush`].
    pub fn to_sink(
        sink: Sink,
        mut metadata: BTreeMap<String, String>,
    ) -> Result<Self, RecordError> {
        let opts = mcap::WriteOptions::new()
            .compression(None)
            .profile("ros2")
            .library(concat!("visuomotor ", env!("CARGO_PKG_VERSION")))
            .chunk_size(Some(1 << 20))
            .disable_seeking(true);
        let mut mcap = opts.create(mcap::write::NoSeek::new(sink))?;
        let none = BTreeMap::new();
        let mut small = [0u16; SMALL_TOPICS.len()];
        let mut add = |topic: &str, name: &str, def: &str| -> Result<u16, RecordError> {
            let schema = mcap.add_schema(name, "ros2msg", def.as_bytes())?;
            Ok(mcap.add_channel(schema, topic, "cdr", &none)?)
        };
        fn channel<T: Recorded>(
            small: &mut [u16],
            add: &mut impl FnMut(&str, &str, &str) -> Result<u16, RecordError>,
        ) -> Result<(), RecordError> {
            small[T::INDEX] = add(T::TOPIC, T::SCHEMA, T::DEFINITION)?;
            Ok(())
        }
        channel::<JointState>(&mut small, &mut add)?;
        channel::<Observation>(&mut small, &mut add)?;
        channel::<JointCommand>(&mut small, &mut add)?;
        channel::<ControllerStatus>(&mut small, &mut add)?;
        channel::<SceneGoal>(&mut small, &mut add)?;
        channel::<CycleReport>(&mut small, &mut add)?;
        channel::<TrackerReport>(&mut small, &mut add)?;
        let mut frames = [0u16; NUM_CAMERAS];
        for (c, ch) in frames.iter_mut().enumerate() {
            *ch = add(
                service::CAMERA_FRAME[c],
                FRAME_SCHEMA,
                schema::COMPRESSED_IMAGE,
            )?;
        }
        let offset_ns = clock_offset_ns();
        metadata.insert("clock_offset_ns".into(), offset_ns.to_string());
        metadata.insert("protocol".into(), vm_msgs::PROTOCOL_VERSION.to_string());
        mcap.write_metadata(&mcap::records::Metadata {
            name: "run".into(),
            metadata,
        })?;
        Ok(Self {
            mcap,
            small,
            frames,
            offset_ns,
            buf: Vec::with_capacity(4096),
            png: Vec::with_capacity(FRAME_PIXELS),
            palette: palette(),
            written: [0; SMALL_TOPICS.len() + NUM_CAMERAS],
        })
    }

    /// Writes one small message, logged at its send stamp.
    pub fn message<T: Recorded>(&mut self, msg: &T) -> Result<(), RecordError> {
        let i = T::INDEX;
        encode(msg, &mut self.buf);
        let h = msg.header();
        let t = h.stamp_ns + self.offset_ns;
        let header = mcap::records::MessageHeader {
            channel_id: self.small[i],
            sequence: h.seq as u32,
            log_time: t,
            publish_time: t,
        };
        self.mcap.write_to_known_channel(&header, &self.buf)?;
        self.written[i] += 1;
        Ok(())
    }

    /// Writes one camera frame as a PNG image: sequence = its tick, log
    /// time = its send stamp, publish time = its `JointState`'s send stamp.
    pub fn frame(&mut self, f: &CameraFrame) -> Result<(), RecordError> {
        let c = f.camera as usize;
        if !(1..=NUM_CAMERAS).contains(&c) {
            return Err(RecordError::Format(format!("camera {c}")));
        }
        self.png.clear();
        frame_png(&f.pixels, &self.palette, &mut self.png)?;
        let t = f.header.stamp_ns + self.offset_ns;
        encode_frame(c, t, &self.png, &mut self.buf);
        let header = mcap::records::MessageHeader {
            channel_id: self.frames[c - 1],
            sequence: f.header.seq as u32,
            log_time: t,
            publish_time: f.state_sent_ns + self.offset_ns,
        };
        self.mcap.write_to_known_channel(&header, &self.buf)?;
        self.written[SMALL_TOPICS.len() + c - 1] += 1;
        Ok(())
    }

    /// Pushes what is buffered to the file (the chunk in progress stays
    /// open; MCAP writes whole chunks).
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.mcap.flush()?;
        Ok(())
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<(), RecordError> {
        self.mcap.finish()?;
        let mut inner = self.mcap.into_inner();
        inner.flush()?;
        Ok(())
    }
}

/// A frame in a recording, its PNG not yet decoded.
#[derive(Clone, Debug)]
pub struct RecordedFrame {
    /// Camera, 1–3.
    pub camera: usize,
    /// Its tick (the message's sequence).
    pub seq: u32,
    /// Its `JointState`'s send stamp, monotonic ns.
    pub state_sent_ns: u64,
    png: Vec<u8>,
}

impl RecordedFrame {
    /// Its pixel codes.
    pub fn pixels(&self) -> Result<Vec<u8>, RecordError> {
        frame_pixels(&self.png)
    }
}

/// A recording read back.
pub struct Recording {
    /// The `run` metadata.
    pub metadata: BTreeMap<String, String>,
    /// The wall-clock offset of its times, ns.
    pub clock_offset_ns: u64,
    /// Messages per topic.
    pub counts: BTreeMap<String, u64>,
    /// Why reading stopped before the end, for a file a killed recorder
    /// left without its summary.
    pub truncated: Option<String>,
    small: BTreeMap<String, Vec<Vec<u8>>>,
    frames: Vec<RecordedFrame>,
}

impl Recording {
    /// Reads the file at `path`.
    pub fn open(path: &Path) -> Result<Self, RecordError> {
        let bytes = std::fs::read(path)?;
        let mut metadata = BTreeMap::new();
        let mut counts = BTreeMap::new();
        let mut small: BTreeMap<String, Vec<Vec<u8>>> = BTreeMap::new();
        let mut frames = Vec::new();
        let mut truncated = None;
        for m in mcap::MessageStream::new(&bytes)? {
            let m = match m {
                Ok(m) => m,
                Err(e) => {
                    truncated = Some(e.to_string());
                    break;
                }
            };
            let topic = m.channel.topic.clone();
            *counts.entry(topic.clone()).or_insert(0) += 1;
            if let Some(c) = service::CAMERA_FRAME.iter().position(|t| *t == topic) {
                frames.push(RecordedFrame {
                    camera: c + 1,
                    seq: m.sequence,
                    state_sent_ns: m.publish_time,
                    png: frame_png_of(&m.data)?.to_vec(),
                });
            } else {
                small.entry(topic).or_default().push(m.data.into_owned());
            }
        }
        for rec in mcap::read::LinearReader::new(&bytes)? {
            match rec {
                Ok(mcap::records::Record::Metadata(md)) if md.name == "run" => {
                    metadata = md.metadata;
                }
                Ok(_) => {}
                Err(_) => break,
            }
        }
        let clock_offset_ns = metadata
            .get("clock_offset_ns")
            .and_then(|v| v.parse().ok())
            .unwrap_or(0);
        for f in &mut frames {
            f.state_sent_ns = f.state_sent_ns.saturating_sub(clock_offset_ns);
        }
        Ok(Self {
            metadata,
            clock_offset_ns,
            counts,
            truncated,
            small,
            frames,
        })
    }

    /// Every recorded message of type `T`, in file order; an error names
    /// the first that does not decode.
    pub fn messages<T: Recorded>(&self) -> Result<Vec<T>, RecordError> {
        let Some(payloads) = self.small.get(T::TOPIC) else {
            return Ok(Vec::new());
        };
        payloads
            .iter()
            .enumerate()
            .map(|(i, p)| {
                decode::<T>(p).ok_or_else(|| {
                    RecordError::Format(format!("{} message {i} is not a {}", T::TOPIC, T::SCHEMA))
                })
            })
            .collect()
    }

    /// The recorded frames, in file order.
    pub fn frames(&self) -> &[RecordedFrame] {
        &self.frames
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{offset_of, size_of};
    use vm_msgs::{Header, RunId, Sender};

    macro_rules! fields {
        ($t:ty; $($f:ident),*) => {
            vec![$((stringify!($f).to_string(), offset_of!($t, $f))),*]
        };
    }

    fn check<T: Recorded>(fields: Vec<(String, usize)>) {
        let (offsets, size) = schema::layout::offsets(T::DEFINITION);
        assert_eq!(size, size_of::<T>(), "{}: CDR size", T::SCHEMA);
        assert_eq!(offsets, fields, "{}: field names and offsets", T::SCHEMA);
    }

    #[test]
    fn each_definition_names_its_struct_s_fields_at_their_offsets() {
        check::<JointState>(fields!(JointState; header, joint_rad, joint_velocity_radps,
            clearance_m, goal_m, n_joints, collision, rejected_commands, deadline_misses, goal_id));
        check::<Observation>(
            fields!(Observation; header, trace, end_effector, target, stale,
            reserved),
        );
        check::<JointCommand>(fields!(JointCommand; header, trace, joint_rad, n_joints, map));
        check::<ControllerStatus>(fields!(ControllerStatus; header, error_px, last_plan_ms,
            changeover_jump_rad, map_switches, learn_moves, learn_target, joint_state_seq,
            routes_taken, state, map, hold, stale_cameras, frames_wanted, reserved));
        check::<SceneGoal>(fields!(SceneGoal; header, goal_m, goal_id));
        check::<CycleReport>(fields!(CycleReport; header, trace, joint_rad, command_rad,
            min_clearance_m, goal_m, goal_id, rejected_commands, deadline_misses, collision,
            missed, n_joints, map, tick_late_ns, late_command_age, reserved));
        check::<TrackerReport>(
            fields!(TrackerReport; header, error_px, partial, stale_mask,
            ahead_ns, reserved),
        );
        // The nested ones, through a message that holds them.
        let (h, _) = schema::layout::offsets(&format!(
            "visuomotor_msgs/MsgHeader h\n{}{}",
            schema::SEPARATOR,
            schema::JOINT_STATE.split(schema::SEPARATOR).nth(1).unwrap()
        ));
        assert_eq!(h, vec![("h".to_string(), 0)]);
    }

    #[test]
    fn each_type_s_index_names_its_topic() {
        fn at<T: Recorded>() -> (&'static str, &'static str) {
            (SMALL_TOPICS[T::INDEX], T::TOPIC)
        }
        for (a, b) in [
            at::<JointState>(),
            at::<Observation>(),
            at::<JointCommand>(),
            at::<ControllerStatus>(),
            at::<SceneGoal>(),
            at::<CycleReport>(),
            at::<TrackerReport>(),
        ] {
            assert_eq!(a, b);
        }
    }

    #[test]
    fn a_message_decodes_to_itself_and_a_wrong_payload_to_nothing() {
        let mut js = JointState {
            header: Header::new(RunId(7), Sender::Servo, 42, 123),
            joint_rad: [0.0; 8],
            joint_velocity_radps: [0.0; 8],
            clearance_m: [f64::INFINITY; 8],
            goal_m: [0.1, -0.2, 0.3],
            n_joints: 4,
            collision: 0,
            rejected_commands: 1,
            deadline_misses: 2,
            goal_id: 3,
        };
        js.joint_rad[..4].copy_from_slice(&[0.1, f64::MIN_POSITIVE, -1e300, 1.0 / 3.0]);
        let mut buf = Vec::new();
        encode(&js, &mut buf);
        assert_eq!(buf.len(), 4 + size_of::<JointState>());
        assert_eq!(
            &buf[4..12],
            &42u64.to_le_bytes(),
            "seq first, little endian"
        );
        let back: JointState = decode(&buf).unwrap();
        assert_eq!(back, js);
        assert!(decode::<JointState>(&buf[..buf.len() - 1]).is_none());
        assert!(decode::<JointCommand>(&buf).is_none());
    }

    #[test]
    fn a_frame_survives_png_and_its_image_message() {
        let mut pixels = vec![0u8; FRAME_PIXELS];
        for (i, p) in pixels.iter_mut().enumerate() {
            *p = (i * 7 % 251) as u8;
        }
        let mut png = Vec::new();
        frame_png(&pixels, &palette(), &mut png).unwrap();
        let mut msg = Vec::new();
        encode_frame(2, 1_700_000_000_123_456_789, &png, &mut msg);
        // The header: sec, nanosec, then "camera2" with its NUL.
        assert_eq!(&msg[4..8], &1_700_000_000i32.to_le_bytes());
        assert_eq!(&msg[8..12], &123_456_789u32.to_le_bytes());
        assert_eq!(&msg[12..16], &8u32.to_le_bytes());
        assert_eq!(&msg[16..24], b"camera2\0");
        assert_eq!(frame_png_of(&msg).unwrap(), &png[..]);
        assert_eq!(frame_pixels(&png).unwrap(), pixels);
        assert!(frame_pixels(&png[..png.len() / 2]).is_err());
    }

    #[test]
    fn a_file_reads_back_with_its_channels_counts_and_metadata() {
        let dir = std::env::temp_dir().join(format!("vm-record-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.mcap");
        let mut md = BTreeMap::new();
        md.insert("config".to_string(), "[arm]\n".to_string());
        let mut w = Writer::create(&path, md).unwrap();
        let mut cmd = JointCommand::zeroed(RunId(9));
        let mut frame: Box<CameraFrame> = unsafe { Box::new(core::mem::zeroed()) };
        frame.camera = 3;
        frame.pixels[1000] = 80;
        for k in 0..5u64 {
            cmd.header.seq = k;
            cmd.header.stamp_ns = 1000 + k;
            cmd.joint_rad[0] = k as f64 * 0.5;
            w.message(&cmd).unwrap();
            frame.header.seq = k;
            frame.state_sent_ns = 900 + k;
            if k % 2 == 0 {
                w.frame(&frame).unwrap();
            }
        }
        w.finish().unwrap();
        let r = Recording::open(&path).unwrap();
        assert!(r.truncated.is_none(), "{:?}", r.truncated);
        assert_eq!(r.counts[JointCommand::TOPIC], 5);
        assert_eq!(r.counts[service::CAMERA_FRAME[2]], 3);
        assert_eq!(r.metadata["config"], "[arm]\n");
        let cmds = r.messages::<JointCommand>().unwrap();
        assert_eq!(cmds.len(), 5);
        assert_eq!(cmds[3].joint_rad[0], 1.5);
        let f = &r.frames()[2];
        assert_eq!((f.camera, f.seq, f.state_sent_ns), (3, 4, 904));
        assert_eq!(f.pixels().unwrap()[1000], 80);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
