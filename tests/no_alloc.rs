//! A counting global allocator proves that no per-step call allocates: thousands of calls of
//! every dynamics routine (and, as they land, every controller step) with zero allocations
//! on the calling thread.
#![allow(clippy::unwrap_used, clippy::expect_used, unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use nalgebra::{SVector, Vector3};
use rehab::core::robot::ur5::{self, Ur5Singularity, UR5_DH};
use rehab::core::robot::{Data, Model};

struct Counting;

thread_local! {
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        COUNT.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        COUNT.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations<F: FnMut()>(mut f: F) -> u64 {
    let before = COUNT.with(Cell::get);
    f();
    COUNT.with(Cell::get) - before
}

#[test]
fn dynamics_calls_allocate_nothing() {
    let model =
        Model::<6>::from_urdf_str(include_str!("../urdf/ur5.urdf"), "base_link", "tool0").unwrap();
    let mut d = Data::new(&model);
    let mut q = SVector::<f64, 6>::from([0.1, -1.0, 1.2, -0.7, 1.1, 0.3]);
    let qd = SVector::<f64, 6>::from([0.2, -0.1, 0.3, 0.1, -0.2, 0.4]);
    let tau = SVector::<f64, 6>::from([1.0, 20.0, 5.0, 0.5, 0.2, 0.1]);
    let w = SVector::<f64, 6>::from([1.0, 2.0, 3.0, 0.1, 0.2, 0.3]);
    let mut sink = 0.0;
    let n = allocations(|| {
        for k in 0..5000 {
            q[0] = 0.1 + 1e-4 * f64::from(k);
            model.forward_kinematics(&mut d, &q);
            sink += model.jacobian(&mut d, &q)[(0, 0)];
            sink += model.jacobian_dot(&mut d, &q, &qd)[(1, 1)];
            sink += model.point_jacobian(&mut d, &q, 3, &Vector3::new(0.1, 0.0, 0.0))[(2, 2)];
            sink += model
                .analytic_jacobian(&mut d, &q)
                .map_or(0.0, |j| j[(3, 0)]);
            sink += model.rnea(&mut d, &q, &qd, &tau)[0];
            sink += model.crba(&mut d, &q)[(0, 0)];
            sink += model.gravity(&mut d, &q)[1];
            sink += model.coriolis(&mut d, &q, &qd)[(1, 2)];
            sink += model.mass_matrix_dot(&d, &qd)[(0, 1)];
            sink += model.forward_dynamics(&mut d, &q, &qd, &tau).unwrap()[2];
            sink += model.wrench_to_torque(&mut d, &q, &w)[3];
            sink += model.kinetic_energy(&mut d, &q, &qd) + model.potential_energy(&mut d, &q);
            let j = *model.jacobian(&mut d, &q);
            let s = Ur5Singularity::at(&UR5_DH, &q);
            let lam = ur5::dls_damping(s.wrist, 0.2, 0.05);
            sink += ur5::damped_pseudo_inverse(&j, lam).map_or(0.0, |m| m[(0, 0)]);
            sink += ur5::manipulability(&j);
            let t = model.tip_pose(&mut d, &q).to_homogeneous();
            sink += ur5::inverse_kinematics_nearest(&UR5_DH, &t, &q).map_or(0.0, |x| x[0]);
        }
    });
    assert!(sink.is_finite());
    assert_eq!(n, 0, "{n} allocations in the dynamics hot path");
}

#[test]
fn the_counter_counts() {
    let n = allocations(|| {
        let v: Vec<u8> = Vec::with_capacity(16);
        std::hint::black_box(v);
    });
    assert_eq!(n, 1);
}
