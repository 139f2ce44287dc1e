//! Reading an SVG as plotters writes it: its texts with position, anchor and size, its tags
//! and their attributes, polyline points, the legend's box.

#![allow(dead_code)]

/// One `<text>` of an SVG: position, anchor and content.
#[derive(Debug, Clone)]
pub struct Text {
    pub x: f64,
    pub y: f64,
    pub anchor: String,
    pub size: f64,
    pub text: String,
    pub rotated: bool,
    /// The `dy` shift: `0.76em` puts the text below `y`, `-0.5ex` above it.
    pub dy: String,
}

pub fn attr(tag: &str, name: &str) -> Option<String> {
    let key = format!(" {name}=\"");
    let i = tag.find(&key)? + key.len();
    let j = tag[i..].find('"')? + i;
    Some(tag[i..j].to_string())
}

pub fn num(tag: &str, name: &str) -> f64 {
    attr(tag, name)
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN)
}

pub fn texts(svg: &str) -> Vec<Text> {
    let mut out = vec![];
    let mut rest = svg;
    while let Some(i) = rest.find("<text ") {
        let after = &rest[i..];
        let Some(close) = after.find('>') else { break };
        let tag = &after[..close];
        let end = after.find("</text>").unwrap_or(after.len());
        out.push(Text {
            x: num(tag, "x"),
            y: num(tag, "y"),
            anchor: attr(tag, "text-anchor").unwrap_or_else(|| "start".into()),
            size: num(tag, "font-size"),
            text: after[close + 1..end].trim().replace("&amp;", "&"),
            rotated: tag.contains("rotate("),
            dy: attr(tag, "dy").unwrap_or_default(),
        });
        rest = &after[end.min(after.len())..];
        if end == after.len() {
            break;
        }
    }
    out
}

/// Every tag `<NAME ...>` of an SVG, as its text.
pub fn tags<'a>(svg: &'a str, name: &str) -> Vec<&'a str> {
    let open = format!("<{name} ");
    let mut out = vec![];
    let mut rest = svg;
    while let Some(i) = rest.find(&open) {
        let after = &rest[i..];
        let close = after.find('>').unwrap_or(after.len());
        out.push(&after[..close]);
        rest = &after[close..];
    }
    out
}

/// The legend's box (the translucent white rectangle with a black border): left, top, right,
/// bottom, px.
pub fn legend_box(svg: &str) -> (f64, f64, f64, f64) {
    tags(svg, "rect")
        .into_iter()
        .filter(|r| attr(r, "stroke").as_deref() == Some("#000000"))
        .map(|r| {
            let (x, y) = (num(r, "x"), num(r, "y"));
            (x, y, x + num(r, "width"), y + num(r, "height"))
        })
        .next()
        .expect("a legend box")
}

/// Every tag `<NAME ...>` with its byte offset in the SVG: later in the file is drawn on top.
pub fn tags_at<'a>(svg: &'a str, name: &str) -> Vec<(usize, &'a str)> {
    let open = format!("<{name} ");
    svg.match_indices(&open)
        .map(|(i, _)| {
            let close = svg[i..].find('>').map_or(svg.len(), |c| i + c);
            (i, &svg[i..close])
        })
        .collect()
}

pub fn points(polyline: &str) -> Vec<(f64, f64)> {
    attr(polyline, "points")
        .unwrap_or_default()
        .split_whitespace()
        .filter_map(|p| {
            let (x, y) = p.split_once(',')?;
            Some((x.parse().ok()?, y.parse().ok()?))
        })
        .collect()
}

/// Horizontal extent of a text, estimated at 0.62 em per character (DejaVu Sans digits and
/// capitals are 0.55–0.70 em).
pub fn extent(t: &Text) -> (f64, f64) {
    let w = 0.62 * t.size * t.text.chars().count() as f64;
    match t.anchor.as_str() {
        "middle" => (t.x - w / 2.0, t.x + w / 2.0),
        "end" => (t.x - w, t.x),
        _ => (t.x, t.x + w),
    }
}

/// Tick labels: short numeric texts.
pub fn is_tick(t: &Text) -> bool {
    !t.text.is_empty()
        && t.text.len() <= 8
        && t.text
            .chars()
            .all(|c| c.is_ascii_digit() || c == '.' || c == '-')
}

impl Text {
    /// Top and bottom of the text's box, px.
    pub fn rows(&self) -> (f64, f64) {
        if self.dy.starts_with('-') {
            (self.y - self.size, self.y)
        } else if self.dy.ends_with("em") {
            (self.y, self.y + self.size)
        } else {
            (self.y - self.size / 2.0, self.y + self.size / 2.0)
        }
    }
}
