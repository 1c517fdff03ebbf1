//! Session logs as MCAP with the ROS 2 profile: ros2msg schemas with their text embedded,
//! CDR payloads, log time = publish time = header stamp = simulated time.
//!
//! Logging stays out of the control step: the loop hands fixed-size [`LogRecord`]s (`Copy`,
//! no heap) to a bounded channel; a writer thread encodes and writes them, chunked and
//! compressed (zstd by default). A write error (full disk, unwritable path) is reported
//! back and stops the session. See `docs/logging.md` for every channel, field, unit and
//! frame.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::thread::JoinHandle;

use nalgebra::{SVector, UnitQuaternion, Vector3};
use rehab_core::robot::{Data, Model};
use rehab_core::safety::supervisor::SafetyEvent;

use crate::cdr::{schemas, Cdr};
use crate::error::SimError;

/// Joint names of the UR5, as in `urdf/ur5.urdf`.
pub const JOINT_NAMES: [&str; 6] = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
];

/// Link names for /tf, child frames of the bodies.
pub const LINK_NAMES: [&str; 6] = [
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
];

/// One record for the log. `Copy`, fixed size: the control loop never allocates for it.
/// Times `t_ns` are simulated time [ns]; the fields' units are on each variant and in
/// `docs/logging.md`.
#[derive(Debug, Clone, Copy)]
#[allow(missing_docs)]
pub enum LogRecord {
    /// /joint_states: q [rad], q̇ [rad/s], applied τ [N·m].
    Joint {
        t_ns: u64,
        q: [f64; 6],
        qd: [f64; 6],
        tau: [f64; 6],
    },
    /// /controller/joint_command: commanded τ [N·m].
    Command { t_ns: u64, tau: [f64; 6] },
    /// /ft_sensor/wrench: as the controller sampled it, sensor frame [N; N·m].
    Ft { t_ns: u64, wrench: [f64; 6] },
    /// /patient/wrench: the true interaction force on the handle, base frame [N].
    Patient { t_ns: u64, force: [f64; 3] },
    /// /controller/state.
    State {
        t_ns: u64,
        mode: &'static str,
        safety: &'static str,
        triggered: bool,
        v: [f64; 10],
    },
    /// /safety/events.
    Event {
        t_ns: u64,
        /// The supervisor's event as it is (one definition: rehab-core's).
        event: SafetyEvent,
    },
    /// /tf: every moving link at configuration q [rad], computed by the writer.
    Tf { t_ns: u64, q: [f64; 6] },
    /// /patient/arm: the articulated arm's shoulder and elbow flexion q [rad], q̇ [rad/s]
    /// and the patient's joint torques [N·m]; with the shoulder, elbow and wrist centres
    /// [m, base_link] that `/patient/markers` draws at the next `/tf`.
    Arm {
        t_ns: u64,
        q: [f64; 2],
        qd: [f64; 2],
        tau: [f64; 2],
        joints_m: [[f64; 3]; 3],
    },
    /// /ur/link: one RTDE cycle (a session on a UR): the robot's timestamp [s], the host's
    /// clock [s], the round trip [periods], the PC's compute time [s], the counter sent and the echo applied.
    Link {
        t_ns: u64,
        robot_time_s: f64,
        host_time_s: f64,
        round_trip_periods: f64,
        compute_s: f64,
        counter: i32,
        echo: i32,
    },
    /// /clock: the simulated time [ns] (rosgraph_msgs/Clock, for `use_sim_time` players).
    Clock { t_ns: u64 },
    /// End of the session, with the summary as JSON text (in a static buffer-free form:
    /// sent once, after the loop).
    Finish,
}

/// A fixed frame for /tf_static: (parent, child, translation [m], rotation xyzw).
pub type StaticFrame = (String, String, [f64; 3], [f64; 4]);

/// What `/patient/markers` draws of the patient (`visualization_msgs/msg/MarkerArray`, with
/// every `/tf`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum PatientMarkers {
    /// Nothing: no channel (a real robot's patient, whose body is not known).
    #[default]
    None,
    /// A force patient: their hand, a sphere on the handle, at this point of
    /// `wrist_3_link` [m] (the TCP, the orthosis frame).
    Hand {
        /// The handle in `wrist_3_link` [m].
        in_wrist_3_m: [f64; 3],
    },
    /// The articulated arm: upper arm and forearm from `/patient/arm`'s joint centres.
    Arm,
}

/// The records the queue between the session and the writer holds.
pub const QUEUE_RECORDS: usize = 2048;

/// How a log's chunks are compressed (`log.compression`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    /// zstd at level 1 (the default).
    #[default]
    Zstd,
    /// LZ4 frames: faster to write, larger.
    Lz4,
    /// None.
    None,
}

