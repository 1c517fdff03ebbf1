//! The `rehab-sim` command line: analysis JSON, charts, and errors that exit non-zero.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rehab-sim"))
}

#[test]
fn analyze_json_has_the_case_study_numbers() {
    let out = bin()
        .args([
            "analyze",
            "teaching-in",
            "--m2",
            "3",
            "--s2",
            "1200",
            "--tau",
            "0.03",
            "--kp",
            "0.01",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let f = |k: &str| v[k].as_f64().unwrap();
    assert!((f("omega_n") - 20.0).abs() < 1e-12);
    assert!((f("gamma") - 0.6).abs() < 1e-12);
    assert!((f("p") - 0.6).abs() < 1e-12);
    assert!((f("critical_gain") - 0.024).abs() < 5e-4);
    assert!((f("stiffness_limit") - 8200.0).abs() < 50.0);
    assert!((f("force_error_ratio") - 0.6).abs() < 1e-12);
    assert!((f("ns_omega") - 1.239).abs() < 5e-4);
    assert!((f("ns_frequency_hz") - 6.575).abs() < 5e-3);
    assert_eq!(v["multipliers"].as_array().unwrap().len(), 3);
    assert!(v["stable"].as_bool().unwrap());
    assert!(f("spectral_radius") < 1.0);
    assert_eq!(v["bifurcation"]["type"], "neimark-sacker");
    // keys that need kp are absent without it
    let out = bin()
        .args([
            "analyze",
            "teaching-in",
            "--m2",
            "3",
            "--s2",
            "1200",
            "--tau",
            "0.03",
            "--json",
        ])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v.get("multipliers").is_none() && v.get("p").is_none());
    assert!(v.get("critical_gain").is_some());
}

#[test]
fn bad_input_exits_nonzero_and_names_the_field() {
    for (args, field) in [
        (vec!["--m2", "-3", "--s2", "1200", "--tau", "0.03"], "m2_kg"),
        (
            vec!["--m2", "3", "--s2", "0", "--tau", "0.03"],
            "s2_n_per_m",
        ),
        (vec!["--m2", "3", "--s2", "1200", "--tau", "-0.03"], "tau_s"),
        (vec!["--m2", "3", "--s2", "1200", "--tau", "nan"], "tau_s"),
        (
            vec!["--m2", "3", "--s2", "1200", "--tau", "0.03", "--kp", "inf"],
            "kp_s_per_kg",
        ),
    ] {
        let out = bin()
            .arg("analyze")
            .arg("teaching-in")
            .args(&args)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(field), "{args:?}: {err}");
    }
}

