//! The headless `rehab-sim` binary: analysis, charts (and, with the simulation, sessions).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use rehab_core::analysis::chart::{Axis, Method, Param, TeachingInChart};
use rehab_core::analysis::TeachingIn;
use rehab_sim::kinds::fig as opt;
use rehab_sim::{npy, plot, report};

/// Digital force control for robot-assisted rehabilitation: analysis and simulation.
#[derive(Parser, Debug)]
#[command(name = "rehab-sim", version, about)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Stability analysis of a sampled force loop.
    Analyze {
        #[command(subcommand)]
        what: AnalyzeWhat,
    },
    /// Stability chart over two parameters: CSV and PNG.
    Chart {
        #[command(subcommand)]
        what: ChartWhat,
    },
    /// Run a therapy session headless and write its MCAP log.
    Run(RunArgs),
    /// Print the resolved scenario, every safety limit in `[safety]` (no file: the embedded
    /// default, as `run`).
    ShowConfig {
        /// Scenario file (default: the embedded one).
        scenario: Option<PathBuf>,
        /// Overrides path.to.field=value.
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
    },
    /// The session kinds (`controller.kind`): each one's path, the patients it takes, its
    /// settings and what it does, from the one table that registers them.
    Kinds,
    /// The summary's fields: each one's key, type, unit, meaning and when it is null, the
    /// common ones and then each kind's, from the summary's own doc comments (as
    /// `docs/summary.md` and Python's `rehab.sim.fields()` give them).
    Fields {
        /// A JSON array in place of the Markdown tables.
        #[arg(long, conflicts_with = "markdown")]
        json: bool,
        /// Markdown tables, one per section (the default).
        #[arg(long)]
        markdown: bool,
    },
    /// Validate a scenario without running it.
    Check {
        /// Scenario file.
        scenario: PathBuf,
    },
    /// Run every combination of a grid of overrides as sessions in parallel (no logs):
    /// a JSON array of {overrides, summary}, and a table on the terminal.
    Sweep {
        /// Scenario file (default: the embedded one).
        scenario: Option<PathBuf>,
        /// Overrides for every session, path.to.field=value.
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
        /// One axis of the grid, path.to.field=v1,v2,... (repeat for more axes).
        #[arg(long = "grid", value_name = "PATH=V1,V2,...", required = true)]
        grid: Vec<String>,
        /// Threads (default: one per core).
        #[arg(long, default_value_t = 0)]
        jobs: usize,
        /// Write the results as JSON here (default: stdout).
        #[arg(long)]
        out: Option<PathBuf>,
        /// No table.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Fault-injection campaign: N seeded random sessions (kinds, plants, patients,
    /// disturbances, gains up to unstable ones, orthoses, sensor faults), each log judged by
    /// an independent checker; a table of the worst figures and every failing seed (exit
    /// status 1 if any). Session i has seed S + i: `campaign 1 --seed S+i` runs it again.
    Campaign {
        /// Sessions.
        n: u64,
        /// The first seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Threads (default: one per core).
        #[arg(long, default_value_t = 0)]
        jobs: usize,
        /// Directory for the logs (default: a new one under the system's temporary
        /// directory); the failing sessions' logs stay there.
        #[arg(long)]
        dir: Option<PathBuf>,
        /// Keep every log, not only the failing ones.
        #[arg(long)]
        keep: bool,
        /// Also write every session's draw, figures and violations as JSON.
        #[arg(long)]
        out: Option<PathBuf>,
        /// No progress bar.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Robust certificate of the teaching-in loop: one quadratic Lyapunov function common to
    /// the exact maps over intervals of s2, τ and d at gain kp, and the largest gain so
    /// certified (defaults: the Kovács–Stépán case study, s2 ∈ [800, 1600] N/m).
    #[cfg(feature = "robust")]
    Certify(CertifyArgs),
    /// Serve a simulated UR over RTDE: the scenario's UR5, orthosis and patient behind the
    /// rehab robot program, for sessions with `session.plant = "ur"` (`docs/ur.md`). Type
    /// `rearm` and Enter to re-arm the program after a stop (the next connection finds it
    /// playing).
    ServeUr(ServeUrArgs),
    /// The tables of docs/sessions.md, as Markdown: every shipped scenario run with its figures, and the
    /// Kovács & Stépán case study computed (`tests/readme_figures.rs` holds the README to
    /// this output).
    Report {
        /// The folder of scenarios.
        #[arg(default_value = "scenarios")]
        dir: PathBuf,
    },
    /// Print the URScript robot program to install on the UR (`docs/ur.md`).
    UrScript {
        /// The watchdog: the counter must be updated at least this often [Hz].
        #[arg(long, default_value_t = 50.0)]
        watchdog_hz: f64,
        /// stopj's deceleration when idle or stopped [rad/s²].
        #[arg(long, default_value_t = 4.0)]
        stop_deceleration: f64,
    },
    /// Robot model queries on `urdf/ur5.urdf` (JSON out).
    Robot {
        /// What to compute: gravity | fk.
        what: String,
        /// Joint angles [rad], comma-separated (6 values).
        #[arg(long, allow_hyphen_values = true)]
        q: String,
        /// Tip link of the chain (default: orthosis, the sensor and handle folded in).
        #[arg(long, default_value = "orthosis")]
        tip: String,
    },
}

fn robot(what: &str, q: &str, tip: &str) -> Result<()> {
    let vals: Vec<f64> = q
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .context("--q: expected 6 comma-separated numbers [rad]")?;
    if vals.len() != 6 || vals.iter().any(|v| !v.is_finite()) {
        bail!(
            "--q: expected 6 finite joint angles [rad], got {}",
            vals.len()
        );
    }
    let m = rehab_core::robot::Model::<6>::from_urdf_str(
        rehab_sim::session::UR5_URDF,
        "base_link",
        tip,
    )?;
    let mut d = rehab_core::robot::Data::new(&m);
    let qv = nalgebra::SVector::<f64, 6>::from_column_slice(&vals);
    match what {
        "gravity" => println!(
            "{}",
            serde_json::json!({ "gravity_nm": m.gravity(&mut d, &qv).as_slice() })
        ),
        "fk" => {
            let t = m.tip_pose(&mut d, &qv).to_homogeneous();
            let rows: Vec<Vec<f64>> = (0..4)
                .map(|r| (0..4).map(|c| t[(r, c)]).collect())
                .collect();
            println!("{}", serde_json::json!({ "base_from_tip": rows }));
        }
        other => bail!("unknown robot query `{other}`: expected gravity or fk"),
    }
    Ok(())
}

#[cfg(feature = "robust")]
#[derive(Args, Debug)]
struct CertifyArgs {
    /// Handle mass m2 [kg].
    #[arg(
        long,
        value_name = "KG",
        default_value_t = 3.0,
        allow_negative_numbers = true
    )]
    m2: f64,
    /// F/T-sensor stiffness s1 [N/m] (default: rigid sensor).
    #[arg(long, value_name = "N_PER_M", allow_negative_numbers = true)]
    s1: Option<f64>,
    /// Relaxer stiffness interval s2 [N/m], MIN:MAX (or one value).
    #[arg(long, value_name = "MIN:MAX", default_value = "800:1600")]
    s2: String,
    /// Sampling-time interval τ [s], MIN:MAX (or one value).
    #[arg(long, value_name = "MIN:MAX", default_value = "0.03")]
    tau: String,
    /// Delays d [samples], comma-separated (1..=8).
    #[arg(long, value_name = "D1,D2,...", default_value = "1")]
    delay: String,
    /// The gain to certify kp [s/kg].
    #[arg(
        long,
        value_name = "S_PER_KG",
        default_value_t = 0.015,
        allow_negative_numbers = true
    )]
    kp: f64,
    /// Grid points per interval (the maps: points² × delays, at most 4096).
    #[arg(long, default_value_t = 12)]
    points: usize,
    /// Skip the search of the largest certifiable gain.
    #[arg(long)]
    no_max_gain: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

