//! The house rules of ARCHITECTURE.md, checked on the source text:
//! * each room of the root package uses only the rooms its row of the table allows, and no
//!   command uses another command;
//! * no import circle between the rooms of the core crate;
//! * no source file over 600 lines and no function over 100 lines, except those
//!   ARCHITECTURE.md names (with the reason) under "Long functions and files".
//!
//! A reference is any `crate::ROOM` (or `roadlog_core::`) outside comments; `super::` stays
//! inside a room by construction. Run alone: `cargo test --test architecture`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Room → the rooms it may use (the table in ARCHITECTURE.md). `core` is the
/// `roadlog-core` crate, re-exported as `roadlog::core`.
const ROOT_RULES: &[(&str, &[&str])] = &[
    ("os", &["core"]),
    ("config", &["core", "os", "storage"]),
    ("storage", &["core", "os"]),
    ("sources", &["core", "os", "config", "storage"]),
    ("sinks", &["core", "os", "config", "storage"]),
    ("upload", &["core", "os", "config", "storage"]),
    ("mqtt", &["core", "os", "config", "storage", "upload"]),
    (
        "lake",
        &["core", "os", "config", "storage", "upload", "offline"],
    ),
    (
        "runtime",
        &[
            "core", "os", "config", "storage", "sources", "sinks", "mqtt",
        ],
    ),
    (
        "offline",
        &["core", "os", "config", "storage", "sources", "sinks"],
    ),
    (
        "commands",
        &[
            "core", "os", "config", "storage", "sources", "sinks", "upload", "mqtt", "runtime",
            "offline", "lake",
        ],
    ),
];

