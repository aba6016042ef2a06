//! The hot path — one IMU epoch: reading, mechanization, propagation, updates, evaluation and
//! the output records — does not allocate: a run ten times longer makes (almost) no more heap
//! allocations. Counted with a global allocator in this test binary only.

use navfuse::scenarios::{self, RunOptions};
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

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

fn allocations_for(path: &str, duration_s: f64) -> (u64, u64) {
    let dir = tempfile::tempdir().unwrap();
    let mut loaded = scenarios::load_scenario(Path::new(path)).unwrap();
    let start = loaded.scenario.time.start_s.unwrap();
    loaded.scenario.time.end_s = Some(start + duration_s);
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let s =
        scenarios::run(&loaded, RunOptions { out_dir: Some(dir.path().to_path_buf()), ..Default::default() })
            .unwrap();
    (ALLOCATIONS.load(Ordering::Relaxed) - before, s.imu_epochs)
}

#[test]
fn a_longer_run_does_not_allocate_more() {
    let Some(_) = data_location::drive_for_test("kingston2008-navinst") else { return };
    for path in ["scenarios/kingston/kfgins-parity.yaml", "scenarios/kingston/default.yaml"] {
        let (short, n_short) = allocations_for(path, 300.0);
        let (long, n_long) = allocations_for(path, 3000.0);
        let extra_epochs = n_long - n_short;
        let extra = long.saturating_sub(short);
        eprintln!("{path}: {short} allocations for {n_short} epochs, {long} for {n_long}");
        // Allow a handful (buffer growth, warnings); a per-epoch allocation would add ≥ 27 000.
        assert!(extra * 1000 < extra_epochs, "{extra} more allocations for {extra_epochs} more epochs");
    }
}
