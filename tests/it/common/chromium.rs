//! Headless Chromium for the report's tests: find it (or fail when CI requires it), take a
//! screenshot of a page or a figure, read its pixels.

#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

/// The flags every run uses: no sandbox (root in CI), no GPU, no network, one device pixel
/// per CSS pixel (pixel checks read SVG coordinates).
const FLAGS: [&str; 8] = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--no-first-run",
    "--disable-background-networking",
    "--enable-logging=stderr",
    "--v=0",
    "--force-device-scale-factor=1",
];

/// The installed Chromium's command, or `None` (the test then skips) — unless
/// `ROADLOG_REQUIRE_CHROMIUM` is set, as `.ci/run` does: then a missing Chromium fails.
pub fn find() -> Option<&'static str> {
    let found = ["chromium", "chromium-browser"].into_iter().find(|c| {
        Command::new(c)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    });
    if found.is_none() {
        assert!(
            std::env::var_os("ROADLOG_REQUIRE_CHROMIUM").is_none(),
            "chromium is not installed (apt-get install chromium)"
        );
        eprintln!("skipped: no chromium (CI installs it)");
    }
    found
}

/// Run `chromium` on `url` with a window of `size` and `extra` arguments; its own profile in
/// `scratch`.
pub fn run(
    chromium: &str,
    url: &str,
    size: (u32, u32),
    scratch: &Path,
    extra: &[String],
) -> Output {
    Command::new(chromium)
        .args(FLAGS)
        .arg(format!("--window-size={},{}", size.0, size.1))
        .arg(format!(
            "--user-data-dir={}",
            scratch.join("chromium-profile").display()
        ))
        .args(extra)
        .arg(url)
        .output()
        .expect("chromium runs")
}

/// A screenshot's pixels, RGB.
pub struct Image {
    pub width: usize,
    pub height: usize,
    rgb: Vec<[u8; 3]>,
}

impl Image {
    pub fn read(png_file: &Path) -> Image {
        let file = std::fs::File::open(png_file).expect("the screenshot exists");
        let mut r = png::Decoder::new(std::io::BufReader::new(file))
            .read_info()
            .expect("a PNG");
        let mut buf = vec![0; r.output_buffer_size()];
        let info = r.next_frame(&mut buf).expect("a PNG frame");
        let n = info.color_type.samples();
        let rgb = buf[..info.line_size * info.height as usize]
            .chunks(n)
            .map(|p| {
                if n >= 3 {
                    [p[0], p[1], p[2]]
                } else {
                    [p[0], p[0], p[0]]
                }
            })
            .collect();
        Image {
            width: info.width as usize,
            height: info.height as usize,
            rgb,
        }
    }

    /// The pixel at `(x, y)`, white outside the image.
    pub fn at(&self, x: f64, y: f64) -> [u8; 3] {
        let (x, y) = (x.round(), y.round());
        if x < 0.0 || y < 0.0 || x as usize >= self.width || y as usize >= self.height {
            return [255, 255, 255];
        }
        self.rgb[y as usize * self.width + x as usize]
    }

    /// Rows holding anything darker than light grey.
    pub fn used_rows(&self) -> usize {
        (0..self.height)
            .filter(|y| {
                self.rgb[y * self.width..(y + 1) * self.width]
                    .iter()
                    .any(|p| p[0] < 200)
            })
            .count()
    }
}

/// Screenshot of an SVG figure at its own size, drawn at the window's top left as a page
/// would show it (`<img>` in a margin-free page).
pub fn figure(chromium: &str, svg_file: &Path, size: (u32, u32), scratch: &Path) -> Image {
    let page = scratch.join("figure.html");
    let html = format!(
        "<!doctype html><html><body style=\"margin:0;background:#fff\">\
         <img src=\"file://{}\" width=\"{}\" height=\"{}\"></body></html>",
        svg_file.display(),
        size.0,
        size.1
    );
    std::fs::write(&page, html).expect("write the page");
    let shot = scratch.join("figure.png");
    let _ = std::fs::remove_file(&shot);
    let out = run(
        chromium,
        &format!("file://{}", page.display()),
        size,
        scratch,
        &[format!("--screenshot={}", shot.display())],
    );
    assert!(
        out.status.success(),
        "chromium failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Image::read(&shot)
}

/// Parse `#RRGGBB`.
pub fn hex(c: &str) -> [u8; 3] {
    let v = u32::from_str_radix(c.trim_start_matches('#'), 16).unwrap_or(0);
    [(v >> 16) as u8, (v >> 8) as u8, v as u8]
}

/// Whether two colours are within `tol` on every channel.
pub fn near(a: [u8; 3], b: [u8; 3], tol: u8) -> bool {
    a.iter().zip(b).all(|(x, y)| x.abs_diff(y) <= tol)
}