#[cfg(feature = "robust")]
fn certify(a: &CertifyArgs) -> Result<()> {
    use rehab_sim::certify::{certify, parse_interval, Request};
    let delays = a
        .delay
        .split(',')
        .map(|d| d.trim().parse::<usize>())
        .collect::<Result<Vec<_>, _>>()
        .with_context(|| {
            format!(
                "--delay `{}`: expected delays 1..=8, comma-separated",
                a.delay
            )
        })?;
    let req = Request {
        m2_kg: a.m2,
        s1_n_per_m: a.s1,
        s2_n_per_m: parse_interval(&a.s2, "--s2")?,
        tau_s: parse_interval(&a.tau, "--tau")?,
        delays,
        points: a.points,
        kp_s_per_kg: a.kp,
        max_gain: !a.no_max_gain,
    };
    let rep = certify(&req)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rep)?);
        return Ok(());
    }
    let r = &rep.request;
    println!(
        "teaching-in, m2 = {} kg, s2 ∈ [{}, {}] N/m, τ ∈ [{}, {}] s, d ∈ {:?}: {} maps",
        r.m2_kg, r.s2_n_per_m.0, r.s2_n_per_m.1, r.tau_s.0, r.tau_s.1, r.delays, rep.maps
    );
    println!(
        "  kp = {} s/kg: {}",
        r.kp_s_per_kg,
        rep.decay_rate.map_or_else(
            || format!(
                "not certified (worst frozen radius {:.5})",
                rep.worst_frozen_radius
            ),
            |rho| format!(
                "certified, decay rate {rho:.5} per sample (worst frozen radius {:.5})",
                rep.worst_frozen_radius
            )
        )
    );
    if r.max_gain {
        println!(
            "  largest certified kp: {} (frozen limit at the stiffest, slowest corner: {})",
            rep.max_certified_gain_s_per_kg
                .map_or_else(|| "none".to_string(), |k| format!("{k:.5} s/kg")),
            rep.frozen_limit_s_per_kg
                .map_or_else(|| "none".to_string(), |k| format!("{k:.5} s/kg"))
        );
    }
    println!("  limits: {}", rep.limits);
    Ok(())
}

