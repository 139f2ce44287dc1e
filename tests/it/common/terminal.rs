//! A command's stderr on a real terminal (a pseudo-terminal) or on a pipe, as a user or a
//! script would see it.

#![allow(dead_code)]

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::process::{Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Run `cmd` with stderr on a pty (`TERM=xterm`, stdout discarded); its exit status and what
/// the terminal showed.
pub fn stderr_on_a_terminal(mut cmd: Command) -> (ExitStatus, String) {
    let (mut master, slave) = super::pty_pair();
    // SAFETY: a duplicate of the slave's descriptor, owned by the child's stderr from here.
    let fd = unsafe { OwnedFd::from_raw_fd(libc::dup(slave.as_raw_fd())) };
    // The terminal is read while the command runs: a pty holds only a few KiB, and a slow
    // machine redraws a bar often enough to fill it and block the child on its write.
    let done = Arc::new(AtomicBool::new(false));
    let finished = done.clone();
    let reader = std::thread::spawn(move || {
        use std::io::Read;
        serialport::SerialPort::set_timeout(&mut master, std::time::Duration::from_millis(300))
            .expect("a pty timeout");
        let (mut seen, mut buf) = (vec![], [0u8; 4096]);
        loop {
            match master.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => seen.extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {
                    if finished.load(Ordering::Relaxed) {
                        break;
                    }
                }
                Err(_) => break,
            }
        }
        seen
    });
    let status = cmd
        .env("TERM", "xterm")
        .stderr(Stdio::from(fd))
        .stdout(Stdio::null())
        .status()
        .expect("the command runs");
    done.store(true, Ordering::Relaxed);
    let seen = reader.join().expect("the pty reader");
    drop(slave);
    (status, String::from_utf8_lossy(&seen).into_owned())
}

/// Run `cmd` with stderr on a pipe (stdout discarded); its exit status and stderr.
pub fn stderr_on_a_pipe(mut cmd: Command) -> (ExitStatus, String) {
    let out = cmd
        .env("TERM", "xterm")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .expect("the command runs");
    (
        out.status,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}