/// Options of the log.
#[derive(Debug, Clone, PartialEq)]
pub struct LogOptions {
    /// Output file.
    pub path: PathBuf,
    /// Chunk compression.
    pub compression: Compression,
    /// Chunk size [bytes].
    pub chunk_size: u64,
    /// The URDF text for /robot_description.
    pub urdf: String,
    /// The resolved safety limits as JSON, for the `rehab.run` metadata record
    /// (`safety_limits`).
    pub limits_json: String,
    /// The resolved scenario, TOML text, for the `rehab.run` metadata record.
    pub scenario_toml: String,
    /// The seed.
    pub seed: u64,
    /// The therapy path points for /reference/path [m].
    pub path_points: Vec<[f64; 3]>,
    /// Fixed frames for /tf_static.
    pub static_frames: Vec<StaticFrame>,
    /// Write /patient/arm (the articulated arm's joints).
    pub arm: bool,
    /// Write /patient/wrench (false on a real robot: the patient's force is not known).
    pub patient: bool,
    /// Write /ur/link (a session on a UR over RTDE).
    pub link: bool,
    /// What /patient/markers draws (None: no such channel).
    pub markers: PatientMarkers,
}

/// Where a log goes: a file (seekable), or a pipe or stdout (`--out -`, `/dev/stdout | …`),
/// which mcap writes without seeking.
pub enum Sink {
    /// A regular file.
    File(BufWriter<File>),
    /// Anything that cannot seek.
    Pipe(mcap::write::NoSeek<BufWriter<Box<dyn std::io::Write + Send>>>),
}

impl Sink {
    /// `-` is stdout; a path that opens to something without a position (a pipe, a
    /// terminal) is a pipe.
    fn open(path: &Path) -> std::io::Result<Self> {
        use std::io::Seek;
        if path.as_os_str() == "-" {
            let out: Box<dyn std::io::Write + Send> = Box::new(std::io::stdout());
            return Ok(Self::Pipe(mcap::write::NoSeek::new(BufWriter::new(out))));
        }
        let mut f = File::create(path)?;
        if f.stream_position().is_ok() {
            Ok(Self::File(BufWriter::new(f)))
        } else {
            let out: Box<dyn std::io::Write + Send> = Box::new(f);
            Ok(Self::Pipe(mcap::write::NoSeek::new(BufWriter::new(out))))
        }
    }
}

impl std::io::Write for Sink {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        match self {
            Self::File(f) => f.write(b),
            Self::Pipe(p) => p.write(b),
        }
    }
    fn flush(&mut self) -> std::io::Result<()> {
        match self {
            Self::File(f) => f.flush(),
            Self::Pipe(p) => p.flush(),
        }
    }
}

impl std::io::Seek for Sink {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        match self {
            Self::File(f) => f.seek(pos),
            Self::Pipe(p) => p.seek(pos),
        }
    }
}

/// zstd worker threads on a machine with `cores`: the cores beyond the session's thread and
/// the writer's (0: the writer compresses on its own thread, as on 2 cores).
#[must_use]
pub fn zstd_workers(cores: usize) -> u32 {
    u32::try_from(cores.saturating_sub(2)).unwrap_or(u32::MAX)
}

/// The log writer: a bounded queue and a thread.
pub struct Logger {
    tx: Option<SyncSender<LogRecord>>,
    handle: Option<JoinHandle<Result<Stats, String>>>,
    summary_tx: Option<std::sync::mpsc::Sender<String>>,
    dropped: u64,
}

/// What the writer wrote.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Stats {
    /// Messages per topic.
    pub counts: BTreeMap<String, u64>,
    /// Bytes written.
    pub bytes: u64,
}

/// The QoS offered on the streaming channels: reliable, volatile, keep-last 1000 (ros2 bag's
/// `offered_qos_profiles` metadata, so `ros2 bag play` needs no override).
const STREAM_QOS: &str = "- history: 1\n  depth: 1000\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false\n";

const LATCHED_QOS: &str = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 1\n  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false\n";