#[derive(Args, Debug)]
struct RunArgs {
    /// Scenario file (default: the embedded spastic patient on the circle).
    scenario: Option<PathBuf>,
    /// Overrides path.to.field=value (TOML values).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    set: Vec<String>,
    /// MCAP output file.
    #[arg(long, default_value = "session.mcap")]
    out: PathBuf,
    /// Also write the summary as JSON.
    #[arg(long)]
    summary_json: Option<PathBuf>,
    /// Quiet: no progress bar.
    #[arg(short, long)]
    quiet: bool,
}

#[derive(Args, Debug)]
struct ServeUrArgs {
    /// Scenario file (default: the embedded one): its kind's start pose, orthosis and
    /// patient.
    scenario: Option<PathBuf>,
    /// Overrides path.to.field=value (TOML values).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    set: Vec<String>,
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1")]
    bind: String,
    /// Port (default: the scenario's `ur.port`, else 30004).
    #[arg(long)]
    port: Option<u16>,
    /// Pacing: `realtime` (the robot's clock is the wall clock) or `lockstep` (each cycle
    /// waits for the PC's answer: deterministic, as fast as the machine).
    #[arg(long, value_enum, default_value_t = Pace::Realtime)]
    pace: Pace,
    /// The physics behind the controller.
    #[arg(long, value_enum, default_value_t = SimPlant::Rapier)]
    plant: SimPlant,
    /// A CB3 (URControl 3.15, 125 Hz, no direct torque) instead of an e-Series (5.23,
    /// 500 Hz).
    #[arg(long)]
    cb3: bool,
    /// Physics steps per robot period.
    #[arg(long, default_value_t = 1)]
    steps_per_period: u32,
    /// A fault in every connection, KIND@T seconds from its start: stall[:S], fin, rst,
    /// late:S[:N], skip[:N], protective-stop, robot-mode:M (repeat for more).
    #[arg(long = "fault", value_name = "KIND@T")]
    faults: Vec<String>,
    /// Serve this many connections, then exit (0: until interrupted).
    #[arg(long, default_value_t = 0)]
    sessions: u64,
    /// The program's watchdog [Hz].
    #[arg(long, default_value_t = 50.0)]
    watchdog_hz: f64,
    /// stopj's deceleration [rad/s²].
    #[arg(long, default_value_t = 4.0)]
    stop_deceleration: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Pace {
    Realtime,
    Lockstep,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum SimPlant {
    Rapier,
    Model,
}

fn serve_ur(a: &ServeUrArgs) -> Result<()> {
    use rehab_rtde::server::{Fault, Pacing, Server, ServerConfig};
    use rehab_sim::serve_ur::{SimRobot, SimRobotCfg, CB3, E_SERIES};
    use std::io::BufRead;
    use std::sync::atomic::Ordering;
    if !(a.watchdog_hz.is_finite() && a.watchdog_hz > 0.0) {
        bail!("--watchdog-hz: {} is not a rate > 0 Hz", a.watchdog_hz);
    }
    if !(a.stop_deceleration.is_finite() && a.stop_deceleration > 0.0) {
        bail!(
            "--stop-deceleration: {} is not a deceleration > 0 rad/s²",
            a.stop_deceleration
        );
    }
    let sc = load_scenario(a.scenario.as_ref(), &a.set)?;
    let faults = a
        .faults
        .iter()
        .map(|f| Fault::parse(f).map_err(|e| anyhow::anyhow!("--fault {e}")))
        .collect::<Result<Vec<_>>>()?;
    let robot = SimRobot::new(
        &sc,
        SimRobotCfg {
            plant: match a.plant {
                SimPlant::Rapier => rehab_sim::plant::PlantKind::Rapier,
                SimPlant::Model => rehab_sim::plant::PlantKind::Model,
            },
            version: if a.cb3 { CB3 } else { E_SERIES },
            steps_per_period: a.steps_per_period,
        },
    )?;
    let port = a
        .port
        .or_else(|| sc.ur.as_ref().map(|u| u.port))
        .unwrap_or(rehab_rtde::client::PORT);
    let addr = format!("{}:{port}", a.bind);
    let version = if a.cb3 { CB3 } else { E_SERIES };
    let mut server = Server::bind(
        &addr,
        Box::new(robot),
        ServerConfig {
            pacing: match a.pace {
                Pace::Realtime => Pacing::Realtime,
                Pace::Lockstep => Pacing::Lockstep,
            },
            faults,
            watchdog_hz: a.watchdog_hz,
            stop_deceleration: a.stop_deceleration,
            ..ServerConfig::default()
        },
    )?;
    eprintln!(
        "serve-ur: a simulated UR (URControl {version}, {} Hz, {:?} pacing) on {}:{}; type `rearm` and Enter to re-arm after a stop",
        version.max_frequency_hz(),
        a.pace,
        a.bind,
        server.port()
    );
    let rearm = server.rearm_handle();
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines().map_while(Result::ok) {
            if line.trim() == "rearm" {
                rearm.store(true, Ordering::SeqCst);
                eprintln!("serve-ur: the program will be re-armed for the next connection");
            }
        }
    });
    let mut n = 0u64;
    while a.sessions == 0 || n < a.sessions {
        let r = server.serve_one()?;
        n += 1;
        let stop = r.stopped_because.as_deref().unwrap_or("none");
        eprintln!(
            "serve-ur: connection {n}: {} cycles, {} packages out, {} commands in; program stop: {stop}{}",
            r.cycles,
            r.packages_sent,
            r.inputs_received,
            match (r.stopped_at_s, r.rest_at_s) {
                (Some(s), Some(t)) => format!(
                    " at {s:.3} s, at rest at {t:.3} s (peak {:.3} rad/s after the stop)",
                    r.peak_speed_after_stop
                ),
                (Some(s), None) => format!(" at {s:.3} s, NOT at rest when the connection ended"),
                _ => String::new(),
            }
        );
        if r.stopped_because.is_some() {
            eprintln!("serve-ur: the program is stopped; type `rearm` and Enter to re-arm it");
        }
    }
    Ok(())
}