const MAX_FILE_LINES: usize = 600;
const MAX_FN_LINES: usize = 100;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The text without `//` comments (doc links name other rooms without using them).
fn code_of(text: &str) -> String {
    text.lines()
        .map(|l| match l.find("//") {
            // Not inside a string literal such as "ws://": an even number of quotes before.
            Some(i) if l[..i].matches('"').count() % 2 == 0 => &l[..i],
            _ => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The first path component of `p` under `base` (`config/mod.rs` and `config.rs` → config).
fn room_of(base: &Path, p: &Path) -> String {
    let rel = p.strip_prefix(base).unwrap();
    let first = rel
        .components()
        .next()
        .unwrap()
        .as_os_str()
        .to_string_lossy();
    first.trim_end_matches(".rs").to_string()
}

/// `crate::X` names in `code` (and `roadlog_core::` as `core`).
fn rooms_used(code: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for (i, _) in code.match_indices("crate::") {
        let rest = &code[i + 7..];
        let name: String = rest
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        if !name.is_empty() {
            out.insert(name);
        }
    }
    if code.contains("roadlog_core::") {
        out.insert("core".into());
    }
    // The MCAP reader crate is the storage room's reader, re-exported there.
    if code.contains("roadlog_mcap::") {
        out.insert("storage".into());
    }
    out
}

#[test]
fn each_room_uses_only_what_its_row_allows_and_no_command_uses_another() {
    let src = Path::new(ROOT).join("src");
    let mut files = vec![];
    rust_files(&src, &mut files);
    let rules: BTreeMap<&str, &[&str]> = ROOT_RULES.iter().copied().collect();
    let commands: BTreeSet<String> = std::fs::read_dir(src.join("commands"))
        .unwrap()
        .map(|e| room_of(&src.join("commands"), &e.unwrap().path()))
        .filter(|c| c != "mod")
        .collect();
    let mut broken = vec![];
    for f in &files {
        let room = room_of(&src, f);
        if room == "main" || room == "lib" {
            continue;
        }
        let Some(allowed) = rules.get(room.as_str()) else {
            broken.push(format!(
                "{}: room `{room}` is not in the table",
                f.display()
            ));
            continue;
        };
        let code = code_of(&std::fs::read_to_string(f).unwrap());
        for used in rooms_used(&code) {
            if used != room && used != "VERSION" && !allowed.contains(&used.as_str()) {
                broken.push(format!("{}: {room} uses {used}", f.display()));
            }
        }
        // A command's own files (commands/X.rs, commands/X/…) may not reach another command.
        if room == "commands" {
            let rel = f.strip_prefix(src.join("commands")).unwrap();
            let own = room_of(&src.join("commands"), &src.join("commands").join(rel));
            for other in &commands {
                if *other == own || own == "mod" {
                    continue;
                }
                let top_level = rel.components().count() == 1;
                let via_super = top_level && code.contains(&format!("super::{other}::"));
                if via_super || code.contains(&format!("crate::commands::{other}")) {
                    broken.push(format!(
                        "{}: command {own} uses command {other}",
                        f.display()
                    ));
                }
            }
        }
    }
    assert!(broken.is_empty(), "{}", broken.join("\n"));
}

/// The core's rooms and whom each uses.
fn core_graph() -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(ROOT).join("crates/roadlog-core/src");
    let mut files = vec![];
    rust_files(&src, &mut files);
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in &files {
        let room = room_of(&src, f);
        if room == "lib" {
            continue;
        }
        let code = code_of(&std::fs::read_to_string(f).unwrap());
        let used: Vec<String> = rooms_used(&code)
            .into_iter()
            .filter(|u| *u != room)
            .collect();
        g.entry(room).or_default().extend(used);
    }
    g
}

/// A circle in `g`, if there is one (depth-first search).
fn find_cycle(g: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|p| p == n) {
            let mut c = path[i..].to_vec();
            c.push(n.to_string());
            return Some(c);
        }
        if done.contains(n) {
            return None;
        }
        path.push(n.to_string());
        for m in g.get(n).into_iter().flatten() {
            if let Some(c) = visit(m, g, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(n.to_string());
        None
    }
    let mut done = BTreeSet::new();
    for n in g.keys() {
        if let Some(c) = visit(n, g, &mut vec![], &mut done) {
            return Some(c);
        }
    }
    None
}

#[test]
fn no_import_circle_inside_the_core_or_between_the_rooms() {
    let g = core_graph();
    assert!(g.contains_key("event") && g.contains_key("stream"), "{g:?}");
    assert_eq!(find_cycle(&g), None, "core rooms: {g:?}");
    assert!(
        g["results"].is_empty(),
        "the results are plain data: {:?}",
        g["results"]
    );
    let root: BTreeMap<String, BTreeSet<String>> = ROOT_RULES
        .iter()
        .map(|(r, a)| (r.to_string(), a.iter().map(|s| s.to_string()).collect()))
        .collect();
    assert_eq!(find_cycle(&root), None, "the table itself has a circle");
    // The search can fail: a circle is found when there is one.
    let mut bad = g.clone();
    bad.entry("results".into())
        .or_default()
        .insert("stream".into());
    assert!(find_cycle(&bad).is_some());
}

/// Paths and function names ARCHITECTURE.md allows to be long: lines of its
/// "Long functions and files" section of the form "- `PATH` …" or "- `PATH` `fn NAME` …".
fn allowed_long() -> (BTreeSet<String>, BTreeSet<(String, String)>) {
    let text = std::fs::read_to_string(Path::new(ROOT).join("ARCHITECTURE.md")).unwrap();
    let section = text
        .split("## Long functions and files")
        .nth(1)
        .expect("ARCHITECTURE.md has a `## Long functions and files` section");
    let section = section.split("\n## ").next().unwrap_or("");
    let (mut files, mut fns) = (BTreeSet::new(), BTreeSet::new());
    for l in section.lines().filter(|l| l.starts_with("- `")) {
        let ticks: Vec<&str> = l.split('`').collect();
        let path = ticks[1].to_string();
        match ticks.get(3).and_then(|t| t.strip_prefix("fn ")) {
            Some(name) => fns.insert((path, name.to_string())),
            None => files.insert(path),
        };
    }
    (files, fns)
}

/// (name, first line, lines) of every function with a body in `text`.
fn functions(text: &str) -> Vec<(String, usize, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = vec![];
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim_start();
        let indent = &l[..l.len() - t.len()];
        // Every kind of function: `pub(…) const async unsafe extern "C" fn`, and a closure
        // bound to a name whose body is a block (`let name = move |…| {`).
        let mut t = t;
        while let Some(rest) = [
            "pub(crate) ",
            "pub(super) ",
            "pub ",
            "const ",
            "async ",
            "unsafe ",
            "extern \"C\" ",
        ]
        .iter()
        .find_map(|p| t.strip_prefix(p))
        {
            t = rest;
        }
        let ident = |s: &str| -> String {
            s.chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect()
        };
        let name = if let Some(rest) = t.strip_prefix("fn ") {
            ident(rest)
        } else if let Some(rest) = t.strip_prefix("let ").filter(|r| {
            let r = r.trim_end();
            r.ends_with('{') && (r.contains("= |") || r.contains("= move |"))
        }) {
            format!(
                "closure {}",
                ident(rest.strip_prefix("mut ").unwrap_or(rest))
            )
        } else {
            continue;
        };
        let Some(open) =
            (i..lines.len()).find(|&j| lines[j].contains('{') || lines[j].ends_with(';'))
        else {
            continue;
        };
        if !lines[open].contains('{') {
            continue; // a declaration without a body
        }
        let (close, close_stmt) = (format!("{indent}}}"), format!("{indent}}};"));
        let end = (open..lines.len())
            .find(|&j| {
                lines[j] == close
                    || lines[j] == close_stmt
                    || (j == open && lines[j].trim_end().ends_with('}'))
            })
            .unwrap_or(lines.len() - 1);
        out.push((name, i + 1, end - i + 1));
    }
    out
}

#[test]
fn no_file_over_600_lines_and_no_function_over_100_except_those_explained() {
    let (ok_files, ok_fns) = allowed_long();
    let mut files = vec![];
    rust_files(&Path::new(ROOT).join("src"), &mut files);
    rust_files(&Path::new(ROOT).join("crates/roadlog-core/src"), &mut files);
    rust_files(&Path::new(ROOT).join("crates/roadlog-mcap/src"), &mut files);
    let mut broken = vec![];
    let mut used_exceptions = BTreeSet::new();
    for f in &files {
        let rel = f.strip_prefix(ROOT).unwrap().display().to_string();
        let text = std::fs::read_to_string(f).unwrap();
        let n = text.lines().count();
        if n > MAX_FILE_LINES {
            if ok_files.contains(&rel) {
                used_exceptions.insert(rel.clone());
            } else {
                broken.push(format!("{rel}: {n} lines"));
            }
        }
        for (name, line, len) in functions(&text) {
            if len <= MAX_FN_LINES {
                continue;
            }
            if ok_fns.contains(&(rel.clone(), name.clone())) {
                used_exceptions.insert(format!("{rel} {name}"));
            } else {
                broken.push(format!("{rel}:{line}: fn {name} is {len} lines"));
            }
        }
    }
    // The tests keep the src's file size (their long test functions tell one scenario).
    let mut tests = vec![];
    rust_files(&Path::new(ROOT).join("tests"), &mut tests);
    for f in &tests {
        let n = std::fs::read_to_string(f).unwrap().lines().count();
        if n > MAX_FILE_LINES {
            let rel = f.strip_prefix(ROOT).unwrap().display().to_string();
            broken.push(format!("{rel}: {n} lines (a test file: split it by topic)"));
        }
    }
    assert!(broken.is_empty(), "{}", broken.join("\n"));
    // Every exception still applies (a stale one would hide the next long function).
    let listed = ok_files.len() + ok_fns.len();
    assert_eq!(
        used_exceptions.len(),
        listed,
        "ARCHITECTURE.md lists exceptions that are no longer long: {ok_files:?} {ok_fns:?} vs {used_exceptions:?}"
    );
}

#[test]
fn the_function_scanner_measures_what_it_should() {
    let text = "fn a() {\n    x;\n}\n\npub fn b(\n    y: u8,\n) -> u8 {\n    if y > 0 {\n        1\n    } else {\n        2\n    }\n}\nfn c();\nfn d() { 1 }\n\
                impl X {\n    pub(crate) async fn e(&self) {\n        x;\n    }\n}\n\
                fn f() {\n    let g = move |y: u8| {\n        y;\n        y;\n    };\n}\n";
    let f = functions(text);
    assert_eq!(
        f,
        vec![
            ("a".to_string(), 1, 3),
            ("b".to_string(), 5, 9),
            ("d".to_string(), 15, 1),
            ("e".to_string(), 17, 3),
            ("f".to_string(), 21, 6),
            ("closure g".to_string(), 22, 4)
        ]
    );
    assert_eq!(
        rooms_used(&code_of(
            "use crate::core::x; // crate::sinks\nlet u = \"ws://a\"; crate::os::f();"
        )),
        ["core", "os"].into_iter().map(String::from).collect()
    );
}

/// `cargo tree` of the core (normal dependencies), one crate name per line.
fn core_tree(depth: Option<u32>) -> Vec<String> {
    package_tree("roadlog-core", depth)
}

fn package_tree(package: &str, depth: Option<u32>) -> Vec<String> {
    let mut cmd = std::process::Command::new(env!("CARGO"));
    cmd.current_dir(ROOT).args([
        "tree",
        "--offline",
        "-p",
        package,
        "-e",
        "normal",
        "--prefix",
        "none",
        "--format",
        "{p}",
    ]);
    if let Some(d) = depth {
        cmd.args(["--depth", &d.to_string()]);
    }
    let out = cmd.output().expect("cargo tree runs");
    crate::common::assert_success(&out);
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_string)
        .collect()
}