impl Logger {
    /// Create the file (fails at once if the path is not writable) and start the writer.
    ///
    /// # Errors
    /// When the file cannot be created or the MCAP header cannot be written.
    pub fn start(opts: LogOptions, model: Model<6>) -> Result<Self, SimError> {
        let sink = Sink::open(&opts.path).map_err(|e| SimError::LogCreate {
            path: opts.path.display().to_string(),
            err: e,
        })?;
        let pipe = matches!(sink, Sink::Pipe(_));
        let wopts = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("rehab-sim ", env!("CARGO_PKG_VERSION")))
            .compression(match opts.compression {
                Compression::Zstd => Some(mcap::Compression::Zstd),
                Compression::Lz4 => Some(mcap::Compression::Lz4),
                Compression::None => None,
            })
            .chunk_size(Some(opts.chunk_size))
            // zstd level 1, as docs/logging.md says (0 would be zstd's default, level 3:
            // `ZSTD_compressBlock_doubleFast` was 14 % of a logged session's samples)
            .compression_level(1)
            // zstd workers only on cores the session and the writer leave free: mcap's
            // default starts one per physical core, which on 2 cores took the core the
            // session steps on (+34 % to a 10 s session, against the writer thread alone)
            .compression_threads(zstd_workers(
                std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get),
            ));
        // a pipe cannot seek back to patch chunk headers: mcap then buffers each chunk
        let mut w = wopts.disable_seeking(pipe).create(sink)?;
        let mut ids = BTreeMap::new();
        for (name, text) in schemas() {
            let id = w.add_schema(name, "ros2msg", text.as_bytes())?;
            ids.insert(name, id);
        }
        let mut empty = BTreeMap::new();
        empty.insert("offered_qos_profiles".to_string(), STREAM_QOS.to_string());
        let mut latched = BTreeMap::new();
        latched.insert("offered_qos_profiles".to_string(), LATCHED_QOS.to_string());
        let ch = |w: &mut mcap::Writer<Sink>,
                  topic: &str,
                  schema: &str,
                  md: &BTreeMap<String, String>|
         -> Result<u16, SimError> {
            Ok(w.add_channel(ids[schema], topic, "cdr", md)?)
        };
        let chans = Channels {
            description: ch(
                &mut w,
                "/robot_description",
                "std_msgs/msg/String",
                &latched,
            )?,
            tf_static: ch(&mut w, "/tf_static", "tf2_msgs/msg/TFMessage", &latched)?,
            tf: ch(&mut w, "/tf", "tf2_msgs/msg/TFMessage", &empty)?,
            joints: ch(
                &mut w,
                "/joint_states",
                "sensor_msgs/msg/JointState",
                &empty,
            )?,
            ft: ch(
                &mut w,
                "/ft_sensor/wrench",
                "geometry_msgs/msg/WrenchStamped",
                &empty,
            )?,
            patient: if opts.patient {
                Some(ch(
                    &mut w,
                    "/patient/wrench",
                    "geometry_msgs/msg/WrenchStamped",
                    &empty,
                )?)
            } else {
                None
            },
            link: if opts.link {
                Some(ch(&mut w, "/ur/link", "rehab_msgs/msg/RobotLink", &empty)?)
            } else {
                None
            },
            command: ch(
                &mut w,
                "/controller/joint_command",
                "sensor_msgs/msg/JointState",
                &empty,
            )?,
            state: ch(
                &mut w,
                "/controller/state",
                "rehab_msgs/msg/ControllerState",
                &empty,
            )?,
            path: ch(&mut w, "/reference/path", "nav_msgs/msg/Path", &latched)?,
            path_markers: if opts.path_points.is_empty() {
                None
            } else {
                Some(ch(
                    &mut w,
                    "/reference/path_markers",
                    "visualization_msgs/msg/MarkerArray",
                    &latched,
                )?)
            },
            markers: if opts.markers == PatientMarkers::None {
                None
            } else {
                Some(ch(
                    &mut w,
                    "/patient/markers",
                    "visualization_msgs/msg/MarkerArray",
                    &empty,
                )?)
            },
            events: ch(
                &mut w,
                "/safety/events",
                "rehab_msgs/msg/SafetyEvent",
                &empty,
            )?,
            clock: ch(&mut w, "/clock", "rosgraph_msgs/msg/Clock", &empty)?,
            arm: if opts.arm {
                Some(ch(
                    &mut w,
                    "/patient/arm",
                    "sensor_msgs/msg/JointState",
                    &empty,
                )?)
            } else {
                None
            },
        };
        let mut md = BTreeMap::new();
        md.insert("scenario".to_string(), opts.scenario_toml.clone());
        md.insert("version".to_string(), env!("CARGO_PKG_VERSION").to_string());
        md.insert("seed".to_string(), opts.seed.to_string());
        md.insert("safety_limits".to_string(), opts.limits_json.clone());
        w.write_metadata(&mcap::records::Metadata {
            name: "rehab.run".to_string(),
            metadata: md,
        })?;
        // 2048 records (about 330 kB): some 7 ms of the default Rapier session's output
        // (280 records per ms), against a writer that drains the queue at least every 2 ms.
        // A faster session than the writer can encode (the model plant at 500×) waits for it
        // whatever the queue; 16384 records (2.7 MB) only put that off by 10 ms.
        let (tx, rx) = sync_channel::<LogRecord>(QUEUE_RECORDS);
        let (stx, srx) = std::sync::mpsc::channel::<String>();
        let handle = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || {
                writer_thread(w, chans, rx, srx, opts, model).map_err(|e| match e {
                    SimError::Log(m) => m,
                    e => e.to_string(),
                })
            })
            .map_err(|e| SimError::Io {
                path: "mcap-writer thread".to_string(),
                err: e,
            })?;
        Ok(Self {
            tx: Some(tx),
            handle: Some(handle),
            summary_tx: Some(stx),
            dropped: 0,
        })
    }

    /// Hand a record to the writer. Blocks only if the queue ([`QUEUE_RECORDS`]) is full; returns
    /// false once the writer has failed (the session must stop).
    pub fn log(&mut self, r: LogRecord) -> bool {
        let Some(tx) = &self.tx else { return false };
        let mut r = r;
        loop {
            match tx.try_send(r) {
                Ok(()) => return true,
                // a full queue: wait for the writer, yielding (a blocking `send` parks on the
                // channel, and std's channel allocates its waiter entry the first times it
                // does: the loop would allocate, now and then, under backpressure)
                Err(TrySendError::Full(back)) => {
                    r = back;
                    std::thread::yield_now();
                }
                Err(TrySendError::Disconnected(_)) => {
                    self.dropped += 1;
                    return false;
                }
            }
        }
    }

    /// Finish: write the summary metadata, the index and the footer.
    ///
    /// # Errors
    /// The writer's error (e.g. the disk is full).
    pub fn finish(mut self, summary_json: &str) -> Result<Stats, SimError> {
        if let Some(s) = self.summary_tx.take() {
            let _ = s.send(summary_json.to_string());
        }
        if let Some(tx) = self.tx.take() {
            let _ = tx.send(LogRecord::Finish);
        }
        if let Some(h) = &self.handle {
            h.thread().unpark();
        }
        match self.handle.take().map(JoinHandle::join) {
            Some(Ok(Ok(stats))) => Ok(stats),
            Some(Ok(Err(e))) => Err(SimError::Log(e)),
            Some(Err(_)) => Err(SimError::Log("the writer thread panicked".to_string())),
            None => Err(SimError::Log("the writer thread is missing".to_string())),
        }
    }
}

