//! The `robust` feature links the system OpenBLAS through rehab-core's build script (issue
//! #16): a certificate solves an SDP whose eigenvalue and Cholesky steps call LAPACK. CI
//! builds this test with the library hidden (the build stops, naming the packages), then
//! with it in place (the build succeeds, no cleaning).
#![cfg(feature = "robust")]
#![allow(clippy::unwrap_used, missing_docs)]

use nalgebra::DMatrix;
use rehab_core::analysis::robust::certify_maps;

#[test]
fn an_sdp_certificate_runs_on_the_linked_lapack() {
    // two contracting maps with a common quadratic Lyapunov function
    let a = DMatrix::from_row_slice(2, 2, &[0.5, 0.2, 0.0, 0.4]);
    let b = DMatrix::from_row_slice(2, 2, &[0.3, 0.0, -0.2, 0.6]);
    let rep = certify_maps(&[a, b], 1e-3).unwrap();
    assert!(rep.certified, "{rep:?}");
    let rho = rep.decay_rate.unwrap();
    assert!(rho < 1.0 && rho >= rep.worst_frozen_radius - 1e-9, "{rho}");
}