fn sweep(
    scenario: Option<&PathBuf>,
    set: &[String],
    grid: &[String],
    jobs: usize,
    out: Option<&PathBuf>,
    quiet: bool,
) -> Result<()> {
    use rehab_sim::sweep::{run, Axis};
    let (text, name) = match scenario {
        Some(p) => (
            std::fs::read_to_string(p)
                .with_context(|| format!("cannot read scenario {}", p.display()))?,
            p.display().to_string(),
        ),
        None => (
            rehab_sim::scenario::DEFAULT_SCENARIO.to_string(),
            "<embedded default>".to_string(),
        ),
    };
    let axes = grid
        .iter()
        .map(|g| Axis::parse(g))
        .collect::<Result<Vec<_>, _>>()
        .map_err(anyhow::Error::msg)?;
    let started = std::time::Instant::now();
    let results = run(&text, &name, set, &axes, jobs)?;
    let json: Vec<serde_json::Value> = results
        .iter()
        .map(|(c, s)| serde_json::json!({ "overrides": c, "summary": s }))
        .collect();
    let text = serde_json::to_string_pretty(&json)?;
    match out {
        Some(p) => {
            std::fs::write(p, &text).with_context(|| format!("cannot write {}", p.display()))?
        }
        None => println!("{text}"),
    }
    if !quiet {
        eprintln!(
            "{} sessions in {:.2} s on {} threads",
            results.len(),
            started.elapsed().as_secs_f64(),
            if jobs == 0 { rayon_threads() } else { jobs }
        );
        for (c, s) in &results {
            eprintln!(
                "  {:<48} score {:>5}  turns {:>5}  robot force {:>6} N  α {:>5}  events {}",
                c.join(" "),
                opt(s.section.circle().map(|c| c.score), 1.0, 1),
                opt(s.section.circle().map(|c| c.turns), 1.0, 2),
                opt(
                    s.section.circle().and_then(|c| c.control_force_mean_n),
                    1.0,
                    2
                ),
                opt(s.section.flexion().map(|f| f.alpha_index), 1.0, 3),
                s.safety_events
            );
        }
    }
    Ok(())
}