struct Channels {
    description: u16,
    tf_static: u16,
    tf: u16,
    joints: u16,
    ft: u16,
    patient: Option<u16>,
    link: Option<u16>,
    command: u16,
    state: u16,
    path: u16,
    path_markers: Option<u16>,
    markers: Option<u16>,
    events: u16,
    clock: u16,
    arm: Option<u16>,
}

fn quat_xyzw(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.i, q.j, q.k, q.w]
}

/// Where the writer puts messages: the channel's sequence, the encoding buffer, the counts.
struct Out {
    buf: Vec<u8>,
    seq: u32,
    stats: Stats,
}

impl Out {
    /// Write the buffer as one message on `chan` (`topic`) at `t_ns`.
    fn put(
        &mut self,
        w: &mut mcap::Writer<Sink>,
        chan: u16,
        topic: &str,
        t_ns: u64,
    ) -> Result<(), SimError> {
        self.seq = self.seq.wrapping_add(1);
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: chan,
                sequence: self.seq,
                log_time: t_ns,
                publish_time: t_ns,
            },
            &self.buf,
        )?;
        *self.stats.counts.entry(topic.to_string()).or_default() += 1;
        self.stats.bytes += self.buf.len() as u64;
        Ok(())
    }
}

/// The writer: the latched messages, every record as it comes, then the summary.
#[allow(clippy::needless_pass_by_value)]
fn writer_thread(
    mut w: mcap::Writer<Sink>,
    c: Channels,
    rx: Receiver<LogRecord>,
    summary: std::sync::mpsc::Receiver<String>,
    opts: LogOptions,
    model: Model<6>,
) -> Result<Stats, SimError> {
    let mut out = Out {
        buf: Vec::with_capacity(4096),
        seq: 0,
        stats: Stats::default(),
    };
    write_latched(&mut w, &c, &opts, &mut out)?;
    let mut data = Data::new(&model);
    let mut arm: Option<[[f64; 3]; 3]> = None;
    while let Some(r) = next_record(&rx) {
        if let Some((chan, topic, t_ns)) = encode(&r, &c, &model, &mut data, &mut out.buf) {
            out.put(&mut w, chan, topic, t_ns)?;
        }
        match r {
            LogRecord::Arm { joints_m, .. } => arm = Some(joints_m),
            // the patient at the same instant as the arm's links (`data` holds this FK)
            LogRecord::Tf { t_ns, .. } => {
                if let Some(chan) = c.markers {
                    if encode_patient(opts.markers, &data, arm.as_ref(), t_ns, &mut out.buf) {
                        out.put(&mut w, chan, "/patient/markers", t_ns)?;
                    }
                }
            }
            _ => {}
        }
    }
    write_summary(&mut w, &summary, &out.stats)?;
    w.finish()?;
    Ok(out.stats)
}

/// The latched messages, once: the URDF, the fixed frames, the reference path.
fn write_latched(
    w: &mut mcap::Writer<Sink>,
    c: &Channels,
    opts: &LogOptions,
    out: &mut Out,
) -> Result<(), SimError> {
    Cdr::new(&mut out.buf).string(&opts.urdf);
    out.put(w, c.description, "/robot_description", 0)?;
    {
        let mut e = Cdr::new(&mut out.buf);
        #[allow(clippy::cast_possible_truncation)]
        e.u32(opts.static_frames.len() as u32);
        for (parent, child, t, r) in &opts.static_frames {
            e.header(0, parent).string(child);
            for x in t {
                e.f64(*x);
            }
            for x in r {
                e.f64(*x);
            }
        }
    }
    out.put(w, c.tf_static, "/tf_static", 0)?;
    {
        let mut e = Cdr::new(&mut out.buf);
        e.header(0, "base_link");
        #[allow(clippy::cast_possible_truncation)]
        e.u32(opts.path_points.len() as u32);
        for p in &opts.path_points {
            e.header(0, "base_link");
            for x in p {
                e.f64(*x);
            }
            for x in [0.0, 0.0, 0.0, 1.0] {
                e.f64(x);
            }
        }
    }
    out.put(w, c.path, "/reference/path", 0)?;
    if let Some(chan) = c.path_markers {
        let mut e = Cdr::new(&mut out.buf);
        e.u32(1);
        marker(
            &mut e,
            0,
            &Marker::strip("path", 0.006, PATH_GREEN, &opts.path_points),
        );
        out.put(w, chan, "/reference/path_markers", 0)?;
    }
    Ok(())
}

/// visualization_msgs/Marker SPHERE.
const SPHERE: i32 = 2;
/// LINE_STRIP.
const LINE_STRIP: i32 = 4;
/// SPHERE_LIST.
const SPHERE_LIST: i32 = 7;
const SKIN: [f32; 4] = [0.93, 0.75, 0.62, 1.0];
const PATH_GREEN: [f32; 4] = [0.1, 0.75, 0.25, 0.9];

