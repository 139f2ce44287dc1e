//! TCP_NODELAY on the Foxglove SDK's listening socket, which the SDK neither sets nor lets
//! us set: found among the process's descriptors by its port.

/// Set TCP_NODELAY on the SDK's listening socket (accepted sockets inherit it on Linux).
///
/// The SDK writes one WebSocket frame per message and does not disable Nagle's algorithm, so
/// small frames wait for the peer's delayed ACK: 10–30 ms on loopback (measured with
/// `roadlog bench live`). The SDK offers no socket option and no way to pass our own listener,
/// so the listening socket is found among our descriptors by its port. Returns whether it was
/// found and set.
pub fn set_listener_nodelay(port: u16) -> bool {
    let Ok(dir) = std::fs::read_dir("/proc/self/fd") else {
        return false;
    };
    let mut done = false;
    for e in dir.flatten() {
        let Some(fd) = e.file_name().to_str().and_then(|s| s.parse::<i32>().ok()) else {
            continue;
        };
        // SAFETY: getsockname/getsockopt/setsockopt on a descriptor of this process with
        // correctly sized buffers; a non-socket descriptor makes them fail harmlessly.
        unsafe {
            let mut ss: libc::sockaddr_storage = std::mem::zeroed();
            let mut len = std::mem::size_of::<libc::sockaddr_storage>() as libc::socklen_t;
            if libc::getsockname(fd, &mut ss as *mut _ as *mut libc::sockaddr, &mut len) != 0 {
                continue;
            }
            let p = match ss.ss_family as i32 {
                libc::AF_INET => {
                    let a = &*(&ss as *const _ as *const libc::sockaddr_in);
                    u16::from_be(a.sin_port)
                }
                libc::AF_INET6 => {
                    let a = &*(&ss as *const _ as *const libc::sockaddr_in6);
                    u16::from_be(a.sin6_port)
                }
                _ => continue,
            };
            if p != port {
                continue;
            }
            let mut listening: libc::c_int = 0;
            let mut l = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
            if libc::getsockopt(
                fd,
                libc::SOL_SOCKET,
                libc::SO_ACCEPTCONN,
                &mut listening as *mut _ as *mut libc::c_void,
                &mut l,
            ) != 0
                || listening == 0
            {
                continue;
            }
            let one: libc::c_int = 1;
            if libc::setsockopt(
                fd,
                libc::IPPROTO_TCP,
                libc::TCP_NODELAY,
                &one as *const _ as *const libc::c_void,
                std::mem::size_of::<libc::c_int>() as libc::socklen_t,
            ) == 0
            {
                done = true;
            }
        }
    }
    done
}

#[cfg(test)]
mod tests {
    use crate::sinks::live::LiveSink;
    use std::time::Duration;

    /// An integer socket option of `fd` (0 when it cannot be read).
    fn int_option(fd: i32, level: i32, name: i32) -> i32 {
        let (mut v, mut l) = (0i32, 4 as libc::socklen_t);
        // SAFETY: getsockopt into a correctly sized int on a descriptor of this process.
        unsafe { libc::getsockopt(fd, level, name, &mut v as *mut _ as *mut _, &mut l) };
        v
    }

    /// Descriptors of this process whose TCP socket is bound to `port` and not listening:
    /// the server's side of accepted connections. Returns their TCP_NODELAY values.
    fn accepted_nodelay(port: u16) -> Vec<i32> {
        let mut out = vec![];
        for e in std::fs::read_dir("/proc/self/fd").unwrap().flatten() {
            let Some(fd) = e.file_name().to_str().and_then(|s| s.parse::<i32>().ok()) else {
                continue;
            };
            // SAFETY: as in set_listener_nodelay.
            unsafe {
                let mut a: libc::sockaddr_in = std::mem::zeroed();
                let mut len = std::mem::size_of::<libc::sockaddr_in>() as libc::socklen_t;
                if libc::getsockname(fd, &mut a as *mut _ as *mut libc::sockaddr, &mut len) != 0
                    || a.sin_family as i32 != libc::AF_INET
                    || u16::from_be(a.sin_port) != port
                {
                    continue;
                }
                if int_option(fd, libc::SOL_SOCKET, libc::SO_ACCEPTCONN) != 0 {
                    continue;
                }
                out.push(int_option(fd, libc::IPPROTO_TCP, libc::TCP_NODELAY));
            }
        }
        out
    }

    #[test]
    fn accepted_connections_do_not_wait_for_nagle() {
        let mut live = LiveSink::start("127.0.0.1:0", 16).unwrap();
        let _c = std::net::TcpStream::connect(live.addr).unwrap();
        // The gate sets the option right after accept: wait for the accepted socket to
        // appear with it (seen between the two, it reads 0; never set, the test fails).
        let mut found = vec![];
        for _ in 0..100 {
            found = accepted_nodelay(live.addr.port());
            if found == [1] {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        assert_eq!(
            found,
            vec![1],
            "the server's end of the connection has TCP_NODELAY"
        );
        live.stop();
    }
}
