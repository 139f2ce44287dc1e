//! Tests with wall-clock deadlines, in a binary of their own so that nothing else runs
//! beside them: a daemon against flush intervals and real-time simulation, killed at random
//! moments, starved of disk. Five of them at once on two cores measured the scheduler (the
//! 1.5 s SIGKILL loss bound failed once so), and beside the other tests (a Spark job, a
//! report in Chromium) they would again; one at a time, here, they measure the daemon.

#[path = "../it/common/mod.rs"]
mod common;

mod faults;
mod losses;