/// One marker of ours: in `base_link`, added (action ADD), living until replaced (lifetime 0).
struct Marker<'a> {
    ns: &'static str,
    kind: i32,
    /// Size [m]: a LINE_STRIP's width is `scale[0]`; a sphere's diameters.
    scale: [f64; 3],
    color: [f32; 4],
    /// The pose's position [m] (orientation the identity).
    position: [f64; 3],
    /// A LINE_STRIP's or SPHERE_LIST's points [m].
    points: &'a [[f64; 3]],
}

impl<'a> Marker<'a> {
    /// A LINE_STRIP through `points`, `width` [m] wide.
    const fn strip(ns: &'static str, width: f64, color: [f32; 4], points: &'a [[f64; 3]]) -> Self {
        Self {
            ns,
            kind: LINE_STRIP,
            scale: [width, 0.0, 0.0],
            color,
            position: [0.0; 3],
            points,
        }
    }
}

/// A visualization_msgs/msg/Marker (ROS 2 Humble and later: the texture, UV and mesh-file
/// fields empty), id 0 of its namespace.
fn marker(e: &mut Cdr<'_>, t_ns: u64, m: &Marker<'_>) {
    e.header(t_ns, "base_link")
        .string(m.ns)
        .i32(0)
        .i32(m.kind)
        .i32(0);
    for x in m.position {
        e.f64(x);
    }
    for x in [0.0, 0.0, 0.0, 1.0] {
        e.f64(x);
    }
    for x in m.scale {
        e.f64(x);
    }
    for x in m.color {
        e.f32(x);
    }
    // lifetime 0 (forever), frame_locked false
    e.i32(0).u32(0).u8(0);
    #[allow(clippy::cast_possible_truncation)]
    e.u32(m.points.len() as u32);
    for p in m.points {
        for x in p {
            e.f64(*x);
        }
    }
    // colors[], texture_resource, texture (CompressedImage), uv_coordinates[], text,
    // mesh_resource, mesh_file (MeshFile), mesh_use_embedded_materials
    e.u32(0).string("").header(0, "").string("").u32(0).u32(0);
    e.string("").string("").string("").u32(0).u8(0);
}

/// `/patient/markers` at `t_ns` into `buf`, with `data` the UR5's kinematics at that
/// instant: the force patient's hand on the handle, or the articulated arm's upper arm and
/// forearm (false: nothing to draw yet).
fn encode_patient(
    what: PatientMarkers,
    data: &Data<6>,
    arm: Option<&[[f64; 3]; 3]>,
    t_ns: u64,
    buf: &mut Vec<u8>,
) -> bool {
    let mut e = Cdr::new(buf);
    match (what, arm) {
        (PatientMarkers::Hand { in_wrist_3_m }, _) => {
            let hand = data.pos[5] + data.rot[5] * Vector3::from(in_wrist_3_m);
            e.u32(1);
            marker(
                &mut e,
                t_ns,
                &Marker {
                    ns: "patient_hand",
                    kind: SPHERE,
                    scale: [0.09; 3],
                    color: SKIN,
                    position: hand.into(),
                    points: &[],
                },
            );
            true
        }
        (PatientMarkers::Arm, Some(joints)) => {
            e.u32(2);
            // the limbs, about 8 cm thick, and the shoulder, elbow and wrist
            marker(
                &mut e,
                t_ns,
                &Marker::strip("patient_arm", 0.08, SKIN, joints),
            );
            marker(
                &mut e,
                t_ns,
                &Marker {
                    ns: "patient_joints",
                    kind: SPHERE_LIST,
                    scale: [0.1; 3],
                    color: SKIN,
                    position: [0.0; 3],
                    points: joints,
                },
            );
            true
        }
        _ => false,
    }
}

/// The next record, or None at the end (`Finish`, or every sender gone). Polls instead of
/// blocking in recv(): a receiver parked on the channel makes every send a futex wake-up
/// (a syscall per record in the control loop); a polling writer does not.
fn next_record(rx: &Receiver<LogRecord>) -> Option<LogRecord> {
    loop {
        match rx.try_recv() {
            Ok(LogRecord::Finish) | Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                return None
            }
            Ok(r) => return Some(r),
            Err(std::sync::mpsc::TryRecvError::Empty) => {
                // parked, not asleep: `Logger::finish` unparks it after its last record, so
                // the session does not wait out the rest of a 2 ms nap at its end
                std::thread::park_timeout(std::time::Duration::from_millis(2));
            }
        }
    }
}