fn campaign(
    n: u64,
    seed: u64,
    jobs: usize,
    dir: Option<&PathBuf>,
    keep: bool,
    out: Option<&PathBuf>,
    quiet: bool,
) -> Result<bool> {
    use std::io::IsTerminal;
    let dir = dir.cloned().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("rehab-campaign-{}-{seed}", std::process::id()))
    });
    let bar = if quiet || !std::io::stderr().is_terminal() {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(n)
    };
    let started = std::time::Instant::now();
    let opts = rehab_sim::campaign::Options {
        n,
        seed,
        jobs,
        dir: dir.clone(),
        keep,
    };
    let report = rehab_sim::campaign::run(&opts, &|k| bar.set_position(k as u64))?;
    bar.finish_and_clear();
    if let Some(p) = out {
        std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    print!("{}", report.table());
    println!(
        "  {:.1} s on {} threads; seeds {}..={}; logs kept in {}",
        started.elapsed().as_secs_f64(),
        if jobs == 0 { rayon_threads() } else { jobs },
        seed,
        seed.saturating_add(n.saturating_sub(1)),
        dir.display()
    );
    let failing = report.failing().count() > 0;
    if !failing && !keep {
        let _ = std::fs::remove_dir(&dir);
    }
    Ok(!failing)
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
}

fn load_scenario(path: Option<&PathBuf>, set: &[String]) -> Result<rehab_sim::scenario::Scenario> {
    use rehab_sim::scenario::{Scenario, DEFAULT_SCENARIO};
    let (text, name) = match path {
        Some(p) => (
            std::fs::read_to_string(p)
                .with_context(|| format!("cannot read scenario {}", p.display()))?,
            p.display().to_string(),
        ),
        None => (
            DEFAULT_SCENARIO.to_string(),
            "<embedded default>".to_string(),
        ),
    };
    Ok(Scenario::with_overrides(&text, set, &name)?)
}

/// The terminal summary on stderr (the log on stdout) rather than stdout.
static TO_STDERR: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// `println!` for the terminal summary, to stderr when the log is on stdout.
macro_rules! say {
    ($($t:tt)*) => {
        if TO_STDERR.load(std::sync::atomic::Ordering::Relaxed) {
            eprintln!($($t)*)
        } else {
            println!($($t)*)
        }
    };
}

fn run(a: &RunArgs) -> Result<()> {
    use std::io::IsTerminal;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let sc = load_scenario(a.scenario.as_ref(), &a.set)?;
    // SIGINT and SIGTERM stop the session (its log finished); the exit status says which:
    // 128 + the signal's number, as a shell reports a process a signal ended
    let stop = Arc::new(AtomicBool::new(false));
    let signal = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .and_then(|_| {
                #[allow(clippy::cast_sign_loss)]
                signal_hook::flag::register_usize(sig, Arc::clone(&signal), sig as usize)
            })
            .context("cannot install the SIGINT/SIGTERM handler")?;
    }
    // with the log on stdout (`--out -`) the terminal summary goes to stderr
    TO_STDERR.store(a.out.as_os_str() == "-", Ordering::Relaxed);
    let bar = if a.quiet || !std::io::stderr().is_terminal() {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(1000)
    };
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let mut progress = |f: f64| bar.set_position((f * 1000.0) as u64);
    let summary = rehab_sim::session::run(&sc, Some(a.out.clone()), &stop, &mut progress)?;
    bar.finish_and_clear();
    let json = serde_json::to_string_pretty(&summary)?;
    if let Some(p) = &a.summary_json {
        std::fs::write(p, &json).with_context(|| format!("cannot write {}", p.display()))?;
    }
    if !a.quiet {
        say!(
            "session: {:.1} s simulated in {:.2} s ({:.0}x real time){}",
            summary.simulated_s,
            summary.wall_s,
            summary.real_time_factor,
            if summary.interrupted {
                ", interrupted"
            } else {
                ""
            }
        );
        for line in summary.section.terminal() {
            say!("{line}");
        }
        if let Some(r) = &summary.robot {
            print_robot(r);
        }
        say!(
            "  safety: {} events, final state {}",
            summary.safety_events,
            summary.safety_state
        );
        say!("  log: {}", a.out.display());
    }
    if summary.interrupted {
        let sig = signal.load(Ordering::Relaxed);
        let name = if sig == signal_hook::consts::SIGTERM as usize {
            "SIGTERM"
        } else {
            "SIGINT"
        };
        eprintln!(
            "rehab-sim: interrupted by {name} at {:.3} s: the log {} is finished and readable",
            summary.simulated_s,
            a.out.display()
        );
        // 130 for SIGINT, 143 for SIGTERM
        #[allow(clippy::cast_possible_truncation)]
        std::process::exit(128 + sig.max(2) as i32);
    }
    Ok(())
}

