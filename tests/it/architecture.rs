//! The house rules of ARCHITECTURE.md, checked on the source text:
//! * each room of the root package uses only the rooms its row of the table allows, and no
//!   command uses another command;
//! * ARCHITECTURE.md's two room tables say what the code does (each listed use is real);
//! * every command file is at most 250 lines;
//! * no import circle between the rooms of the core crate;
//! * no source file over 600 lines and no function over 100 lines, except those
//!   ARCHITECTURE.md names (with the reason) under "Long functions and files".
//!
//! A reference is any `crate::ROOM` (or `roadlog_core::`) outside comments; `super::` stays
//! inside a room by construction. The crates' dependency rules are in `architecture_deps`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Room → the rooms it may use and must not use, read from the table under "In the root
/// package" in ARCHITECTURE.md (`all of the above`: every room in a row above; a note in
/// parentheses is the reason, not a room). `core` is the `roadlog-core` crate, re-exported as
/// `roadlog::core`.
fn root_rules() -> Vec<(String, BTreeSet<String>, BTreeSet<String>)> {
    let md = std::fs::read_to_string(Path::new(ROOT).join("ARCHITECTURE.md")).unwrap();
    let table = md
        .split("### In the root package")
        .nth(1)
        .and_then(|s| s.split("\n###").next())
        .expect("ARCHITECTURE.md: the section `### In the root package`");
    let names = |cell: &str, above: &[String]| -> BTreeSet<String> {
        if cell.trim() == "all of the above" {
            return above.iter().cloned().collect();
        }
        let mut s = String::new();
        let mut depth = 0;
        for c in cell.chars() {
            match c {
                '(' => depth += 1,
                ')' => depth -= 1,
                _ if depth == 0 => s.push(c),
                _ => {}
            }
        }
        s.split(',')
            .map(|n| n.trim().trim_matches('`').to_string())
            .filter(|n| !n.is_empty() && n != "—")
            .collect()
    };
    let mut rows = vec![];
    let mut above: Vec<String> = vec!["core".into()];
    for line in table.lines().filter(|l| l.starts_with("| `")) {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let room = cells[1].trim_matches('`').to_string();
        let may = names(cells[3], &above);
        let must_not = if cells[4].trim() == "another command" {
            BTreeSet::new()
        } else {
            names(cells[4], &above)
        };
        above.push(room.clone());
        rows.push((room, may, must_not));
    }
    assert!(
        rows.len() > 5,
        "ARCHITECTURE.md: the room table was not found"
    );
    rows
}

const MAX_FILE_LINES: usize = 600;
const MAX_COMMAND_LINES: usize = 250;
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
    let rows = root_rules();
    let rules: BTreeMap<&str, &BTreeSet<String>> =
        rows.iter().map(|(r, may, _)| (r.as_str(), may)).collect();
    let commands: BTreeSet<String> = std::fs::read_dir(src.join("commands"))
        .unwrap()
        .map(|e| room_of(&src.join("commands"), &e.unwrap().path()))
        .filter(|c| c != "mod")
        .collect();
    let mut broken = vec![];
    let mut used_by: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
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
            if used == room || used == "VERSION" {
                continue;
            }
            used_by
                .entry(room.clone())
                .or_default()
                .insert(used.clone());
            if !allowed.contains(&used) {
                broken.push(format!("{}: {room} uses {used}", f.display()));
            }
        }
        // A command's own file (commands/X.rs) may not reach another command.
        if room == "commands" {
            let own = room_of(&src.join("commands"), f);
            for other in &commands {
                if *other == own || own == "mod" {
                    continue;
                }
                if code.contains(&format!("super::{other}::"))
                    || code.contains(&format!("crate::commands::{other}"))
                {
                    broken.push(format!(
                        "{}: command {own} uses command {other}",
                        f.display()
                    ));
                }
            }
        }
    }
    // The table says what the code does: every room it lists is used, and "must not use"
    // names every other room.
    let all: BTreeSet<String> = rows
        .iter()
        .map(|r| r.0.clone())
        .chain(["core".into()])
        .collect();
    for (room, may, must_not) in &rows {
        let used = used_by.get(room).cloned().unwrap_or_default();
        // `all of the above` is what a command may reach, not what each one does.
        for m in may.difference(&used).filter(|_| room != "commands") {
            broken.push(format!(
                "ARCHITECTURE.md: {room} may use {m}, but no file of it does"
            ));
        }
        if room != "commands" {
            let rest: BTreeSet<String> = all
                .iter()
                .filter(|r| *r != room && !may.contains(*r))
                .cloned()
                .collect();
            if &rest != must_not {
                broken.push(format!(
                    "ARCHITECTURE.md: {room}'s \"must not use\" should be {}",
                    rest.into_iter().collect::<Vec<_>>().join(", ")
                ));
            }
        }
    }
    assert!(broken.is_empty(), "{}", broken.join("\n"));
}