/// A record's message into `buf` (CDR), and its channel, topic and time (None: a record
/// whose channel this log does not have).
#[allow(clippy::too_many_lines)]
fn encode(
    r: &LogRecord,
    c: &Channels,
    model: &Model<6>,
    data: &mut Data<6>,
    buf: &mut Vec<u8>,
) -> Option<(u16, &'static str, u64)> {
    let mut e = Cdr::new(buf);
    Some(match *r {
        LogRecord::Finish => return None,
        LogRecord::Clock { t_ns } => {
            #[allow(clippy::cast_possible_truncation, clippy::cast_possible_wrap)]
            e.i32((t_ns / 1_000_000_000) as i32)
                .u32((t_ns % 1_000_000_000) as u32);
            (c.clock, "/clock", t_ns)
        }
        LogRecord::Joint { t_ns, q, qd, tau } => {
            e.header(t_ns, "base_link").u32(6);
            for n in JOINT_NAMES {
                e.string(n);
            }
            e.f64_seq(&q).f64_seq(&qd).f64_seq(&tau);
            (c.joints, "/joint_states", t_ns)
        }
        LogRecord::Arm {
            t_ns, q, qd, tau, ..
        } => {
            let ch = c.arm?;
            e.header(t_ns, "base_link").u32(2);
            for n in ["shoulder_flexion", "elbow_flexion"] {
                e.string(n);
            }
            e.f64_seq(&q).f64_seq(&qd).f64_seq(&tau);
            (ch, "/patient/arm", t_ns)
        }
        LogRecord::Command { t_ns, tau } => {
            e.header(t_ns, "base_link").u32(6);
            for n in JOINT_NAMES {
                e.string(n);
            }
            e.f64_seq(&[]).f64_seq(&[]).f64_seq(&tau);
            (c.command, "/controller/joint_command", t_ns)
        }
        LogRecord::Ft { t_ns, wrench } => {
            e.header(t_ns, "ft_sensor");
            for x in wrench {
                e.f64(x);
            }
            (c.ft, "/ft_sensor/wrench", t_ns)
        }
        LogRecord::Patient { t_ns, force } => {
            let ch = c.patient?;
            e.header(t_ns, "base_link");
            for x in force {
                e.f64(x);
            }
            for _ in 0..3 {
                e.f64(0.0);
            }
            (ch, "/patient/wrench", t_ns)
        }
        LogRecord::Link {
            t_ns,
            robot_time_s,
            host_time_s,
            round_trip_periods,
            compute_s,
            counter,
            echo,
        } => {
            let ch = c.link?;
            e.header(t_ns, "base_link")
                .f64(robot_time_s)
                .f64(host_time_s)
                .f64(round_trip_periods)
                .f64(compute_s)
                .i32(counter)
                .i32(echo);
            (ch, "/ur/link", t_ns)
        }
        LogRecord::State {
            t_ns,
            mode,
            safety,
            triggered,
            v,
        } => {
            e.header(t_ns, "base_link")
                .string(mode)
                .string(safety)
                .u8(u8::from(triggered));
            for x in v {
                e.f64(x);
            }
            (c.state, "/controller/state", t_ns)
        }
        LogRecord::Event { t_ns, event: ev } => {
            e.header(t_ns, "base_link")
                .string(ev.kind.name())
                .string(ev.reason)
                .f64(ev.value)
                .f64(ev.limit)
                .i32(ev.index)
                .string(ev.from.name())
                .string(ev.to.name())
                .f64(ev.stopping_time_s.unwrap_or(f64::NAN))
                .f64(ev.stopping_distance_m.unwrap_or(f64::NAN));
            (c.events, "/safety/events", t_ns)
        }
        LogRecord::Tf { t_ns, q } => {
            model.forward_kinematics(data, &SVector::from(q));
            e.u32(6);
            for i in 0..6 {
                // parent → child relative transform
                let (pr, pp) = if i == 0 {
                    (nalgebra::Matrix3::identity(), Vector3::zeros())
                } else {
                    (data.rot[i - 1], data.pos[i - 1])
                };
                let rel_r = pr.transpose() * data.rot[i];
                let rel_p = pr.transpose() * (data.pos[i] - pp);
                let parent = if i == 0 {
                    "base_link"
                } else {
                    LINK_NAMES[i - 1]
                };
                e.header(t_ns, parent).string(LINK_NAMES[i]);
                for x in rel_p.iter() {
                    e.f64(*x);
                }
                let qq = UnitQuaternion::from_rotation_matrix(
                    &nalgebra::Rotation3::from_matrix_unchecked(rel_r),
                );
                for x in quat_xyzw(&qq) {
                    e.f64(x);
                }
            }
            (c.tf, "/tf", t_ns)
        }
    })
}

/// The summary with the message counts of this file (the metadata record itself aside).
fn write_summary(
    w: &mut mcap::Writer<Sink>,
    summary: &std::sync::mpsc::Receiver<String>,
    stats: &Stats,
) -> Result<(), SimError> {
    let text = summary.try_recv().unwrap_or_default();
    let text = match serde_json::from_str::<serde_json::Value>(&text) {
        Ok(serde_json::Value::Object(mut m)) => {
            m.insert(
                "messages".to_string(),
                serde_json::to_value(&stats.counts).unwrap_or_default(),
            );
            serde_json::Value::Object(m).to_string()
        }
        _ => text,
    };
    let mut md = BTreeMap::new();
    md.insert("summary".to_string(), text);
    w.write_metadata(&mcap::records::Metadata {
        name: "rehab.summary".to_string(),
        metadata: md,
    })?;
    Ok(())
}

/// One channel read back: log times [ns] and the numeric payload of each message.
pub type ChannelArrays = (Vec<u64>, Vec<Vec<f64>>);

