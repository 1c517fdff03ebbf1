//! The observers of the session loop ([`crate::engine`]): the MCAP log, the statistics every
//! kind shares, the progress callback and the stop flag. They watch; none changes a command.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use rehab_core::safety::supervisor::{EventKind, SafetyState};

use crate::engine::{Observer, StepRecord};
use crate::log::{LogRecord, Logger};

/// Every joint below this speed is "at rest" [rad/s] (the supervisor's own threshold).
pub use rehab_core::safety::supervisor::REST_SPEED_RAD_PER_S;

/// Writes every step to the MCAP log: `/joint_states`, `/patient/wrench`, `/patient/arm`
/// and `/tf` (every `tf_every` steps) at the physics rate; `/ft_sensor/wrench`,
/// `/controller/joint_command` and `/controller/state` at each sample; every supervisor
/// event on `/safety/events` as it happens; `/clock` with every `/tf`.
pub struct LogObserver {
    /// The writer.
    pub logger: Logger,
    /// /tf every this many steps.
    pub tf_every: u64,
    /// False once a record could not be handed over (the session stops).
    pub ok: bool,
}

impl Observer for LogObserver {
    fn step(&mut self, r: &StepRecord<'_>) -> bool {
        let lg = &mut self.logger;
        let t_ns = r.t_ns;
        let mut ok = lg.log(LogRecord::Joint {
            t_ns,
            q: r.q.into(),
            qd: r.qd.into(),
            tau: r.tau_nm.into(),
        });
        // a real robot's patient is not known: no /patient/wrench (the load is NaN)
        if r.load_n.iter().all(|x| x.is_finite()) {
            ok &= lg.log(LogRecord::Patient {
                t_ns,
                force: r.load_n.into(),
            });
        }
        if let Some(l) = r.link {
            ok &= lg.log(LogRecord::Link {
                t_ns,
                robot_time_s: l.robot_time_s,
                host_time_s: l.host_time_s,
                round_trip_periods: l.round_trip_periods,
                compute_s: l.compute_s,
                counter: l.counter,
                echo: l.echo,
            });
        }
        if let Some(a) = r.arm {
            ok &= lg.log(LogRecord::Arm {
                t_ns,
                q: a.q,
                qd: a.qd,
                tau: a.tau,
                joints_m: a.joints_m,
            });
        }
        if r.k % self.tf_every.max(1) == 0 {
            ok &= lg.log(LogRecord::Clock { t_ns });
            ok &= lg.log(LogRecord::Tf {
                t_ns,
                q: r.q.into(),
            });
        }
        if let Some(s) = r.sample {
            let f = s.ft_sensor_n;
            ok &= lg.log(LogRecord::Ft {
                t_ns,
                wrench: [f.x, f.y, f.z, 0.0, 0.0, 0.0],
            });
            ok &= lg.log(LogRecord::Command {
                t_ns,
                tau: s.command_nm.into(),
            });
            ok &= lg.log(LogRecord::State {
                t_ns,
                mode: s.law.mode,
                safety: r.safety.state.name(),
                triggered: s.law.triggered,
                v: s.law.fields(),
            });
        }
        if r.safety.new_events > 0 {
            let listed = r.supervisor.events().count();
            let new = (r.safety.new_events as usize).min(listed);
            for e in r.supervisor.events().skip(listed - new) {
                ok &= lg.log(LogRecord::Event { t_ns, event: *e });
            }
        }
        self.ok &= ok;
        self.ok
    }
}

