//! A loopback TCP proxy between a client and a server, to throttle or cut the link: every
//! connection is pumped both ways by two threads; [`Proxy::cut`] closes every open
//! connection and refuses new ones until [`Proxy::restore`]; `bytes_per_s` limits each
//! direction of each connection (a slow LTE link).

use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

pub struct Proxy {
    pub port: u16,
    cut: Arc<AtomicBool>,
    /// Bytes forwarded client → server.
    pub up_bytes: Arc<AtomicU64>,
}

impl Proxy {
    /// Listen on 127.0.0.1 and forward to `127.0.0.1:target`.
    pub fn start(target: u16, bytes_per_s: Option<u64>) -> Self {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        let port = l.local_addr().unwrap().port();
        let cut = Arc::new(AtomicBool::new(false));
        let up_bytes = Arc::new(AtomicU64::new(0));
        let (c, up) = (cut.clone(), up_bytes.clone());
        std::thread::spawn(move || {
            for client in l.incoming().flatten() {
                if c.load(Ordering::Relaxed) {
                    let _ = client.shutdown(Shutdown::Both);
                    continue;
                }
                let Ok(server) = TcpStream::connect(("127.0.0.1", target)) else {
                    continue;
                };
                for (from, to, count) in [
                    (
                        client.try_clone().unwrap(),
                        server.try_clone().unwrap(),
                        Some(up.clone()),
                    ),
                    (server, client, None),
                ] {
                    let c = c.clone();
                    std::thread::spawn(move || pump(from, to, &c, bytes_per_s, count));
                }
            }
        });
        Self {
            port,
            cut,
            up_bytes,
        }
    }

    pub fn cut(&self) {
        self.cut.store(true, Ordering::Relaxed);
    }

    pub fn restore(&self) {
        self.cut.store(false, Ordering::Relaxed);
    }
}

fn pump(
    mut from: TcpStream,
    mut to: TcpStream,
    cut: &AtomicBool,
    bytes_per_s: Option<u64>,
    count: Option<Arc<AtomicU64>>,
) {
    let _ = from.set_read_timeout(Some(Duration::from_millis(50)));
    let mut buf = vec![0u8; 16 * 1024];
    loop {
        if cut.load(Ordering::Relaxed) {
            break;
        }
        let want = match bytes_per_s {
            // At most a 20th of a second's worth per read, then the pause it costs.
            Some(r) => ((r / 20).max(1) as usize).min(buf.len()),
            None => buf.len(),
        };
        match from.read(&mut buf[..want]) {
            Ok(0) => break,
            Ok(n) => {
                if to.write_all(&buf[..n]).is_err() {
                    break;
                }
                if let Some(c) = &count {
                    c.fetch_add(n as u64, Ordering::Relaxed);
                }
                if let Some(r) = bytes_per_s {
                    std::thread::sleep(Duration::from_secs_f64(n as f64 / r as f64));
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => break,
        }
    }
    let _ = from.shutdown(Shutdown::Both);
    let _ = to.shutdown(Shutdown::Both);
}