/// `package`'s whole dependency tree (normal edges) holds it and none of `banned`.
fn assert_tree_free_of(package: &str, banned: &[&str]) {
    let all = package_tree(package, None);
    assert!(all.iter().any(|c| c == package), "{all:?}");
    for b in banned {
        assert!(
            !all.iter().any(|c| c == b),
            "{package} pulls in {b}: {all:?}"
        );
    }
}

#[test]
fn the_core_depends_on_no_io_crate_and_architecture_md_lists_its_dependencies() {
    assert_tree_free_of(
        "roadlog-core",
        &[
            "tokio",
            "mio",
            "serialport",
            "socketcan",
            "tracing-subscriber",
            "tempfile",
            "walkdir",
            "notify",
            "tokio-tungstenite",
            "getrandom",
            "foxglove",
            "mcap",
            "tracing",
            "parking_lot",
        ],
    );
    let page = std::fs::read_to_string(Path::new(ROOT).join("ARCHITECTURE.md")).unwrap();
    let direct: Vec<String> = core_tree(Some(1))
        .into_iter()
        .filter(|c| c != "roadlog-core")
        .collect();
    assert!(direct.len() >= 8, "{direct:?}");
    for c in &direct {
        assert!(
            page.contains(&format!("`{c}`")),
            "ARCHITECTURE.md does not list the core's dependency `{c}`"
        );
    }
}

