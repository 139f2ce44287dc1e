//! A config file's problems, each at its place: `FILE:LINE:COLUMN: what is wrong`. TOML
//! syntax, type and unknown-key errors are all collected in one pass (not only the first).

use super::Config;
use std::path::PathBuf;

/// One problem in a config file.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    pub line: usize,
    pub column: usize,
    pub message: String,
}

/// A config that could not be used: every problem, each with its position.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    pub file: PathBuf,
    pub problems: Vec<Problem>,
}

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, p) in self.problems.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(
                f,
                "{}:{}:{}: {}",
                self.file.display(),
                p.line,
                p.column,
                p.message
            )?;
        }
        Ok(())
    }
}

impl std::error::Error for ConfigError {}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map_or(before.len(), |i| before.len() - i - 1)
        + 1;
    (line, col)
}

/// Position of `key` inside `[section]` (or of the section header, or 1:1).
pub fn locate(text: &str, section: &str, key: &str) -> (usize, usize) {
    let mut in_section = section.is_empty();
    let mut section_pos = (1, 1);
    for (i, line) in text.lines().enumerate() {
        let t = line.trim_start();
        if t.starts_with('[') {
            in_section = t.trim_end().trim_start_matches('[').trim_end_matches(']') == section;
            if in_section {
                section_pos = (i + 1, 1);
            }
            continue;
        }
        if in_section
            && let Some(rest) = t.strip_prefix(key)
            && rest.trim_start().starts_with('=')
        {
            let col = line.len() - t.len() + 1;
            let vcol = line.find('=').map_or(col, |p| {
                p + 2 + line[p + 1..].len() - line[p + 1..].trim_start().len()
            });
            return (i + 1, vcol);
        }
    }
    section_pos
}

pub(super) fn toml_problem(text: &str, e: &toml::de::Error) -> Problem {
    let (line, column) = e.span().map_or((1, 1), |s| line_col(text, s.start));
    Problem {
        line,
        column,
        message: e.message().trim().to_string(),
    }
}

/// The top-level section each line belongs to ("" before the first header).
fn section_owners(lines: &[&str]) -> Vec<String> {
    let mut owner = Vec::with_capacity(lines.len());
    let mut current = String::new();
    for l in lines {
        let t = l.trim_start();
        if t.starts_with('[') {
            let name = t.trim_start_matches('[');
            current = name
                .split(['.', ']'])
                .next()
                .unwrap_or("")
                .trim()
                .to_string();
        }
        owner.push(current.clone());
    }
    owner
}

/// What of a config that does not deserialize can still be checked, so that its range, file
/// and device problems come in the same run as its type errors: the lines of `problems`
/// blanked, and every top-level section that then still fails (a required key was the wrong
/// one) left out. `None` when even that does not parse.
pub(super) fn usable_part(text: &str, problems: &[Problem]) -> Option<Config> {
    let lines: Vec<&str> = text.lines().collect();
    let owner = section_owners(&lines);
    let bad: std::collections::BTreeSet<usize> = problems.iter().map(|p| p.line).collect();
    // The text with the bad lines and the sections `keep` refuses blanked (lines stay put).
    let kept = |keep: &dyn Fn(&str) -> bool| -> String {
        let out: Vec<&str> = (lines.iter().zip(&owner).enumerate())
            .map(|(i, (l, o))| {
                if keep(o) && !bad.contains(&(i + 1)) {
                    *l
                } else {
                    ""
                }
            })
            .collect();
        out.join("\n")
    };
    if let Ok(c) = toml::from_str::<Config>(&kept(&|_| true)) {
        return Some(c);
    }
    let names: std::collections::BTreeSet<&str> = owner.iter().map(String::as_str).collect();
    let good: std::collections::BTreeSet<&str> = (names.into_iter())
        .filter(|n| toml::from_str::<Config>(&kept(&|o| o == *n)).is_ok())
        .collect();
    toml::from_str::<Config>(&kept(&|o| good.contains(o))).ok()
}

/// Every type and unknown-key error of a config that does not deserialize (serde stops at
/// the first): each top-level section is deserialized alone (the other lines blanked, so
/// line numbers stay), and within it the line of each error is blanked and the section tried
/// again. A "missing field" caused by blanking a key that was wrong is not reported twice,
/// and a blanked line that breaks the TOML itself (a multi-line value) ends that section.
pub(super) fn parse_problems(text: &str) -> Vec<Problem> {
    if let Err(e) = toml::from_str::<toml::Table>(text) {
        return vec![toml_problem(text, &e)]; // TOML syntax: one error, where it is
    }
    let lines: Vec<&str> = text.lines().collect();
    let owner = section_owners(&lines);
    let mut sections: Vec<&String> = owner.iter().collect();
    sections.dedup();
    let mut out: Vec<Problem> = vec![];
    let mut seen = std::collections::BTreeSet::new();
    for name in sections {
        if !seen.insert(name.clone()) {
            continue;
        }
        let mut masked: Vec<&str> = lines
            .iter()
            .zip(&owner)
            .map(|(l, o)| if o == name { *l } else { "" })
            .collect();
        let mut blanked_keys: Vec<String> = vec![];
        for _ in 0..lines.len() + 1 {
            let t = masked.join("\n");
            if toml::from_str::<toml::Table>(&t).is_err() {
                break;
            }
            let Err(e) = toml::from_str::<Config>(&t) else {
                break;
            };
            let p = toml_problem(&t, &e);
            if blanked_keys
                .iter()
                .any(|k| p.message.contains(&format!("missing field `{k}`")))
            {
                break;
            }
            let i = p.line - 1;
            let Some(line) = masked.get(i).copied() else {
                break;
            };
            let is_header = line.trim_start().starts_with('[');
            out.push(p);
            if line.trim().is_empty() || is_header {
                break;
            }
            blanked_keys.push(line.split('=').next().unwrap_or("").trim().to_string());
            masked[i] = "";
        }
    }
    out.sort_by_key(|p| (p.line, p.column));
    out.dedup();
    out
}