/// Read a log back into arrays per channel (the Rust reader used by tests): for every
/// topic, the log times [ns] and, for JointState, WrenchStamped and ControllerState, the
/// numeric payload (for `/patient/markers`, the hand's centre or the arm's shoulder, elbow
/// and wrist [m]). `/controller/state` rows are: mode code ([`MODE_CODES`]), safety-state
/// code ([`SAFETY_CODES`]), triggered (0/1), then its ten float64 fields in message order.
///
/// # Errors
/// When the file cannot be read or is not MCAP.
pub fn read_counts(path: &Path) -> Result<BTreeMap<String, ChannelArrays>, SimError> {
    read_log(path).map(|r| r.channels)
}

/// A log read back: its channels and, for a file cut short (a killed session), where the
/// reading stopped.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LogRead {
    /// Per topic: log times [ns] and numbers, as [`read_counts`] describes.
    pub channels: BTreeMap<String, ChannelArrays>,
    /// None for a whole file; for one cut short, what was read and where it ended.
    pub truncated: Option<String>,
    /// `/safety/events`, decoded.
    pub events: Vec<EventRow>,
}

/// One `/safety/events` message, decoded (`rehab_msgs/msg/SafetyEvent`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EventRow {
    /// Log time [ns].
    pub t_ns: u64,
    /// What happened (`tcp-speed`, `robot-link`, `at-rest`, …).
    pub kind: String,
    /// In words.
    pub reason: String,
    /// The offending value (the kind's unit).
    pub value: f64,
    /// The limit it broke.
    pub limit: f64,
    /// Axis or joint, −1 if none.
    pub index: i32,
    /// The supervisor's state before.
    pub from: String,
    /// And after.
    pub to: String,
    /// On an `at-rest` event the stop's stopping time [s] (NaN otherwise).
    pub stopping_time_s: f64,
    /// And its stopping distance [m] (NaN otherwise).
    pub stopping_distance_m: f64,
}

fn decode_event(t_ns: u64, d: &[u8]) -> EventRow {
    let mut off = 4;
    rd_u32(d, &mut off);
    rd_u32(d, &mut off);
    rd_string(d, &mut off);
    let kind = rd_str(d, &mut off).to_string();
    let reason = rd_str(d, &mut off).to_string();
    let value = rd_f64(d, &mut off);
    let limit = rd_f64(d, &mut off);
    #[allow(clippy::cast_possible_wrap)]
    let index = rd_u32(d, &mut off) as i32;
    let from = rd_str(d, &mut off).to_string();
    let to = rd_str(d, &mut off).to_string();
    let stopping_time_s = rd_f64(d, &mut off);
    let stopping_distance_m = rd_f64(d, &mut off);
    EventRow {
        t_ns,
        kind,
        reason,
        value,
        limit,
        index,
        from,
        to,
        stopping_time_s,
        stopping_distance_m,
    }
}

/// Read a log back, a file cut short (as a SIGKILL leaves it) up to its last complete
/// record, saying so in [`LogRead::truncated`].
///
/// # Errors
/// [`SimError::Io`] when the file cannot be opened (its kind kept: a missing file is
/// `NotFound`); [`SimError::LogRead`] when it is not MCAP or holds no complete message.
pub fn read_log(path: &Path) -> Result<LogRead, SimError> {
    let bytes = std::fs::read(path).map_err(|e| SimError::Io {
        path: path.display().to_string(),
        err: e,
    })?;
    let bad = |e: &mcap::McapError| SimError::LogRead {
        path: path.display().to_string(),
        reason: e.to_string(),
    };
    let mut out = LogRead::default();
    let mut n = 0u64;
    for m in mcap::MessageStream::new(&bytes).map_err(|e| bad(&e))? {
        match m {
            Ok(m) => {
                n += 1;
                let entry = out.channels.entry(m.channel.topic.clone()).or_default();
                entry.0.push(m.log_time);
                entry.1.push(decode_numbers(&m.channel.topic, &m.data));
                if m.channel.topic == "/safety/events" {
                    out.events.push(decode_event(m.log_time, &m.data));
                }
            }
            Err(e) if n > 0 => {
                out.truncated = Some(format!(
                    "{}: the log ends early ({e}; {} bytes): read up to its last complete chunk, {n} messages",
                    path.display(),
                    bytes.len()
                ));
                break;
            }
            Err(e) => return Err(bad(&e)),
        }
    }
    Ok(out)
}

fn rd_u32(d: &[u8], off: &mut usize) -> u32 {
    while (*off - 4) % 4 != 0 {
        *off += 1;
    }
    let v = d
        .get(*off..*off + 4)
        .map_or(0, |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
    *off += 4;
    v
}

fn rd_f64(d: &[u8], off: &mut usize) -> f64 {
    while (*off - 4) % 8 != 0 {
        *off += 1;
    }
    let v = d.get(*off..*off + 8).map_or(f64::NAN, |b| {
        f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]])
    });
    *off += 8;
    v
}

fn rd_string(d: &[u8], off: &mut usize) {
    let n = rd_u32(d, off) as usize;
    *off += n;
}

/// (parent, child) pairs of `/tf_static`, and topic → whether it offers a QoS profile.
pub type StaticFrames = (Vec<(String, String)>, BTreeMap<String, bool>);

