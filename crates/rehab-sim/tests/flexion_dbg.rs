#![allow(clippy::unwrap_used, missing_docs)]
use rehab_sim::flexion::{run_with, FlexionRun};
#[test]
fn dbg() {
    let mut last = 0.0;
    let mut r = FlexionRun::paper(0.10);
    r.disturbance_n = 20.0;
    let res = run_with(&r, &mut |t, q, qd, tau, f| {
        let m = qd.abs().max();
        if (t * 10.0).floor() != (last * 10.0f64).floor() || m > 5.0 {
            println!(
                "t {t:.3} max qd {m:.3} q {:?} tau {:?} f {:?}",
                q.as_slice(),
                tau.as_slice(),
                f.as_slice()
            );
        }
        last = t;
        m < 5.0
    })
    .unwrap();
    println!("{res:?}");
}
