//! A scan of every number a page or a terminal shows: the shapes a reader stumbles on (190
//! digits of a tiny value, `± 0.0000`, `-0.0`, `NaN`) are reported with their context.

/// The most decimals a shown number may have (beyond: scientific form).
pub const MAX_DECIMALS: usize = 6;
/// The most significant digits a shown number with a fraction may have.
pub const MAX_DIGITS: usize = 8;

/// A page's text as a reader sees it: styles dropped, tags stripped (an SVG's text kept),
/// entities unescaped.
pub fn html_text(html: &str) -> String {
    let mut s = html.to_string();
    while let (Some(a), Some(b)) = (s.find("<style"), s.find("</style>")) {
        if b < a {
            break;
        }
        s.replace_range(a..b + "</style>".len(), " ");
    }
    let mut out = String::with_capacity(s.len());
    let mut in_tag = false;
    for c in s.chars() {
        match c {
            '<' => in_tag = true,
            '>' if in_tag => {
                in_tag = false;
                out.push(' ');
            }
            c if !in_tag => out.push(c),
            _ => {}
        }
    }
    out.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&#39;", "'")
        .replace("&amp;", "&")
}

/// Every badly shown number of `text`, each as `why: …context…`.
pub fn unreadable_numbers(text: &str) -> Vec<String> {
    let b = text.as_bytes();
    let mut out = vec![];
    let context = |from: usize, to: usize| {
        let (mut a, mut z) = (from.saturating_sub(30), (to + 30).min(text.len()));
        while !text.is_char_boundary(a) {
            a -= 1;
        }
        while !text.is_char_boundary(z) {
            z += 1;
        }
        text[a..z].replace('\n', " ")
    };
    for word in ["NaN", "inf", "Infinity"] {
        for (i, _) in text.match_indices(word) {
            let before = text[..i].chars().next_back();
            let after = text[i + word.len()..].chars().next();
            if !before.is_some_and(char::is_alphanumeric)
                && !after.is_some_and(char::is_alphanumeric)
            {
                out.push(format!("{word}: {}", context(i, i + word.len())));
            }
        }
    }
    let mut i = 0;
    while i < b.len() {
        if !b[i].is_ascii_digit() || (i > 0 && (b[i - 1].is_ascii_digit() || b[i - 1] == b'.')) {
            i += 1;
            continue;
        }
        let start = i;
        while i < b.len() && b[i].is_ascii_digit() {
            i += 1;
        }
        let mut fraction = "";
        if i + 1 < b.len() && b[i] == b'.' && b[i + 1].is_ascii_digit() {
            let f = i + 1;
            i += 1;
            while i < b.len() && b[i].is_ascii_digit() {
                i += 1;
            }
            fraction = &text[f..i];
        }
        let scientific = i + 1 < b.len()
            && b[i] == b'e'
            && (b[i + 1].is_ascii_digit()
                || (b[i + 1] == b'-' && i + 2 < b.len() && b[i + 2].is_ascii_digit()));
        let number = &text[start..i];
        let value: f64 = number.parse().unwrap_or(f64::NAN);
        let digits = number
            .trim_start_matches(['0', '.'])
            .chars()
            .filter(char::is_ascii_digit)
            .count();
        let sign = start > 0
            && b[start - 1] == b'-'
            && (start == 1 || b" (=:>\t\n,[".contains(&b[start - 2]));
        let after_pm = text[..start].trim_end().ends_with('±');
        let why = if !scientific && fraction.len() > MAX_DECIMALS {
            Some("more decimals than a reader can use")
        } else if !fraction.is_empty() && digits > MAX_DIGITS {
            Some("more significant digits than a measurement has")
        } else if sign && value == 0.0 {
            Some("a negative zero")
        } else if after_pm && value == 0.0 && !fraction.is_empty() {
            Some("an uncertainty shown as zero")
        } else {
            None
        };
        if let Some(why) = why {
            out.push(format!("{why}: {}", context(start, i)));
        }
    }
    out
}

/// Two JSON trees equal, numbers to a relative 1e-9 (sums folded in another order), the
/// first difference named by its path.
pub fn same_json(a: &serde_json::Value, b: &serde_json::Value, at: &str) {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                let null = Value::Null;
                same_json(
                    x.get(k).unwrap_or(&null),
                    y.get(k).unwrap_or(&null),
                    &format!("{at}.{k}"),
                );
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(
                x.len(),
                y.len(),
                "{at}: {} against {} items",
                x.len(),
                y.len()
            );
            for (i, (u, v)) in x.iter().zip(y).enumerate() {
                same_json(u, v, &format!("{at}[{i}]"));
            }
        }
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (
                x.as_f64().unwrap_or(f64::NAN),
                y.as_f64().unwrap_or(f64::NAN),
            );
            assert!(
                (x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1e-12),
                "{at}: {x} against {y}"
            );
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}