/// No file of `src/commands/` is over 250 lines: a command parses its arguments, calls
/// the library and prints; what it computes lives in a room below it.
#[test]
fn every_command_is_a_thin_shell() {
    let dir = Path::new(ROOT).join("src/commands");
    let mut files = vec![];
    rust_files(&dir, &mut files);
    let long: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let n = std::fs::read_to_string(f).unwrap().lines().count();
            (n > MAX_COMMAND_LINES).then(|| format!("{}: {n} lines", f.display()))
        })
        .collect();
    assert!(
        long.is_empty(),
        "command files over {MAX_COMMAND_LINES} lines (move the work into a room):\n{}",
        long.join("\n")
    );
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

/// The core's table in ARCHITECTURE.md ("In the core"): room → the rooms it uses
/// (`nothing` and `—`: none; `all of the above`: every room in a row above).
fn core_table() -> BTreeMap<String, BTreeSet<String>> {
    let md = std::fs::read_to_string(Path::new(ROOT).join("ARCHITECTURE.md")).unwrap();
    let table = md
        .split("### In the core")
        .nth(1)
        .and_then(|s| s.split("\n## ").next())
        .expect("ARCHITECTURE.md: the section `### In the core`");
    let mut out: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for line in table.lines().filter(|l| l.starts_with("| `")) {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let room = cells[1].trim_matches('`').to_string();
        let uses: BTreeSet<String> = match cells[3] {
            "all of the above" => out.keys().cloned().collect(),
            c => c
                .split(',')
                .map(|n| n.trim().trim_matches('`').to_string())
                .filter(|n| !n.is_empty() && n != "nothing" && n != "—")
                .collect(),
        };
        out.insert(room, uses);
    }
    out
}

#[test]
fn architecture_md_lists_each_core_room_with_what_it_uses() {
    let g = core_graph();
    let table = core_table();
    let mut broken = vec![];
    for (room, used) in &g {
        match table.get(room) {
            None => broken.push(format!(
                "core room `{room}` is not in ARCHITECTURE.md's table"
            )),
            Some(listed) if listed != used => broken.push(format!(
                "core room `{room}` uses {} but ARCHITECTURE.md says {}",
                used.iter().cloned().collect::<Vec<_>>().join(", "),
                listed.iter().cloned().collect::<Vec<_>>().join(", ")
            )),
            Some(_) => {}
        }
    }
    for room in table.keys().filter(|r| !g.contains_key(*r)) {
        broken.push(format!(
            "ARCHITECTURE.md lists core room `{room}`, which does not exist"
        ));
    }
    assert!(broken.is_empty(), "{}", broken.join("\n"));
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
    let root: BTreeMap<String, BTreeSet<String>> = root_rules()
        .into_iter()
        .map(|(r, may, _)| (r, may))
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

/// The module-level statics there are, and why each is one per process.
const STATICS: &[(&str, &str)] = &[
    // The allocator is the process's.
    ("src/main.rs", "ALLOC"),
    // The terminal is the process's: the log's writer must know whether the live line is
    // drawn (both in this file).
    ("src/runtime/live_print.rs", "LINE_DRAWN"),
];

/// No process-wide state couples two rooms: no `static` at a module's top level (a value
/// one room sets and another reads, like the reader's remote opener once was) but those of
/// `STATICS`. A `static` inside a function caches what that function alone computes.
#[test]
fn no_module_level_static_couples_rooms() {
    let mut files = vec![];
    for dir in ["src", "crates/roadlog-core/src", "crates/roadlog-mcap/src"] {
        rust_files(&Path::new(ROOT).join(dir), &mut files);
    }
    let mut found = vec![];
    for f in &files {
        let code = code_of(&std::fs::read_to_string(f).unwrap());
        for (i, l) in code.lines().enumerate() {
            let l = l
                .trim_start_matches("pub(crate) ")
                .trim_start_matches("pub ");
            let Some(rest) = l.strip_prefix("static ") else {
                continue;
            };
            let name: String = rest
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            let rel = f.strip_prefix(ROOT).unwrap().to_string_lossy().into_owned();
            if !STATICS.contains(&(rel.as_str(), name.as_str())) {
                found.push(format!("{rel}:{}: static {name}", i + 1));
            }
        }
    }
    assert!(found.is_empty(), "module-level statics: {found:?}");
}