/// The robot's lines of the terminal summary: the controller, the link's histogram, and
/// the loop's stability at the delay measured.
fn print_robot(r: &rehab_sim::summary::RobotSummary) {
    say!(
        "  robot: URControl {}, serial {}, {} mode, {} packages at {:.0} Hz",
        r.controller_version,
        r.serial_number
            .as_deref()
            .unwrap_or("n/a (RTDE carries none)"),
        r.mode,
        r.packages,
        1.0 / r.period_s
    );
    let bins: Vec<String> = r
        .round_trip_periods
        .iter()
        .enumerate()
        .filter(|(_, n)| **n > 0)
        .map(|(i, n)| {
            let last = i + 1 == r.round_trip_periods.len();
            format!("{i}{} period(s): {n}", if last { "+" } else { "" })
        })
        .collect();
    say!(
        "  link: round trip {} (p50 {}, p99 {}); {} missed, {} dropped; PC compute p50 {} µs, p99 {} µs",
        if bins.is_empty() { "none".to_string() } else { bins.join(", ") },
        r.round_trip_p50_periods.map_or("n/a".into(), |p| p.to_string()),
        r.round_trip_p99_periods.map_or("n/a".into(), |p| p.to_string()),
        r.missed_cycles,
        r.dropped_packages,
        opt(r.compute_p50_s, 1e6, 0),
        opt(r.compute_p99_s, 1e6, 0)
    );
    say!(
        "  delay: {:.1} ms configured, {} ms measured ({} sample(s)){}",
        r.delay_nominal_s * 1e3,
        opt(r.delay_measured_s, 1e3, 1),
        r.delay_bound_samples
            .map_or("n/a".into(), |d| d.to_string()),
        match (r.kp_s_per_kg, r.kp_crit_at_measured_delay_s_per_kg) {
            (Some(kp), Some(kc)) => format!(
                "; kp {kp} s/kg against kp_crit {kc:.5} s/kg at that delay ({:.0} % of it)",
                kp / kc * 100.0
            ),
            (Some(kp), None) => format!("; kp {kp} s/kg: no gain is stable at that delay"),
            _ => String::new(),
        }
    );
    if let Some(f) = &r.fault {
        say!("  robot fault: {f}");
    }
}

#[derive(Subcommand, Debug)]
enum AnalyzeWhat {
    /// The teaching-in loop of Kovács & Stépán (2002).
    TeachingIn(DeviceArgs),
}

#[derive(Subcommand, Debug)]
enum ChartWhat {
    /// Chart of the teaching-in loop (Kovács & Stépán Fig. 7).
    TeachingIn(ChartArgs),
}

#[derive(Args, Debug)]
struct DeviceArgs {
    /// Handle mass m2 [kg].
    #[arg(long, value_name = "KG", allow_negative_numbers = true)]
    m2: f64,
    /// Relaxer stiffness s2 [N/m].
    #[arg(long, value_name = "N_PER_M", allow_negative_numbers = true)]
    s2: f64,
    /// Sampling time τ [s].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    tau: f64,
    /// F/T-sensor stiffness s1 [N/m] (default: rigid sensor).
    #[arg(long, value_name = "N_PER_M", allow_negative_numbers = true)]
    s1: Option<f64>,
    /// Force gain kp [s/kg].
    #[arg(long, value_name = "S_PER_KG", allow_negative_numbers = true)]
    kp: Option<f64>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Copy, Clone, Debug, ValueEnum)]
enum MethodArg {
    /// Closed form of eqs. (23)–(28) (d = 1).
    ClosedForm,
    /// Eigenvalues of the 3×3 map of eq. (17) (d = 1).
    Eigen,
    /// Eigenvalues of the general exact map (any delay, sensor node mass).
    General,
}

