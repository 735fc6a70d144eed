//! Authentication allocates nothing per message: stamping (sequence and HMAC-SHA256 under
//! the cell key) and checking (MAC, replay, one source) run in the 500 Hz loop. A
//! counting global allocator sees every allocation of this test binary.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use hrc_bus::auth::{CellKey, Guard, Signer};
use hrc_msgs::{Message, channels, hrc};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: every call is passed to the system allocator unchanged; only a counter is added.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's layout is passed on as given.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: as for `dealloc`; the new size is the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn stamping_and_checking_allocate_nothing_per_message() {
    let key = Arc::new(CellKey::from_bytes(&[7u8; 32]));
    let bridge = Signer::new(1, Some(key.clone()));
    let controller = Signer::new(2, Some(key.clone()));
    let mut guard = Guard::new(Some(key)).one_source(300_000);
    let mut state = hrc::Ur10eState { seq: 1, q_rad: [0.1; 6], ..Default::default() }.encode().expect("encodes");
    let mut cmd = hrc::JointVelocityCommand { seq: 1, qd_radps: [0.1; 6], ..Default::default() }.encode().expect("e");
    let mut now = 1_000_000;
    let mut tick = |now: i64| {
        assert!(bridge.stamp(channels::UR10E_STATE, &mut state));
        guard.check(channels::UR10E_STATE, &state, now).expect("a genuine state passes");
        assert!(controller.stamp(channels::JOINT_VELOCITY_COMMAND, &mut cmd));
    };
    // The first message from a sender may set up what the guard keeps of it.
    for _ in 0..10 {
        now += 2000;
        tick(now);
    }
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for _ in 0..10_000 {
        now += 2000;
        tick(now);
    }
    let allocated = ALLOCATIONS.load(Ordering::Relaxed) - before;
    assert_eq!(allocated, 0, "{allocated} allocations in 10 000 ticks of stamp, check and stamp");
    // The counter counts: a message encoded anew allocates.
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let fresh = hrc::JointVelocityCommand::default().encode().expect("encodes");
    assert!(ALLOCATIONS.load(Ordering::Relaxed) > before && !fresh.is_empty());
}
