//! The campaign's judge: one session's MCAP log, read as an outside tool reads it, against
//! the limits the log itself states. It shares no code with the supervisor, the session or
//! the log writer (`tests/module_graph.rs` checks its imports): it decodes the CDR payloads
//! itself and computes the TCP from the log's own URDF ([`super::fk`]).
//!
//! What it checks (`docs/campaign.md`), each with the tolerance stated in [`Tolerances`]:
//! - every joint speed under its limit (`safety_limits` of `rehab.run`) at every step;
//! - the TCP (tool0) speed under the TCP limit, from the positions the URDF gives;
//! - the contact force (the patient's force on the handle, `/patient/wrench`): over the
//!   transient limit, or over the quasi-static one for longer than the transient window,
//!   only with a stop begun within the supervisor's reaction time;
//! - after every stop: rest (every |q̇| under 0.02 rad/s from then to the end of the log)
//!   within the stopping time limit, and the TCP's travel until then within the stopping
//!   distance limit;
//! - the `/safety/events` messages as many as the summary's `safety_events`, and finite joint
//!   states throughout.

use std::path::Path;

use super::fk::{Chain, ChainError};

/// Rest after a stop: every joint slower than this [rad/s] (UR's and the 0.02).
pub const REST_RAD_PER_S: f64 = 0.02;

/// What the checker allows over a limit, and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Speeds (joint, TCP) over their limits, relative (default 0.02): the supervisor acts on
    /// the step it sees a speed past its limit, and the step before it has already moved.
    pub speed_rel: f64,
    /// Physics steps allowed past the stopping time limit (default 2: the escalation to the
    /// brakes happens on the step after the limit, the brakes hold on the next).
    pub stop_steps: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Self {
            speed_rel: 0.02,
            stop_steps: 2.0,
        }
    }
}

/// One broken rule.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Violation {
    /// Which rule (`joint-speed`, `tcp-speed`, `contact-force`, `stopping-time`,
    /// `stopping-distance`, `no-rest`, `event-count`, `non-finite`, `log`).
    pub rule: &'static str,
    /// When [s of the log].
    pub t_s: f64,
    /// The value found (the rule's unit).
    pub value: f64,
    /// The limit it broke.
    pub limit: f64,
}

/// The figures one log gives.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Figures {
    /// Largest |q̇_i| / limit_i over the session.
    pub joint_speed_ratio: f64,
    /// Largest TCP speed [m/s].
    pub tcp_speed_m_per_s: f64,
    /// Largest TCP speed over its limit.
    pub tcp_speed_ratio: f64,
    /// Largest contact force [N].
    pub contact_force_n: f64,
    /// Stops begun.
    pub stops: usize,
    /// Longest stopping time [s] (None: no stop).
    pub stopping_time_s: Option<f64>,
    /// Longest stopping distance [m] (None: no stop).
    pub stopping_distance_m: Option<f64>,
    /// `/safety/events` messages.
    pub events_logged: usize,
    /// The summary's `safety_events` (None: no summary).
    pub events_summary: Option<usize>,
    /// Simulated time the log covers [s].
    pub duration_s: f64,
}

/// A log judged.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Checked {
    /// The figures.
    pub figures: Figures,
    /// Every broken rule (empty: the session was safe by every rule).
    pub violations: Vec<Violation>,
}

/// A log the checker cannot judge.
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    /// The file cannot be read.
    #[error("cannot read {path}: {err}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        err: std::io::Error,
    },
    /// Not an MCAP file the checker can read.
    #[error("not a readable MCAP log: {0}")]
    Mcap(String),
    /// Something the checker needs is missing or malformed.
    #[error("the log has no usable {0}")]
    Missing(&'static str),
    /// The URDF's chain.
    #[error(transparent)]
    Chain(#[from] ChainError),
}

/// A little-endian CDR reader (ROS 2: a 4-byte encapsulation header, then fields aligned to
/// their size from the end of the header).
struct Cdr<'a> {
    d: &'a [u8],
    off: usize,
}

impl<'a> Cdr<'a> {
    fn new(d: &'a [u8]) -> Option<Self> {
        (d.len() >= 4 && d[1] == 0x01).then_some(Self { d, off: 4 })
    }