#[derive(Args, Debug)]
#[allow(clippy::struct_excessive_bools)]
struct ChartArgs {
    /// γ axis MIN:MAX:N.
    #[arg(long, value_name = "MIN:MAX:N", allow_hyphen_values = true)]
    gamma: Option<String>,
    /// p axis MIN:MAX:N.
    #[arg(long, value_name = "MIN:MAX:N", allow_hyphen_values = true)]
    p: Option<String>,
    /// τ axis [s] MIN:MAX:N.
    #[arg(long, value_name = "MIN:MAX:N")]
    tau: Option<String>,
    /// kp axis [s/kg] MIN:MAX:N.
    #[arg(long, value_name = "MIN:MAX:N", allow_hyphen_values = true)]
    kp: Option<String>,
    /// s2 axis [N/m] MIN:MAX:N.
    #[arg(long, value_name = "MIN:MAX:N")]
    s2: Option<String>,
    /// m2 axis [kg] MIN:MAX:N.
    #[arg(long, value_name = "MIN:MAX:N")]
    m2: Option<String>,
    /// Delay axis [samples] MIN:MAX:N (general method).
    #[arg(long, value_name = "MIN:MAX:N")]
    delay: Option<String>,
    /// Fixed m2 [kg] when not an axis.
    #[arg(long, default_value_t = 3.0)]
    m2_kg: f64,
    /// Fixed s2 [N/m] when not an axis.
    #[arg(long, default_value_t = 1200.0)]
    s2_n_per_m: f64,
    /// Fixed τ [s] when not an axis.
    #[arg(long, default_value_t = 0.03)]
    tau_s: f64,
    /// Fixed kp [s/kg] when not an axis.
    #[arg(long, default_value_t = 0.01)]
    kp_s_per_kg: f64,
    /// Fixed delay [samples] when not an axis.
    #[arg(long, default_value_t = 1)]
    delay_samples: usize,
    /// F/T-sensor stiffness s1 [N/m] (default: rigid).
    #[arg(long)]
    s1: Option<f64>,
    /// Node mass between sensor and relaxer [kg] (general method only).
    #[arg(long, default_value_t = 0.0)]
    ms_kg: f64,
    /// How each cell is computed (default: closed form where it applies).
    #[arg(long, value_enum)]
    method: Option<MethodArg>,
    /// Output directory for chart.png and the data (chart.csv, or with `--format npy`
    /// x.npy, y.npy, spectral_radius.npy and stable.npy, the 2-D ones indexed [y, x]).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Data format: a CSV of one row per cell, or NumPy arrays (`numpy.load`).
    #[arg(long, value_enum, default_value_t = ChartFormat::Csv)]
    format: ChartFormat,
}

#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
enum ChartFormat {
    /// chart.csv: `<x>,<y>,spectral_radius,stable`, one row per cell.
    Csv,
    /// x.npy, y.npy (1-D), spectral_radius.npy and stable.npy (ny × nx).
    Npy,
}

fn analyze(a: &DeviceArgs) -> Result<()> {
    let ti = TeachingIn::new(a.m2, a.s2, a.tau, a.s1)?;
    if let Some(kp) = a.kp {
        TeachingIn::check_gain(kp)?;
    }
    if a.json {
        println!("{}", report::teaching_in_json(&ti, a.kp));
    } else {
        print!("{}", report::teaching_in_text(&ti, a.kp));
    }
    Ok(())
}

fn chart(a: &ChartArgs) -> Result<()> {
    let base = TeachingIn::new(a.m2_kg, a.s2_n_per_m, a.tau_s, a.s1)?;
    TeachingIn::check_gain(a.kp_s_per_kg)?;
    let mut axes = Vec::new();
    for (param, text) in [
        (Param::Gamma, &a.gamma),
        (Param::P, &a.p),
        (Param::TauS, &a.tau),
        (Param::KpSPerKg, &a.kp),
        (Param::S2NPerM, &a.s2),
        (Param::M2Kg, &a.m2),
        (Param::Delay, &a.delay),
    ] {
        if let Some(t) = text {
            axes.push(Axis::parse(param, t)?);
        }
    }
    if axes.len() != 2 {
        bail!(
            "a chart needs exactly two axes (e.g. --gamma 0.05:2.2:400 --p -2:3:400), got {}",
            axes.len()
        );
    }
    let general = a.delay_samples != 1 || a.ms_kg > 0.0 || a.delay.is_some();
    let method = match a.method {
        Some(MethodArg::ClosedForm) => Method::ClosedForm,
        Some(MethodArg::Eigen) => Method::MapEigenvalues,
        Some(MethodArg::General) => Method::General,
        None if general => Method::General,
        None => Method::ClosedForm,
    };
    let spec = TeachingInChart {
        base,
        kp_s_per_kg: a.kp_s_per_kg,
        delay_samples: a.delay_samples,
        ms_kg: a.ms_kg,
    };
    let chart = spec.compute(axes[0], axes[1], method)?;
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create output directory {}", a.out.display()))?;
    let data = match a.format {
        ChartFormat::Csv => {
            let csv = a.out.join("chart.csv");
            let f = std::fs::File::create(&csv)
                .with_context(|| format!("cannot write {}", csv.display()))?;
            chart
                .write_csv(std::io::BufWriter::with_capacity(1 << 20, f))
                .with_context(|| format!("cannot write {}", csv.display()))?;
            csv
        }
        ChartFormat::Npy => {
            let (nx, ny) = (chart.x.n, chart.y.n);
            let w = |name: &str, r: std::io::Result<()>| {
                r.with_context(|| format!("cannot write {}", a.out.join(name).display()))
            };
            w(
                "x.npy",
                npy::write_f64(&a.out.join("x.npy"), &[nx], &chart.x.values()),
            )?;
            w(
                "y.npy",
                npy::write_f64(&a.out.join("y.npy"), &[ny], &chart.y.values()),
            )?;
            let rho = a.out.join("spectral_radius.npy");
            w(
                "spectral_radius.npy",
                npy::write_f64(&rho, &[ny, nx], &chart.spectral_radius),
            )?;
            let stable = a.out.join("stable.npy");
            w(
                "stable.npy",
                npy::write_bool(&stable, &[ny, nx], &chart.stable()),
            )?;
            rho
        }
    };
    let png = a.out.join("chart.png");
    let title = format!(
        "Teaching-in stability chart (Kovács & Stépán Fig. 7), d = {}",
        a.delay_samples
    );
    plot::draw_chart_png(&chart, &png, &title, (1000, 800))?;
    let stable = chart.stable().iter().filter(|s| **s).count();
    println!(
        "wrote {} and {} ({} of {} cells stable)",
        data.display(),
        png.display(),
        stable,
        chart.spectral_radius.len()
    );
    Ok(())
}

