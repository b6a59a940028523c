//! Real-time scheduling for the control loop and the threads that carry its I/O: SCHED_FIFO
//! for a thread, the process's memory locked in RAM.

use crate::RealtimeError;

/// Puts the calling thread under SCHED_FIFO at `priority` (1-99).
pub fn raise_priority(priority: u8) -> Result<(), RealtimeError> {
    use thread_priority::{
        RealtimeThreadSchedulePolicy, ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
    };
    let value = ThreadPriorityValue::try_from(priority)
        .map_err(|reason| RealtimeError::Priority { priority, reason })?;
    thread_priority::set_thread_priority_and_policy(
        thread_priority::thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    )
    .map_err(RealtimeError::Scheduling)
}

/// Locks the process's memory in RAM, now and for what it maps later, as real-time programs
/// do: a page fault on the control thread can cost milliseconds. Only where that cannot
/// starve the process of memory: as root, or with an unlimited `RLIMIT_MEMLOCK`.
#[cfg(target_os = "linux")]
pub fn lock_memory() -> Result<(), RealtimeError> {
    use nix::sys::mman::{MlockAllFlags, mlockall};
    use nix::sys::resource::{RLIM_INFINITY, Resource, getrlimit};
    let (soft, _) = getrlimit(Resource::RLIMIT_MEMLOCK)?;
    if !nix::unistd::geteuid().is_root() && soft != RLIM_INFINITY {
        return Err(RealtimeError::MemlockLimit { limit: soft });
    }
    Ok(mlockall(
        MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE,
    )?)
}

/// Memory locking is Linux-only here.
#[cfg(not(target_os = "linux"))]
pub fn lock_memory() -> Result<(), RealtimeError> {
    Err(RealtimeError::Unsupported)
}
