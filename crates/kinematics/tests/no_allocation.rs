//! The per-tick calls allocate nothing once their buffers exist: counted by a
//! global allocator wrapper (this test binary holds only this test, so no other
//! thread allocates while it counts).

mod common;

use nalgebra::{Matrix6xX, Vector3, Vector6};
use servo_kinematics::{damped_least_squares, singularity_measures, Damping, ResolvedRate};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn fk_jacobian_and_resolved_rate_do_not_allocate() {
    let chain = common::ur5();
    // A 5-joint chain exercises the padded (n < 6) Gram path.
    let five = servo_kinematics::SerialChain::new(
        chain.joints()[..5].to_vec(),
        nalgebra::Isometry3::identity(),
    )
    .unwrap();
    let mut frames = Vec::with_capacity(7);
    let mut jacobian = Matrix6xX::zeros(6);
    let mut jacobian5 = Matrix6xX::zeros(5);
    let mut qdot5 = vec![0.0; 5];
    let mut rate = ResolvedRate::new(chain.clone(), Damping::default(), 0.01).unwrap();
    let twist = Vector6::new(0.05, -0.02, 0.03, 0.1, 0.0, -0.2);
    // Near the wrist singularity too, where the damped branch runs.
    let configurations = [
        [0.3, -1.2, 1.4, -1.6, -1.2, 0.5],
        [0.3, -1.2, 1.4, -1.6, 1e-4, 0.5],
    ];

    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for q in &configurations {
        chain.tip_pose(q).unwrap();
        chain.link_frames(q, &mut frames).unwrap();
        chain
            .jacobian(q, &Vector3::new(0.0, 0.0, 0.1), &mut jacobian)
            .unwrap();
        singularity_measures(&jacobian).unwrap();
        rate.solve(q, &twist).unwrap();
        five.jacobian(&q[..5], &Vector3::zeros(), &mut jacobian5)
            .unwrap();
        damped_least_squares(&jacobian5, &twist, &Damping::default(), &mut qdot5).unwrap();
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(after - before, 0, "allocations in the per-tick path");
}
