//! Minimal little-endian CDR (XCDR1) encoding of the ROS 2 messages the session logs, and
//! their ros2msg schema texts (with every dependency embedded, as rosbag2's MCAP storage
//! writes them). Alignment is relative to the byte after the 4-byte encapsulation header.

/// A CDR encoder over a reusable buffer.
pub struct Cdr<'a> {
    buf: &'a mut Vec<u8>,
}

impl<'a> Cdr<'a> {
    /// Start a message (clears the buffer, writes the encapsulation header).
    pub fn new(buf: &'a mut Vec<u8>) -> Self {
        buf.clear();
        buf.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
        Self { buf }
    }

    fn align(&mut self, n: usize) {
        while (self.buf.len() - 4) % n != 0 {
            self.buf.push(0);
        }
    }

    /// int32.
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// uint32.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// uint8 / bool.
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.buf.push(v);
        self
    }

    /// float32.
    pub fn f32(&mut self, v: f32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// float64.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// string (length with the terminating NUL).
    pub fn string(&mut self, s: &str) -> &mut Self {
        #[allow(clippy::cast_possible_truncation)]
        self.u32((s.len() + 1) as u32);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        self
    }

    /// float64[] (unbounded sequence).
    pub fn f64_seq(&mut self, v: &[f64]) -> &mut Self {
        #[allow(clippy::cast_possible_truncation)]
        self.u32(v.len() as u32);
        for x in v {
            self.f64(*x);
        }
        self
    }

    /// std_msgs/Header with a stamp in nanoseconds of simulated time.
    pub fn header(&mut self, t_ns: u64, frame_id: &str) -> &mut Self {
        #[allow(clippy::cast_possible_truncation, clippy::cast_possible_wrap)]
        let sec = (t_ns / 1_000_000_000) as i32;
        #[allow(clippy::cast_possible_truncation)]
        let nsec = (t_ns % 1_000_000_000) as u32;
        self.i32(sec).u32(nsec).string(frame_id)
    }
}

const SEP: &str =
    "================================================================================\n";

fn with_deps(main: &str, deps: &[(&str, &str)]) -> String {
    let mut s = String::from(main);
    for (name, text) in deps {
        s.push_str(SEP);
        s.push_str("MSG: ");
        s.push_str(name);
        s.push('\n');
        s.push_str(text);
    }
    s
}

const TIME: (&str, &str) = ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n");
const HEADER: (&str, &str) = (
    "std_msgs/Header",
    "builtin_interfaces/Time stamp\nstring frame_id\n",
);
const VECTOR3: (&str, &str) = ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n");
const QUAT: (&str, &str) = (
    "geometry_msgs/Quaternion",
    "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
);
const POINT: (&str, &str) = ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n");

/// (schema name, ros2msg text) of every message type logged.
#[must_use]
pub fn schemas() -> Vec<(&'static str, String)> {
    vec![
        ("std_msgs/msg/String", "string data\n".to_string()),
        ("sensor_msgs/msg/JointState", with_deps("std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n", &[HEADER, TIME])),
        ("geometry_msgs/msg/WrenchStamped", with_deps("std_msgs/Header header\ngeometry_msgs/Wrench wrench\n", &[HEADER, TIME, ("geometry_msgs/Wrench", "geometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque\n"), VECTOR3])),
        ("tf2_msgs/msg/TFMessage", with_deps("geometry_msgs/TransformStamped[] transforms\n", &[("geometry_msgs/TransformStamped", "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n"), HEADER, TIME, ("geometry_msgs/Transform", "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n"), VECTOR3, QUAT])),
        ("nav_msgs/msg/Path", with_deps("std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n", &[HEADER, TIME, ("geometry_msgs/PoseStamped", "std_msgs/Header header\ngeometry_msgs/Pose pose\n"), ("geometry_msgs/Pose", "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"), POINT, QUAT])),
        ("rehab_msgs/msg/ControllerState", with_deps(CONTROLLER_STATE, &[HEADER, TIME])),
        ("rehab_msgs/msg/SafetyEvent", with_deps(SAFETY_EVENT, &[HEADER, TIME])),
        ("rosgraph_msgs/msg/Clock", with_deps("builtin_interfaces/Time clock\n", &[TIME])),
        ("rehab_msgs/msg/RobotLink", with_deps(ROBOT_LINK, &[HEADER, TIME])),
        ("visualization_msgs/msg/MarkerArray", with_deps("Marker[] markers\n", &[("visualization_msgs/Marker", MARKER), HEADER, TIME, ("geometry_msgs/Pose", "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"), POINT, QUAT, VECTOR3, ("std_msgs/ColorRGBA", "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n"), ("builtin_interfaces/Duration", "int32 sec\nuint32 nanosec\n"), ("sensor_msgs/CompressedImage", "std_msgs/Header header\nstring format\nuint8[] data\n"), ("visualization_msgs/UVCoordinate", "float32 u\nfloat32 v\n"), ("visualization_msgs/MeshFile", "string filename\nuint8[] data\n")])),
    ]
}