#[test]
fn chart_writes_csv_and_png() {
    let dir = std::env::temp_dir().join(format!("rehab-chart-{}", std::process::id()));
    let out = bin()
        .args([
            "chart",
            "teaching-in",
            "--gamma",
            "0.05:2.5:80",
            "--p",
            "-2:3:60",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(dir.join("chart.csv")).unwrap();
    assert!(csv.starts_with("gamma,p,spectral_radius,stable\n"));
    assert_eq!(csv.lines().count(), 1 + 80 * 60);
    let png = std::fs::read(dir.join("chart.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // physical axes with the general method and two samples of delay
    let out = bin()
        .args([
            "chart",
            "teaching-in",
            "--tau",
            "0.005:0.05:20",
            "--kp",
            "0:0.04:20",
            "--delay-samples",
            "2",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(dir.join("chart.csv")).unwrap();
    assert!(csv.starts_with("tau_s,kp_s_per_kg,"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn reversed_or_empty_grid_is_an_error() {
    let dir = std::env::temp_dir().join("rehab-chart-bad");
    for g in ["2:1:10", "0:1:1", "0:1", "a:b:c"] {
        let out = bin()
            .args([
                "chart",
                "teaching-in",
                "--gamma",
                g,
                "--p",
                "-1:1:10",
                "--out",
            ])
            .arg(&dir)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{g}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains("gamma"),
            "{g}"
        );
    }
}

/// `rehab-sim sweep` runs every combination in parallel, in grid order, with the same numbers
/// on one thread or two; a bad axis is an error naming it.
#[test]
fn sweep_across_cores_is_deterministic() {
    let dir = std::env::temp_dir();
    let run = |jobs: &str, name: &str| {
        let out = dir.join(format!("rehab-sweep-{name}-{}.json", std::process::id()));
        let st = bin()
            .args([
                "sweep",
                "-q",
                "--set",
                "session.duration_s=1.0",
                "--grid",
                "controller.reference_n=4,6",
                "--grid",
                "session.seed=1,2",
                "--jobs",
                jobs,
                "--out",
            ])
            .arg(&out)
            .status()
            .unwrap();
        assert!(st.success());
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        std::fs::remove_file(out).ok();
        v
    };
    let one = run("1", "one");
    let two = run("2", "two");
    let a = one.as_array().unwrap();
    assert_eq!(a.len(), 4);
    assert_eq!(a[0]["overrides"][0], "controller.reference_n=4");
    assert_eq!(a[3]["overrides"][1], "session.seed=2");
    for (x, y) in a.iter().zip(two.as_array().unwrap()) {
        assert_eq!(x["overrides"], y["overrides"]);
        for k in [
            "score",
            "turns",
            "control_force_mean_n",
            "radial_error_rms_m",
        ] {
            assert_eq!(x["summary"][k], y["summary"][k], "{k}");
        }
    }
    assert_ne!(
        a[0]["summary"]["control_force_mean_n"],
        a[2]["summary"]["control_force_mean_n"]
    );
    let bad = bin()
        .args(["sweep", "-q", "--grid", "session.tau_s=0.0015"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("session.tau_s"));
}

/// Found by a user: `chart` over 1e5 × 1e5 cells aborted with exit 134 (a failed 160 GB
/// allocation). Now it is refused before anything is allocated, with the limit named.
#[test]
fn regression_a_huge_chart_grid_is_refused_not_aborted() {
    let dir = std::env::temp_dir().join(format!("rehab-huge-{}", std::process::id()));
    let out = bin()
        .args([
            "chart",
            "teaching-in",
            "--gamma",
            "0.05:2.2:100000",
            "--p",
            "-2:3:100000",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("10 000 000 cells"), "{err}");
    assert!(!dir.join("chart.csv").exists());
}

/// SIGTERM ends a session like Ctrl-C: the log is finished and reads back, the summary says
/// it was interrupted.
#[test]
fn sigterm_finishes_the_log_like_ctrl_c() {
    // the log finished and readable, said so, and the exit status a shell gives a process a
    // signal ended: 130 for SIGINT, 143 for SIGTERM
    for (sig, code) in [("-INT", 130), ("-TERM", 143)] {
        let dir = std::env::temp_dir().join(format!("rehab-term-{}{sig}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mcap = dir.join("s.mcap");
        let json = dir.join("s.json");
        let child = bin()
            .args(["run", "-q", "--set", "session.duration_s=600", "--out"])
            .arg(&mcap)
            .arg("--summary-json")
            .arg(&json)
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(1500));
        let pid = child.id().to_string();
        let killed = Command::new("kill").args([sig, &pid]).status().unwrap();
        assert!(killed.success());
        let out = child.wait_with_output().unwrap();
        assert_eq!(out.status.code(), Some(code), "{sig}: {:?}", out.status);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("interrupted by SIG") && err.contains("finished and readable"),
            "{err}"
        );
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        assert_eq!(s["interrupted"], true);
        let back = rehab_sim::log::read_counts(&mcap).unwrap();
        assert!(back["/joint_states"].0.len() > 100);
        std::fs::remove_dir_all(&dir).ok();
    }
}

/// `--out -` writes the MCAP to stdout (the summary then on stderr), and a pipe given as a
/// path (`/dev/stdout | …`) works too: mcap writes it without seeking; both read back whole.
#[test]
fn a_log_goes_to_stdout_or_down_a_pipe() {
    let out = bin()
        .args(["run", "--set", "session.duration_s=0.5", "--out", "-"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.stdout.starts_with(b"\x89MCAP0\r\n"),
        "not an MCAP on stdout"
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("session: 0.5 s simulated"));
    let dir = std::env::temp_dir().join(format!("rehab-pipe-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let from_stdout = dir.join("stdout.mcap");
    std::fs::write(&from_stdout, &out.stdout).unwrap();
    let back = rehab_sim::log::read_counts(&from_stdout).unwrap();
    assert_eq!(back["/joint_states"].0.len(), 500);
    // a path that is a pipe: /dev/stdout of a child whose stdout is piped to us
    let piped = bin()
        .args([
            "run",
            "-q",
            "--set",
            "session.duration_s=0.5",
            "--out",
            "/dev/stdout",
        ])
        .output()
        .unwrap();
    assert!(
        piped.status.success(),
        "{}",
        String::from_utf8_lossy(&piped.stderr)
    );
    let p = dir.join("pipe.mcap");
    std::fs::write(&p, &piped.stdout).unwrap();
    let c = rehab_sim::campaign::check::check_log(&p).unwrap();
    assert!(c.violations.is_empty(), "{:?}", c.violations);
    assert_eq!(
        rehab_sim::log::read_counts(&p).unwrap()["/joint_states"]
            .0
            .len(),
        500
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A bad override is named as typed, with what the field takes, not as a line of the
/// generated text.
#[test]
fn an_override_error_names_the_override() {
    for (set, want) in [
        (
            "session.duration_s=abc",
            "--set session.duration_s=abc: invalid type: string \"abc\", expected f64",
        ),
        (
            "session.bogus=1",
            "--set session.bogus=1: unknown field `bogus`",
        ),
        (
            "session.dt_s=-1.0",
            "--set session.dt_s=-1.0: `session.dt_s` = -1",
        ),
    ] {
        let out = bin().args(["run", "-q", "--set", set]).output().unwrap();
        assert_eq!(out.status.code(), Some(1));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(want), "{set}: {err}");
        assert!(
            !err.contains("<embedded default>: TOML parse error"),
            "{err}"
        );
    }
}

/// A full disk: the session stops with the OS's own words in the message (it said only
/// "I/O error from writing, or reading a compression stream" before).
#[test]
fn a_full_disk_names_the_os_error() {
    if !std::path::Path::new("/dev/full").exists() {
        return;
    }
    let out = bin()
        .args([
            "run",
            "-q",
            "--set",
            "session.duration_s=5",
            "--out",
            "/dev/full",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("No space left on device"), "{err}");
}

/// `rehab-sim certify --json` on the case study (issue #16): kp = 0.0150 s/kg is certified
/// over s2 ∈ [800, 1600] N/m, and 0.0150 is the largest certifiable gain (to 0.1 %), below
/// the frozen limit at the stiffest corner, eq. (39) at 1600 N/m (0.01739 s/kg).
#[cfg(feature = "robust")]
#[test]
fn certify_the_case_study_from_the_command_line() {
    let out = bin().args(["certify", "--json"]).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["certified"], true);
    assert_eq!(v["request"]["kp_s_per_kg"], 0.015);
    assert_eq!(
        v["request"]["s2_n_per_m"],
        serde_json::json!([800.0, 1600.0])
    );
    let rho = v["decay_rate"].as_f64().unwrap();
    assert!(rho < 1.0 && rho >= v["worst_frozen_radius"].as_f64().unwrap());
    let kp_max = v["max_certified_gain_s_per_kg"].as_f64().unwrap();
    assert!((kp_max - 0.0150).abs() < 0.5e-4, "{kp_max}");
    let frozen = v["frozen_limit_s_per_kg"].as_f64().unwrap();
    assert!((frozen - 0.01739).abs() < 1e-5, "{frozen}");
    assert!(v["limits"].as_str().unwrap().contains("Not proven"));
    // a gain above the largest is not certified; bad intervals name their flag
    let out = bin()
        .args(["certify", "--kp", "0.016", "--no-max-gain", "--json"])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["certified"], false);
    assert!(v["max_certified_gain_s_per_kg"].is_null());
    for (flag, bad) in [
        ("--s2", "1600:800"),
        ("--tau", "x"),
        ("--delay", "0"),
        ("--points", "1000"),
    ] {
        let out = bin().args(["certify", flag, bad]).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(flag),
            "{flag} {bad}: {err}"
        );
    }
}

/// `--format npy` writes arrays that numpy reads as written: the header names the dtype and
/// the shape [y, x], and the data are the chart's own values, bit for bit; the CSV carries the
/// same values (shortest round-trip decimals).
#[test]
fn chart_writes_npy_arrays_equal_to_the_chart() {
    use rehab_core::analysis::chart::{Axis, Method, Param, TeachingInChart};
    let dir = std::env::temp_dir().join(format!("rehab-chart-npy-{}", std::process::id()));
    for format in ["npy", "csv"] {
        let out = bin()
            .args([
                "chart",
                "teaching-in",
                "--gamma",
                "0.05:2.5:80",
                "--p",
                "-2:3:60",
            ])
            .args(["--format", format, "--out"])
            .arg(&dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let chart = TeachingInChart {
        base: rehab_core::analysis::TeachingIn::new(3.0, 1200.0, 0.03, None).unwrap(),
        kp_s_per_kg: 0.01,
        delay_samples: 1,
        ms_kg: 0.0,
    }
    .compute(
        Axis::new(Param::Gamma, 0.05, 2.5, 80).unwrap(),
        Axis::new(Param::P, -2.0, 3.0, 60).unwrap(),
        Method::ClosedForm,
    )
    .unwrap();
    let read = |name: &str| {
        let b = std::fs::read(dir.join(name)).unwrap();
        assert_eq!(&b[..8], b"\x93NUMPY\x01\x00", "{name}");
        let len = usize::from(u16::from_le_bytes([b[8], b[9]]));
        assert_eq!((10 + len) % 64, 0);
        (
            String::from_utf8(b[10..10 + len].to_vec()).unwrap(),
            b[10 + len..].to_vec(),
        )
    };
    let (h, data) = read("spectral_radius.npy");
    assert!(
        h.contains("'descr': '<f8'") && h.contains("'shape': (60, 80)"),
        "{h}"
    );
    let rho: Vec<f64> = data
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    assert_eq!(rho.len(), 80 * 60);
    assert!(rho
        .iter()
        .zip(&chart.spectral_radius)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    let (h, stable) = read("stable.npy");
    assert!(
        h.contains("'descr': '|b1'") && h.contains("'shape': (60, 80)"),
        "{h}"
    );
    assert!(stable
        .iter()
        .zip(&rho)
        .all(|(&s, &r)| (s == 1) == (r < 1.0)));
    let (h, x) = read("x.npy");
    assert!(h.contains("'shape': (80,)") && x.len() == 80 * 8);
    let csv = std::fs::read_to_string(dir.join("chart.csv")).unwrap();
    for (k, line) in csv.lines().skip(1).enumerate() {
        let v: f64 = line.split(',').nth(2).unwrap().parse().unwrap();
        assert_eq!(v.to_bits(), rho[k].to_bits(), "row {k}: {line}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The two commands of docs/ur.md's quick start, as a newcomer types them: `serve-ur` on a
/// port, `run` against it; the session's summary names the robot and its link, the
/// server reports the connection and the program's stop at the session's end.
#[test]
fn a_session_against_serve_ur_from_the_command_line() {
    use std::io::{BufRead, BufReader};
    let root = format!("{}/../..", env!("CARGO_MANIFEST_DIR"));
    let scenario = format!("{root}/scenarios/ur_teaching_in.toml");
    let mut server = bin()
        .args([
            "serve-ur",
            &scenario,
            "--port",
            "0",
            "--pace",
            "lockstep",
            "--sessions",
            "1",
        ])
        .stdin(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(server.stderr.take().unwrap());
    let mut first = String::new();
    err.read_line(&mut first).unwrap();
    let port: u16 = first
        .rsplit(':')
        .next()
        .and_then(|p| p.split(';').next())
        .and_then(|p| p.trim().parse().ok())
        .unwrap_or_else(|| panic!("no port in {first:?}"));
    let dir = std::env::temp_dir().join(format!("rehab-cli-ur-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (log, json) = (dir.join("ur.mcap"), dir.join("ur.json"));
    let out = bin()
        .args([
            "run",
            &scenario,
            "--set",
            &format!("ur.port={port}"),
            "--out",
        ])
        .arg(&log)
        .arg("--summary-json")
        .arg(&json)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("robot: URControl 5.23.0.0"), "{text}");
    assert!(
        text.contains("kp 0.01 s/kg against kp_crit 0.02436 s/kg"),
        "{text}"
    );
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["robot"]["packages"].as_u64(), Some(800));
    assert_eq!(v["robot"]["serial_number"], serde_json::Value::Null);
    assert!(
        v["messages"]["/ur/link"].as_u64() == Some(799),
        "{}",
        v["messages"]
    );
    // nothing meaningless goes out: a real robot's patient is not known, so neither their
    // force nor their body is drawn; the robot is
    for absent in ["/patient/wrench", "/patient/markers", "/patient/arm"] {
        assert!(
            v["messages"][absent].is_null(),
            "{absent}: {}",
            v["messages"]
        );
    }
    assert!(v["messages"]["/tf"].as_u64() > Some(0));
    assert!(server.wait().unwrap().success());
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut err, &mut rest).unwrap();
    assert!(
        rest.contains("connection 1: ") && rest.contains("at rest"),
        "{rest}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `ur-script` prints the robot program with its watchdog; nonsense rates are refused.
#[test]
fn ur_script_prints_the_program() {
    let out = bin()
        .args(["ur-script", "--watchdog-hz", "25"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(
        s.contains("rtde_set_watchdog(\"input_int_register_24\", 25, \"stop\")"),
        "{s}"
    );
    assert!(s.trim_end().ends_with("rehab_rtde()"), "{s}");
    let bad = bin()
        .args(["ur-script", "--watchdog-hz", "nan"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
}

/// `rehab-sim kinds` lists every kind of the table, with its path rule, its patients and its
/// settings' fields (the README and ARCHITECTURE.md point users to it).
#[test]
fn kinds_lists_every_kind_of_the_table() {
    let out = bin().arg("kinds").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for k in rehab_sim::kinds::KINDS {
        assert!(
            text.contains(&format!("{}: {}", k.name, k.about)),
            "{}",
            k.name
        );
        assert!(text.contains(k.path_rule) && text.contains(k.patient_rule));
        for f in (k.fields)() {
            assert!(text.contains(f), "{}: {f}", k.name);
        }
    }
    assert!(text.contains("isometric: ") && text.contains("directions_rad"));
}