/// The MCAP reader crate is what the `mcap` fuzz target builds with sanitizers: it must stay
/// free of the daemon's and the fleet's crates (the whole root package took 30 min 49 s of
/// CI to build that way), and the fuzz crate must not depend on the root package.
#[test]
fn the_mcap_reader_crate_and_the_fuzz_targets_stay_light() {
    assert_tree_free_of(
        "roadlog-mcap",
        &[
            "roadlog",
            "tokio",
            "arrow",
            "parquet",
            "object_store",
            "rumqttc",
            "tokio-tungstenite",
            "plotters",
            "serialport",
            "socketcan",
        ],
    );
    let fuzz = std::fs::read_to_string(Path::new(ROOT).join("fuzz/Cargo.toml")).unwrap();
    let deps = fuzz
        .split("[dependencies]")
        .nth(1)
        .and_then(|d| d.split("\n[").next())
        .unwrap_or_default();
    assert!(
        !deps
            .lines()
            .any(|l| l.trim_start().starts_with("roadlog ")
                || l.trim_start().starts_with("roadlog=")),
        "fuzz/Cargo.toml depends on the root package: {deps}"
    );
    assert!(deps.contains("roadlog-mcap"), "{deps}");
}

/// The test map of ARCHITECTURE.md names every test file and every harness module, so a
/// newcomer finds where a behaviour is pinned.
#[test]
fn the_test_map_names_every_test_module() {
    let doc = std::fs::read_to_string(Path::new(ROOT).join("ARCHITECTURE.md")).unwrap();
    let section = doc
        .split("## Tests, fixtures, fuzzing")
        .nth(1)
        .and_then(|s| s.split("\n## ").next())
        .expect("ARCHITECTURE.md has its Tests section");
    let mut files = vec![];
    rust_files(&Path::new(ROOT).join("tests"), &mut files);
    let missing: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let name = f.file_name()?.to_str()?;
            let known = name == "main.rs" && f.parent()?.parent()? == Path::new(ROOT).join("tests");
            (!known && !section.contains(name)).then(|| f.display().to_string())
        })
        .collect();
    assert!(
        missing.is_empty(),
        "not in ARCHITECTURE.md's test map: {missing:?}"
    );
}