/// `x · scale` with `prec` decimals, or "n/a" where the summary has no such figure.
fn main() -> ExitCode {
    let cli = Cli::parse();
    let res = match &cli.cmd {
        Cmd::Analyze {
            what: AnalyzeWhat::TeachingIn(a),
        } => analyze(a),
        Cmd::Chart {
            what: ChartWhat::TeachingIn(a),
        } => chart(a),
        Cmd::Run(a) => run(a),
        Cmd::Campaign {
            n,
            seed,
            jobs,
            dir,
            keep,
            out,
            quiet,
        } => match campaign(*n, *seed, *jobs, dir.as_ref(), *keep, out.as_ref(), *quiet) {
            Ok(true) => Ok(()),
            Ok(false) => return ExitCode::from(1),
            Err(e) => Err(e),
        },
        Cmd::ShowConfig { scenario, set } => load_scenario(scenario.as_ref(), set).and_then(|s| {
            let r = rehab_sim::session::resolved(&s)?;
            print!("{}", r.to_toml());
            Ok(())
        }),
        Cmd::Kinds => {
            for k in rehab_sim::kinds::KINDS {
                println!("{}: {}", k.name, k.about);
                println!("  path: {}", k.path_rule);
                println!("  patient: {}", k.patient_rule);
                println!("  [controller]: kind, {}", (k.fields)().join(", "));
                if k.takes_guard {
                    println!("  [guard]: yes");
                }
            }
            Ok(())
        }
        Cmd::Fields { json, .. } => {
            if *json {
                serde_json::to_string_pretty(&rehab_sim::summary::fields())
                    .map(|t| println!("{t}"))
                    .map_err(Into::into)
            } else {
                print!("{}", rehab_sim::summary::fields_markdown());
                Ok(())
            }
        }
        Cmd::Check { scenario } => {
            load_scenario(Some(scenario), &[]).map(|_| println!("{}: ok", scenario.display()))
        }
        Cmd::Robot { what, q, tip } => robot(what, q, tip),
        Cmd::ServeUr(a) => serve_ur(a),
        Cmd::Report { dir } => (|| -> Result<()> {
            println!("{}", rehab_sim::report::case_study_markdown()?);
            print!("{}", rehab_sim::report::scenarios_markdown(dir)?);
            Ok(())
        })(),
        Cmd::UrScript {
            watchdog_hz,
            stop_deceleration,
        } => {
            if watchdog_hz.is_finite()
                && *watchdog_hz > 0.0
                && stop_deceleration.is_finite()
                && *stop_deceleration > 0.0
            {
                print!(
                    "{}",
                    rehab_rtde::program::urscript(*watchdog_hz, *stop_deceleration)
                );
                Ok(())
            } else {
                Err(anyhow::anyhow!(
                    "--watchdog-hz and --stop-deceleration: rates and decelerations > 0"
                ))
            }
        }
        #[cfg(feature = "robust")]
        Cmd::Certify(a) => certify(a),
        Cmd::Sweep {
            scenario,
            set,
            grid,
            jobs,
            out,
            quiet,
        } => sweep(scenario.as_ref(), set, grid, *jobs, out.as_ref(), *quiet),
    };
    match res {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