/// The statistics every kind shares: peak joint and TCP speeds, events, the first stop and
/// the time the arm took to come to rest after it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SafetyStats {
    /// Peak joint speed [rad/s].
    pub peak_joint_speed_rad_per_s: f64,
    /// Peak TCP speed [m/s].
    pub peak_tcp_speed_m_per_s: f64,
    /// Events logged.
    pub events: usize,
    /// First step out of `Normal` [s].
    pub stopped_at_s: Option<f64>,
    /// Last time after the stop at which a joint moved at ≥ [`REST_SPEED_RAD_PER_S`] [s].
    pub last_moving_s: Option<f64>,
    /// Time of the last step [s].
    pub end_s: f64,
    /// Physics step [s] (the last step's spacing).
    pub dt_s: f64,
    /// Time the limiter scaled the command [s].
    pub time_limited_s: f64,
    /// The longest stopping time of a stop that came to rest [s].
    pub worst_stopping_time_s: Option<f64>,
    /// The longest stopping distance of a stop that came to rest [m].
    pub worst_stopping_distance_m: Option<f64>,
    /// The largest disagreement of the force-consistency check [N] (None: not checked).
    pub peak_sensor_drift_n: Option<f64>,
}

impl SafetyStats {
    /// From the stop until every joint stayed below [`REST_SPEED_RAD_PER_S`] [s]; `None`
    /// without a stop, or when a joint still moved at the last step.
    #[must_use]
    pub fn rest_after_stop_s(&self) -> Option<f64> {
        let stop = self.stopped_at_s?;
        match self.last_moving_s {
            None => Some(0.0),
            Some(t) if t + self.dt_s * 0.5 >= self.end_s => None,
            Some(t) => Some(t - stop + self.dt_s),
        }
    }
}

impl Observer for SafetyStats {
    fn step(&mut self, r: &StepRecord<'_>) -> bool {
        let peak = r.qd.abs().max();
        self.peak_joint_speed_rad_per_s = self.peak_joint_speed_rad_per_s.max(peak);
        self.peak_tcp_speed_m_per_s = self.peak_tcp_speed_m_per_s.max(r.safety.tcp_speed_m_per_s);
        self.events += r.safety.new_events as usize;
        if r.limited {
            self.time_limited_s += r.t_s - self.end_s;
        }
        if r.supervisor.config().max_sensor_drift_n > 0.0 {
            let d = r.supervisor.sensor_drift_n();
            self.peak_sensor_drift_n = Some(self.peak_sensor_drift_n.map_or(d, |p| p.max(d)));
        }
        if r.safety.new_events > 0 {
            let listed = r.supervisor.events().count();
            let new = (r.safety.new_events as usize).min(listed);
            for e in r.supervisor.events().skip(listed - new) {
                if e.kind == EventKind::AtRest {
                    let max = |a: Option<f64>, b: Option<f64>| match (a, b) {
                        (Some(a), Some(b)) => Some(a.max(b)),
                        (a, b) => a.or(b),
                    };
                    self.worst_stopping_time_s = max(self.worst_stopping_time_s, e.stopping_time_s);
                    self.worst_stopping_distance_m =
                        max(self.worst_stopping_distance_m, e.stopping_distance_m);
                }
            }
        }
        if self.stopped_at_s.is_none() && r.safety.state != SafetyState::Normal {
            self.stopped_at_s = Some(r.t_s);
        }
        if self.stopped_at_s.is_some() && peak >= REST_SPEED_RAD_PER_S {
            self.last_moving_s = Some(r.t_s);
        }
        self.dt_s = r.t_s - self.end_s;
        self.end_s = r.t_s;
        true
    }
}

/// Calls `progress` with the fraction done every 1000 steps.
pub struct Progress<'a> {
    /// The callback.
    pub progress: &'a mut dyn FnMut(f64),
}

impl Observer for Progress<'_> {
    fn step(&mut self, r: &StepRecord<'_>) -> bool {
        if r.k % 1000 == 0 {
            (self.progress)(r.progress);
        }
        true
    }
}

/// Ends the session when the flag is set (Ctrl-C, SIGTERM).
pub struct StopFlag {
    /// The flag.
    pub flag: Arc<AtomicBool>,
    /// It ended the session.
    pub interrupted: bool,
}

impl Observer for StopFlag {
    fn step(&mut self, _: &StepRecord<'_>) -> bool {
        if self.flag.load(Ordering::Relaxed) {
            self.interrupted = true;
            return false;
        }
        true
    }
}