/// visualization_msgs/msg/Marker as ROS 2 Humble and later define it (the fields after
/// `colors` came with Humble; rehab writes them empty).
pub const MARKER: &str = "\
int32 ARROW=0
int32 CUBE=1
int32 SPHERE=2
int32 CYLINDER=3
int32 LINE_STRIP=4
int32 LINE_LIST=5
int32 CUBE_LIST=6
int32 SPHERE_LIST=7
int32 POINTS=8
int32 TEXT_VIEW_FACING=9
int32 MESH_RESOURCE=10
int32 TRIANGLE_LIST=11
int32 ADD=0
int32 MODIFY=0
int32 DELETE=2
int32 DELETEALL=3
std_msgs/Header header
string ns
int32 id
int32 type
int32 action
geometry_msgs/Pose pose
geometry_msgs/Vector3 scale
std_msgs/ColorRGBA color
builtin_interfaces/Duration lifetime
bool frame_locked
geometry_msgs/Point[] points
std_msgs/ColorRGBA[] colors
string texture_resource
sensor_msgs/CompressedImage texture
UVCoordinate[] uv_coordinates
string text
string mesh_resource
MeshFile mesh_file
bool mesh_use_embedded_materials
";

/// rehab_msgs/msg/ControllerState, with units.
pub const CONTROLLER_STATE: &str = "\
std_msgs/Header header
string mode                 # therapy mode
string safety_state         # supervisor state
bool triggered              # triggered assistance on
float64 force_reference     # N, force reference tracked along the path
float64 patient_force       # N, patient force along the path tangent
float64 control_force       # N, robot force along the tangent u_f
float64 total_force         # N, patient + robot along the tangent
float64 radial_error        # m, r_ref - r (Blokkum eq. 5.6)
float64 plane_error         # m, out of the circle plane
float64 phase               # rad, angle on the circle
float64 tangential_speed    # m/s
float64 alpha               # 1, Moughamir weight (1 when unused)
float64 stability_margin    # 1, 1 - kp/kp_crit of the guard (NaN when unused)
";

/// rehab_msgs/msg/RobotLink, with units: one RTDE cycle of a session on a UR.
pub const ROBOT_LINK: &str = "\
std_msgs/Header header      # stamp: the robot's timestamp since the session's start
float64 robot_time          # s, the package's `timestamp` (the controller's clock)
float64 host_time           # s, the host's monotonic clock at the package, since connecting
float64 round_trip          # periods, packages from a command to its echo (1: in time)
float64 compute_time        # s, on the PC: the package in to the command out
int32 counter               # the command counter sent
int32 echo                  # the counter the robot program last applied
";

/// rehab_msgs/msg/SafetyEvent, with units.
pub const SAFETY_EVENT: &str = "\
std_msgs/Header header
string kind                 # what happened
string reason               # in words
float64 value               # the offending value (N, N m, rad/s, m/s or m)
float64 limit               # the limit it broke, same unit
int32 index                 # axis or joint, -1 if none
string from_state
string to_state
float64 stopping_time_s     # s, on an at-rest event: from the stop's first event to rest (NaN otherwise)
float64 stopping_distance_m # m, on an at-rest event: the TCP's travel in that time (NaN otherwise)
";
