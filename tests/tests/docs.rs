//! What the docs tell a reader to type exists: every `seamap …` and `seamap-server …`
//! command line a page shows names subcommands and flags the binary's own `--help` lists,
//! and every configuration key a page names (`storage.fsync`) is one `seamap-server
//! --help` documents. A renamed flag or key then fails here, not in a reader's terminal.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use seamap_tests::workspace_binary;

/// The pages a reader follows.
fn pages() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut pages = vec![
        root.join("README.md"),
        root.join("ARCHITECTURE.md"),
        root.join("deploy/README.md"),
    ];
    for entry in std::fs::read_dir(root.join("docs")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "md") {
            pages.push(path);
        }
    }
    pages
}

/// The pieces of a page that may be typed: lines of code blocks, and inline code spans.
fn snippets(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut in_block = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            in_block = !in_block;
        } else if in_block {
            out.push(line.to_owned());
        } else {
            out.extend(line.split('`').skip(1).step_by(2).map(str::to_owned));
        }
    }
    out
}

/// Each page's name and each snippet of it.
fn each_snippet(mut f: impl FnMut(&str, &str)) {
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        let name = page.file_name().unwrap().to_string_lossy().into_owned();
        for snippet in snippets(&text) {
            f(&name, &snippet);
        }
    }
}

/// `--help` of a binary's subcommand path, or `None` where there is no such subcommand.
struct Helps(HashMap<(String, Vec<String>), Option<String>>);

impl Helps {
    fn get(&mut self, binary: &str, path: &[String]) -> Option<String> {
        self.0
            .entry((binary.to_owned(), path.to_vec()))
            .or_insert_with(|| {
                let out = Command::new(workspace_binary(binary))
                    .args(path)
                    .arg("--help")
                    .output()
                    .expect("the binary runs");
                out.status
                    .success()
                    .then(|| String::from_utf8_lossy(&out.stdout).into_owned())
            })
            .clone()
    }
}

/// Whether `help` lists `flag` as a word of its own.
fn lists(help: &str, flag: &str) -> bool {
    help.split(|c: char| c.is_whitespace() || matches!(c, ',' | '=' | '[' | ']' | '<' | '>'))
        .any(|w| w == flag)
}

/// The binary a token starts (`seamap`, `target/release/seamap-server`, the package name
/// of `cargo run -p seamap-client --`), if it starts one.
fn binary_of(token: &str) -> Option<&'static str> {
    let name = token.rsplit('/').next().unwrap_or(token);
    match name {
        "seamap" | "seamap-client" => Some("seamap"),
        "seamap-server" => Some("seamap-server"),
        _ => None,
    }
}

/// One command of a snippet: where a binary's name is followed by its arguments.
fn commands(snippet: &str) -> Vec<(&'static str, Vec<String>)> {
    let mut out = Vec::new();
    for segment in snippet
        .split(['|', ';', '#', '(', ')'])
        .flat_map(|s| s.split("&&"))
    {
        let tokens: Vec<&str> = segment.split_whitespace().collect();
        for (i, token) in tokens.iter().enumerate() {
            let Some(binary) = binary_of(token) else { continue };
            let package = i > 0 && tokens[i - 1] == "-p";
            // A command starts its segment (after `VAR=value` assignments); elsewhere
            // the name is an argument or a word (`docker build -t seamap .`).
            let starts = tokens[..i].iter().all(|t| t.contains('=') || *t == "$");
            if !(package || starts) {
                continue;
            }
            let mut args = &tokens[i + 1..];
            if package {
                // `cargo run -p seamap-server -- ARGS`; `cargo build -p seamap-server` runs nothing.
                match args.first() {
                    Some(&"--") => args = &args[1..],
                    _ => continue,
                }
            }
            out.push((binary, args.iter().map(|a| (*a).to_owned()).collect()));
            break;
        }
    }
    out
}

#[test]
fn the_docs_command_lines_use_real_subcommands_and_flags() {
    let mut helps = Helps(HashMap::new());
    let mut problems = Vec::new();
    let mut checked = 0;
    each_snippet(|name, snippet| {
        for (binary, args) in commands(snippet) {
            // The subcommand path: leading words while the binary knows them.
            let mut path: Vec<String> = Vec::new();
            for word in args.iter().take_while(|a| !a.starts_with('-')) {
                let mut longer = path.clone();
                longer.push(word.clone());
                if helps.get(binary, &longer).is_some() {
                    path = longer;
                } else {
                    break;
                }
            }
            let help = helps.get(binary, &path).expect("the top level has a help");
            let first_word = args.first().filter(|a| !a.starts_with('-'));
            if binary == "seamap"
                && path.is_empty()
                && let Some(word) = first_word
            {
                problems.push(format!("{name}: `{snippet}`: `seamap {word}` is no subcommand"));
            }
            for arg in &args {
                let Some(flag) = arg.strip_prefix("--").map(|f| f.split('=').next().unwrap()) else {
                    continue;
                };
                if flag.is_empty() || !flag.chars().all(|c| c.is_ascii_alphanumeric() || c == '-') {
                    continue;
                }
                let flag = format!("--{flag}");
                checked += 1;
                if !lists(&help, &flag) {
                    problems.push(format!(
                        "{name}: `{snippet}`: `{binary} {}` has no {flag}",
                        path.join(" ")
                    ));
                }
            }
        }
    });
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    assert!(checked >= 40, "only {checked} flags found in the docs");
}

/// The configuration file's sections.
const SECTIONS: &[&str] = &[
    "grpc",
    "http",
    "foxglove",
    "zenoh",
    "ingest",
    "limits",
    "onnx",
    "planner",
    "correction",
    "storage",
    "auth",
    "tls",
];

#[test]
fn the_docs_configuration_keys_are_keys_of_the_server() {
    let help = Helps(HashMap::new()).get("seamap-server", &[]).unwrap();
    let keys: Vec<&str> = help
        .lines()
        .filter(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|k| k.contains('.'))
        .collect();
    let mut problems = Vec::new();
    let mut checked = 0;
    each_snippet(|name, snippet| {
        // `storage.fsync`, `zenoh.mode = "peer"`: a dotted word whose first part is a
        // section.
        let Some(word) = snippet.split_whitespace().next() else {
            return;
        };
        let Some((section, rest)) = word.split_once('.') else {
            return;
        };
        // Not a file (`tls.rs`, `storage.proto`) or a protocol's name
        // (`foxglove.websocket.v1`).
        let file = ["rs", "proto", "toml", "md", "json", "py", "yaml"].contains(&rest);
        if !SECTIONS.contains(&section)
            || rest.is_empty()
            || file
            || !rest
                .chars()
                .all(|c| c.is_ascii_lowercase() || c == '_' || c == '.')
        {
            return;
        }
        checked += 1;
        // A key, or a table holding keys (`zenoh.auth`).
        if !keys
            .iter()
            .any(|k| *k == word || k.starts_with(&format!("{word}.")))
        {
            problems.push(format!("{name}: `{snippet}`: {word} is no configuration key"));
        }
    });
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    assert!(checked >= 20, "only {checked} keys found in the docs");
}