/// The fixed frames of a log's `/tf_static` as (parent, child) pairs, and every channel's
/// `offered_qos_profiles` presence (topic → has it). For tests and tools.
///
/// # Errors
/// When the file cannot be read or is not MCAP.
pub fn read_static_frames(path: &Path) -> Result<StaticFrames, SimError> {
    let bytes = std::fs::read(path).map_err(|e| SimError::Io {
        path: path.display().to_string(),
        err: e,
    })?;
    let mut frames = Vec::new();
    let mut qos = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes)? {
        let m = m?;
        qos.insert(
            m.channel.topic.clone(),
            m.channel.metadata.contains_key("offered_qos_profiles"),
        );
        if m.channel.topic == "/tf_static" {
            let d = &m.data;
            let mut off = 4;
            let n = rd_u32(d, &mut off);
            for _ in 0..n {
                rd_u32(d, &mut off);
                rd_u32(d, &mut off);
                let parent = rd_str(d, &mut off).to_string();
                let child = rd_str(d, &mut off).to_string();
                for _ in 0..7 {
                    rd_f64(d, &mut off);
                }
                frames.push((parent, child));
            }
        }
    }
    Ok((frames, qos))
}

/// A CDR string's text (without its terminating NUL).
fn rd_str<'a>(d: &'a [u8], off: &mut usize) -> &'a str {
    let n = rd_u32(d, off) as usize;
    let s = d
        .get(*off..*off + n.saturating_sub(1))
        .and_then(|b| std::str::from_utf8(b).ok())
        .unwrap_or("");
    *off += n;
    s
}

/// Codes of the mode and safety-state names in `/controller/state` (−1: unknown).
pub const MODE_CODES: [&str; 5] = [
    "passive",
    "active-assisted",
    "resistive",
    "error-amplification",
    "counterbalance",
];
/// Codes of the safety states in `/controller/state`.
pub const SAFETY_CODES: [&str; 5] = ["normal", "protective-stop", "braked", "hold", "passive"];

#[allow(clippy::cast_precision_loss)]
fn code(names: &[&str], s: &str) -> f64 {
    names
        .iter()
        .position(|n| *n == s)
        .map_or(-1.0, |i| i as f64)
}

/// `/patient/markers`' first marker: a hand sphere's centre (3 numbers), or the arm's
/// shoulder, elbow and wrist (9) [m, base_link].
fn decode_patient_markers(d: &[u8], off: &mut usize, out: &mut Vec<f64>) {
    if rd_u32(d, off) == 0 {
        return;
    }
    rd_u32(d, off);
    rd_u32(d, off);
    rd_string(d, off);
    rd_string(d, off);
    rd_u32(d, off);
    let kind = rd_u32(d, off);
    rd_u32(d, off);
    let position = [rd_f64(d, off), rd_f64(d, off), rd_f64(d, off)];
    for _ in 0..7 {
        rd_f64(d, off); // orientation, scale
    }
    for _ in 0..6 {
        rd_u32(d, off); // colour (4 float32), lifetime
    }
    *off += 1; // frame_locked
    let n = rd_u32(d, off);
    #[allow(clippy::cast_possible_wrap)]
    if kind as i32 == SPHERE {
        out.extend(position);
    } else {
        for _ in 0..3 * n {
            out.push(rd_f64(d, off));
        }
    }
}

fn decode_numbers(topic: &str, d: &[u8]) -> Vec<f64> {
    let mut off = 4;
    let mut out = Vec::new();
    match topic {
        "/joint_states" | "/controller/joint_command" | "/patient/arm" => {
            rd_u32(d, &mut off);
            rd_u32(d, &mut off);
            rd_string(d, &mut off);
            let n = rd_u32(d, &mut off);
            for _ in 0..n {
                rd_string(d, &mut off);
            }
            for _ in 0..3 {
                let k = rd_u32(d, &mut off);
                for _ in 0..k {
                    out.push(rd_f64(d, &mut off));
                }
            }
        }
        "/ft_sensor/wrench" | "/patient/wrench" => {
            rd_u32(d, &mut off);
            rd_u32(d, &mut off);
            rd_string(d, &mut off);
            for _ in 0..6 {
                out.push(rd_f64(d, &mut off));
            }
        }
        "/controller/state" => {
            rd_u32(d, &mut off);
            rd_u32(d, &mut off);
            rd_string(d, &mut off);
            out.push(code(&MODE_CODES, rd_str(d, &mut off)));
            out.push(code(&SAFETY_CODES, rd_str(d, &mut off)));
            out.push(f64::from(d.get(off).copied().unwrap_or(0)));
            off += 1;
            for _ in 0..10 {
                out.push(rd_f64(d, &mut off));
            }
        }
        "/patient/markers" => decode_patient_markers(d, &mut off, &mut out),
        "/ur/link" => {
            rd_u32(d, &mut off);
            rd_u32(d, &mut off);
            rd_string(d, &mut off);
            for _ in 0..4 {
                out.push(rd_f64(d, &mut off));
            }
            for _ in 0..2 {
                #[allow(clippy::cast_possible_wrap)]
                out.push(f64::from(rd_u32(d, &mut off) as i32));
            }
        }
        _ => {}
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn zstd_works_in_parallel_only_on_cores_the_session_leaves_free() {
        assert_eq!(super::zstd_workers(1), 0);
        assert_eq!(super::zstd_workers(2), 0);
        assert_eq!(super::zstd_workers(3), 1);
        assert_eq!(super::zstd_workers(16), 14);
    }
}