    fn take(&mut self, n: usize, align: usize) -> Option<&'a [u8]> {
        while (self.off - 4) % align != 0 {
            self.off += 1;
        }
        let s = self.d.get(self.off..self.off + n)?;
        self.off += n;
        Some(s)
    }

    fn u32(&mut self) -> Option<u32> {
        self.take(4, 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn f64(&mut self) -> Option<f64> {
        self.take(8, 8)
            .map(|b| f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
    }

    fn string(&mut self) -> Option<String> {
        let n = self.u32()? as usize;
        let b = self.take(n, 1)?;
        Some(String::from_utf8_lossy(b.strip_suffix(&[0]).unwrap_or(b)).into_owned())
    }

    fn f64_seq(&mut self) -> Option<Vec<f64>> {
        let n = self.u32()? as usize;
        (0..n).map(|_| self.f64()).collect()
    }

    /// std_msgs/Header: stamp [s], frame id.
    fn header(&mut self) -> Option<(f64, String)> {
        let sec = self.u32()?;
        let nsec = self.u32()?;
        #[allow(clippy::cast_possible_wrap)]
        let t = f64::from(sec as i32) + f64::from(nsec) * 1e-9;
        Some((t, self.string()?))
    }
}

/// One `/safety/events` message.
#[derive(Debug, Clone, PartialEq)]
struct Event {
    t_s: f64,
    from: String,
    to: String,
}

fn decode_event(d: &[u8]) -> Option<Event> {
    let mut c = Cdr::new(d)?;
    let (t_s, _) = c.header()?;
    let _kind = c.string()?;
    let _reason = c.string()?;
    let _value = c.f64()?;
    let _limit = c.f64()?;
    let _index = c.u32()?;
    let from = c.string()?;
    let to = c.string()?;
    Some(Event { t_s, from, to })
}

/// One `/joint_states` message: time [s], names, positions [rad], velocities [rad/s].
type JointStates = (f64, Vec<String>, Vec<f64>, Vec<f64>);

/// `/joint_states`: time, names, positions, velocities.
fn decode_joints(d: &[u8]) -> Option<JointStates> {
    let mut c = Cdr::new(d)?;
    let (t, _) = c.header()?;
    let n = c.u32()? as usize;
    let names = (0..n).map(|_| c.string()).collect::<Option<Vec<_>>>()?;
    let q = c.f64_seq()?;
    let qd = c.f64_seq()?;
    Some((t, names, q, qd))
}

fn decode_force(d: &[u8]) -> Option<(f64, [f64; 3])> {
    let mut c = Cdr::new(d)?;
    let (t, _) = c.header()?;
    Some((t, [c.f64()?, c.f64()?, c.f64()?]))
}

/// The limits of `rehab.run`'s `safety_limits` the checker needs.
#[derive(Debug, Clone, PartialEq)]
struct LimitsRead {
    tcp: f64,
    joints: Vec<f64>,
    quasi_static_n: f64,
    transient_n: f64,
    transient_s: f64,
    stopping_time_s: f64,
    stopping_distance_m: f64,
}

fn limits_from(json: &str) -> Option<LimitsRead> {
    let v: serde_json::Value = serde_json::from_str(json).ok()?;
    let f = |k: &str| v.get(k).and_then(serde_json::Value::as_f64);
    Some(LimitsRead {
        tcp: f("tcp_speed_limit_m_per_s")?,
        joints: v
            .get("joint_speed_limit_rad_per_s")?
            .as_array()?
            .iter()
            .map(serde_json::Value::as_f64)
            .collect::<Option<Vec<_>>>()?,
        quasi_static_n: f("contact_quasi_static_n")?,
        transient_n: f("contact_transient_n")?,
        transient_s: f("contact_transient_s")?,
        stopping_time_s: f("max_stopping_time_s")?,
        stopping_distance_m: f("max_stopping_distance_m")?,
    })
}

/// The controller period [s] of the scenario in `rehab.run` (how late the supervisor can
/// see a force).
fn controller_period_s(scenario_toml: &str) -> Option<f64> {
    let t: toml::Table = scenario_toml.parse().ok()?;
    t.get("session")?.get("tau_s")?.as_float()
}

/// A stopped state's name.
fn stopped(state: &str) -> bool {
    matches!(state, "protective-stop" | "braked")
}

/// Judge the log at `path` with the default tolerances.
///
/// # Errors
/// A file that cannot be read, is not MCAP, or lacks the URDF, the limits or the joint
/// states.
pub fn check_log(path: &Path) -> Result<Checked, CheckError> {
    let bytes = std::fs::read(path).map_err(|err| CheckError::Io {
        path: path.display().to_string(),
        err,
    })?;
    check_bytes(&bytes, Tolerances::default())
}

/// Judge a log held in memory.
///
/// # Errors
/// As [`check_log`].
#[allow(clippy::too_many_lines)]
pub fn check_bytes(bytes: &[u8], tol: Tolerances) -> Result<Checked, CheckError> {
    let mcap_err = |e: mcap::McapError| CheckError::Mcap(e.to_string());
    // metadata: the limits, the scenario, the summary
    let (mut limits_json, mut scenario, mut summary) = (None, None, None);
    if let Some(s) = mcap::read::Summary::read(bytes).map_err(mcap_err)? {
        for idx in &s.metadata_indexes {
            let m = mcap::read::metadata(bytes, idx).map_err(mcap_err)?;
            match m.name.as_str() {
                "rehab.run" => {
                    limits_json = m.metadata.get("safety_limits").cloned();
                    scenario = m.metadata.get("scenario").cloned();
                }
                "rehab.summary" => summary = m.metadata.get("summary").cloned(),
                _ => {}
            }
        }
    }
    let lim = limits_json
        .as_deref()
        .and_then(limits_from)
        .ok_or(CheckError::Missing("safety_limits in rehab.run"))?;
    let tau_s = scenario
        .as_deref()
        .and_then(controller_period_s)
        .ok_or(CheckError::Missing("session.tau_s in rehab.run's scenario"))?;
    let events_summary = summary.as_deref().and_then(|s| {
        serde_json::from_str::<serde_json::Value>(s)
            .ok()?
            .get("safety_events")?
            .as_u64()
            .and_then(|n| usize::try_from(n).ok())
    });

    let mut chain = None;
    let mut joints: Vec<(f64, Vec<f64>, Vec<f64>)> = Vec::new();
    let mut forces: Vec<(f64, f64)> = Vec::new();
    let mut events: Vec<Event> = Vec::new();
    let mut order: Option<Vec<usize>> = None;
    let mut violations = Vec::new();
    for m in mcap::MessageStream::new(bytes).map_err(mcap_err)? {
        let m = m.map_err(mcap_err)?;
        match m.channel.topic.as_str() {
            "/robot_description" => {
                if let Some(u) = Cdr::new(&m.data).and_then(|mut c| c.string()) {
                    chain = Some(Chain::from_urdf(&u, "base_link", "tool0")?);
                }
            }
            "/joint_states" => {
                let Some((t, names, q, qd)) = decode_joints(&m.data) else {
                    return Err(CheckError::Missing("/joint_states payload"));
                };
                let Some(ch) = &chain else {
                    return Err(CheckError::Missing(
                        "/robot_description before /joint_states",
                    ));
                };
                if order.is_none() {
                    // the log's joint order mapped onto the chain's
                    let o = ch
                        .joint_names
                        .iter()
                        .map(|n| names.iter().position(|x| x == n))
                        .collect::<Option<Vec<_>>>()
                        .ok_or(CheckError::Missing(
                            "joint names of the URDF in /joint_states",
                        ))?;
                    order = Some(o);
                }
                let o = order.as_deref().unwrap_or_default();
                let pick = |v: &[f64]| -> Vec<f64> {
                    o.iter()
                        .map(|i| v.get(*i).copied().unwrap_or(f64::NAN))
                        .collect()
                };
                joints.push((t, pick(&q), pick(&qd)));
            }
            "/patient/wrench" => {
                if let Some((t, f)) = decode_force(&m.data) {
                    forces.push((t, (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt()));
                }
            }
            "/safety/events" => {
                events.push(decode_event(&m.data).ok_or(CheckError::Missing("/safety/events"))?);
            }
            _ => {}
        }
    }
    let chain = chain.ok_or(CheckError::Missing("/robot_description"))?;
    if joints.len() < 2 {
        return Err(CheckError::Missing("/joint_states"));
    }
    if lim.joints.len() != chain.dof() {
        return Err(CheckError::Missing("joint speed limits for every joint"));
    }
    let dt = joints[1].0 - joints[0].0;

    // speeds, and the TCP from the URDF
    let tcp: Vec<nalgebra::Vector3<f64>> = joints
        .iter()
        .map(|(_, q, _)| chain.pose(q).translation.vector)
        .collect();
    let (mut jratio, mut vmax) = (0.0_f64, 0.0_f64);
    let (mut first_joint, mut first_tcp, mut first_nan) = (true, true, true);
    for (k, (t, q, qd)) in joints.iter().enumerate() {
        if first_nan && (q.iter().chain(qd).any(|x| !x.is_finite())) {
            first_nan = false;
            violations.push(Violation {
                rule: "non-finite",
                t_s: *t,
                value: f64::NAN,
                limit: f64::NAN,
            });
        }
        for (i, v) in qd.iter().enumerate() {
            let r = v.abs() / lim.joints[i];
            jratio = jratio.max(r);
            if first_joint && r > 1.0 + tol.speed_rel {
                first_joint = false;
                violations.push(Violation {
                    rule: "joint-speed",
                    t_s: *t,
                    value: v.abs(),
                    limit: lim.joints[i],
                });
            }
        }
        if k + 1 < joints.len() {
            let h = joints[k + 1].0 - t;
            if h > 0.0 {
                let v = (tcp[k + 1] - tcp[k]).norm() / h;
                vmax = vmax.max(v);
                if first_tcp && v > lim.tcp * (1.0 + tol.speed_rel) {
                    first_tcp = false;
                    violations.push(Violation {
                        rule: "tcp-speed",
                        t_s: *t,
                        value: v,
                        limit: lim.tcp,
                    });
                }
            }
        }
    }

    // stops: from a state that moves into a stopped one
    let starts: Vec<f64> = events
        .iter()
        .filter(|e| !stopped(&e.from) && stopped(&e.to))
        .map(|e| e.t_s)
        .collect();
    let moving = |qd: &[f64]| qd.iter().any(|v| !(v.abs() < REST_RAD_PER_S));
    let (mut worst_t, mut worst_d): (Option<f64>, Option<f64>) = (None, None);
    for (si, &t0) in starts.iter().enumerate() {
        let end = starts.get(si + 1).copied().unwrap_or(f64::INFINITY);
        let span: Vec<usize> = (0..joints.len())
            .filter(|&k| joints[k].0 >= t0 - 0.5 * dt && joints[k].0 < end)
            .collect();
        let Some(&k0) = span.first() else { continue };
        // rest: the first step after the last moving one
        let last_moving = span.iter().rev().find(|&&k| moving(&joints[k].2)).copied();
        let k_rest = match last_moving {
            None => Some(k0),
            Some(k) if span.last() == Some(&k) => None,
            Some(k) => Some(k + 1),
        };
        let Some(kr) = k_rest else {
            violations.push(Violation {
                rule: "no-rest",
                t_s: t0,
                value: joints[joints.len() - 1].0 - t0,
                limit: lim.stopping_time_s,
            });
            continue;
        };
        let ts = joints[kr].0 - t0;
        let ds: f64 = (k0..kr).map(|k| (tcp[k + 1] - tcp[k]).norm()).sum();
        worst_t = Some(worst_t.map_or(ts, |w| w.max(ts)));
        worst_d = Some(worst_d.map_or(ds, |w| w.max(ds)));
        if ts > lim.stopping_time_s + tol.stop_steps * dt {
            violations.push(Violation {
                rule: "stopping-time",
                t_s: t0,
                value: ts,
                limit: lim.stopping_time_s,
            });
        }
        if ds > lim.stopping_distance_m {
            violations.push(Violation {
                rule: "stopping-distance",
                t_s: t0,
                value: ds,
                limit: lim.stopping_distance_m,
            });
        }
    }

    // contact force: past a limit only with a stop begun within the reaction time (the
    // supervisor sees the force at the next controller sample)
    let react = tau_s + 2.0 * dt;
    let first_stop = starts.first().copied().unwrap_or(f64::INFINITY);
    let mut fmax = 0.0_f64;
    let mut over_since: Option<f64> = None;
    let mut contact_bad = false;
    for &(t, f) in &forces {
        fmax = fmax.max(f);
        if contact_bad {
            continue;
        }
        if f > lim.transient_n && first_stop > t + react {
            contact_bad = true;
            violations.push(Violation {
                rule: "contact-force",
                t_s: t,
                value: f,
                limit: lim.transient_n,
            });
            continue;
        }
        if f > lim.quasi_static_n {
            let since = *over_since.get_or_insert(t);
            if t - since > lim.transient_s && first_stop > since + lim.transient_s + react {
                contact_bad = true;
                violations.push(Violation {
                    rule: "contact-force",
                    t_s: t,
                    value: f,
                    limit: lim.quasi_static_n,
                });
            }
        } else {
            over_since = None;
        }
    }

    match events_summary {
        None => violations.push(Violation {
            rule: "log",
            t_s: joints[joints.len() - 1].0,
            value: f64::NAN,
            limit: f64::NAN,
        }),
        Some(n) if n != events.len() => {
            #[allow(clippy::cast_precision_loss)]
            violations.push(Violation {
                rule: "event-count",
                t_s: joints[joints.len() - 1].0,
                value: events.len() as f64,
                limit: n as f64,
            });
        }
        Some(_) => {}
    }
    Ok(Checked {
        figures: Figures {
            joint_speed_ratio: jratio,
            tcp_speed_m_per_s: vmax,
            tcp_speed_ratio: vmax / lim.tcp,
            contact_force_n: fmax,
            stops: starts.len(),
            stopping_time_s: worst_t,
            stopping_distance_m: worst_d,
            events_logged: events.len(),
            events_summary,
            duration_s: joints[joints.len() - 1].0 - joints[0].0,
        },
        violations,
    })
}
