//! No two modules of one crate import each other, directly or around a longer loop: the check
//! `cargo modules dependencies --acyclic` makes, on the sources, without its rust-analyzer
//! build. Every `crate::`, `super::` and `self::` path outside test code is an edge from the
//! module it is written in to the module it names, lifted to the two siblings under their
//! common parent (a module naming its own parent or child is not a cycle between siblings).
//! Paths through another crate's re-export name the root here and count as no edge.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

type ModulePath = Vec<String>;

#[derive(Debug, Clone, PartialEq)]
enum Token {
    Ident(String),
    /// `::`
    PathSep,
    Punct(char),
}

/// The tokens of a Rust file with their lines: comments, strings, chars and lifetimes dropped.
fn tokens(source: &str) -> Vec<(Token, usize)> {
    let chars: Vec<char> = source.chars().collect();
    let mut out = Vec::new();
    let mut line = 1;
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let next = chars.get(i + 1).copied();
        match c {
            '\n' => {
                line += 1;
                i += 1;
            }
            c if c.is_whitespace() => i += 1,
            '/' if next == Some('/') => {
                while i < chars.len() && chars[i] != '\n' {
                    i += 1;
                }
            }
            '/' if next == Some('*') => {
                let mut depth = 0;
                while i < chars.len() {
                    if chars[i] == '/' && chars.get(i + 1) == Some(&'*') {
                        depth += 1;
                        i += 2;
                    } else if chars[i] == '*' && chars.get(i + 1) == Some(&'/') {
                        depth -= 1;
                        i += 2;
                        if depth == 0 {
                            break;
                        }
                    } else {
                        if chars[i] == '\n' {
                            line += 1;
                        }
                        i += 1;
                    }
                }
            }
            '"' => i = skip_string(&chars, i + 1, &mut line),
            'r' | 'b' if is_raw_string(&chars, i) => {
                let mut j = i + 1;
                if chars[i] == 'b' {
                    j += 1;
                }
                let mut hashes = 0;
                while chars[j] == '#' {
                    hashes += 1;
                    j += 1;
                }
                j += 1; // the opening quote
                loop {
                    if j >= chars.len() {
                        break;
                    }
                    if chars[j] == '\n' {
                        line += 1;
                    }
                    if chars[j] == '"' && (1..=hashes).all(|k| chars.get(j + k) == Some(&'#')) {
                        j += 1 + hashes;
                        break;
                    }
                    j += 1;
                }
                i = j;
            }
            'b' if next == Some('"') => i = skip_string(&chars, i + 2, &mut line),
            '\'' => {
                // A char literal ('x', '\n', '\u{1F600}') or a lifetime ('a).
                if next == Some('\\') {
                    let mut j = i + 2;
                    while j < chars.len() && chars[j] != '\'' {
                        j += 1;
                    }
                    i = j + 1;
                } else if chars.get(i + 2) == Some(&'\'') {
                    i += 3;
                } else {
                    i += 1;
                    while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                        i += 1;
                    }
                }
            }
            c if c.is_alphabetic() || c == '_' => {
                let start = i;
                while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                    i += 1;
                }
                out.push((Token::Ident(chars[start..i].iter().collect()), line));
            }
            ':' if next == Some(':') => {
                out.push((Token::PathSep, line));
                i += 2;
            }
            c => {
                out.push((Token::Punct(c), line));
                i += 1;
            }
        }
    }
    out
}

fn is_raw_string(chars: &[char], i: usize) -> bool {
    let mut j = i + 1;
    if chars[i] == 'b' {
        if chars.get(j) != Some(&'r') {
            return false;
        }
        j += 1;
    }
    while chars.get(j) == Some(&'#') {
        j += 1;
    }
    // An identifier such as `r` or `br` alone is not a string.
    chars.get(j) == Some(&'"')
        && (i == 0 || !(chars[i - 1].is_alphanumeric() || chars[i - 1] == '_'))
}

/// Past the closing quote of a string whose body starts at `i`.
fn skip_string(chars: &[char], mut i: usize, line: &mut usize) -> usize {
    while i < chars.len() {
        match chars[i] {
            '\\' => i += 2,
            '"' => return i + 1,
            '\n' => {
                *line += 1;
                i += 1;
            }
            _ => i += 1,
        }
    }
    i
}

/// One path written in a module: its first segment (`crate`, `super` or `self`) and on.
struct Reference {
    segments: Vec<String>,
    line: usize,
}

/// What one file holds: its child modules declared `mod x;`, and the paths it names.
#[derive(Default)]
struct FileItems {
    children: Vec<String>,
    references: Vec<Reference>,
}

fn is_ident(token: Option<&(Token, usize)>, name: &str) -> bool {
    matches!(token, Some((Token::Ident(n), _)) if n == name)
}

/// Index past the item starting at `i`: to its `;`, or past the braces of its body.
fn skip_item(tokens: &[(Token, usize)], mut i: usize) -> usize {
    let mut depth = 0usize;
    while i < tokens.len() {
        match tokens[i].0 {
            Token::Punct('{') => depth += 1,
            Token::Punct('}') => {
                depth = depth.saturating_sub(1);
                if depth == 0 {
                    return i + 1;
                }
            }
            Token::Punct(';') if depth == 0 => return i + 1,
            _ => {}
        }
        i += 1;
    }
    i
}

/// The paths of a use tree starting at `i` (after `prefix::`), and the index past it.
fn use_tree(
    tokens: &[(Token, usize)],
    mut i: usize,
    prefix: &[String],
) -> (Vec<Vec<String>>, usize) {
    let mut path = prefix.to_vec();
    loop {
        match tokens.get(i).map(|t| &t.0) {
            Some(Token::Ident(name)) => {
                path.push(name.clone());
                i += 1;
                if tokens.get(i).map(|t| &t.0) == Some(&Token::PathSep) {
                    i += 1;
                    continue;
                }
                return (vec![path], i);
            }
            Some(Token::Punct('{')) => {
                i += 1;
                let mut all = Vec::new();
                while let Some((token, _)) = tokens.get(i) {
                    match token {
                        Token::Punct('}') => return (all, i + 1),
                        Token::Punct(',') => i += 1,
                        _ => {
                            let (paths, next) = use_tree(tokens, i, &path);
                            all.extend(paths);
                            // Skip `as name` and anything else up to the next item.
                            i = next;
                            while let Some((t, _)) = tokens.get(i) {
                                if matches!(t, Token::Punct(',') | Token::Punct('}')) {
                                    break;
                                }
                                i += 1;
                            }
                        }
                    }
                }
                return (all, i);
            }
            _ => return (vec![path], i),
        }
    }
}

fn file_items(source: &str) -> FileItems {
    let tokens = tokens(source);
    let mut items = FileItems::default();
    let mut i = 0;
    while i < tokens.len() {
        // `#[cfg(test)]` (or `#[cfg(all(test, ...))]`): the next item is test code.
        if tokens[i].0 == Token::Punct('#')
            && tokens.get(i + 1).map(|t| &t.0) == Some(&Token::Punct('['))
        {
            let mut j = i + 2;
            let mut depth = 1;
            let mut words = Vec::new();
            while j < tokens.len() && depth > 0 {
                match &tokens[j].0 {
                    Token::Punct('[') => depth += 1,
                    Token::Punct(']') => depth -= 1,
                    Token::Ident(w) => words.push(w.clone()),
                    _ => {}
                }
                j += 1;
            }
            if words.first().map(String::as_str) == Some("cfg")
                && words.iter().any(|w| w == "test")
                && !words.iter().any(|w| w == "not")
            {
                // Past any further attributes, then past the item.
                while tokens.get(j).map(|t| &t.0) == Some(&Token::Punct('#')) {
                    j = skip_attribute(&tokens, j);
                }
                i = skip_item(&tokens, j);
            } else {
                i = j;
            }
            continue;
        }
        if is_ident(tokens.get(i), "mod")
            && let (Some((Token::Ident(name), _)), Some((Token::Punct(';'), _))) =
                (tokens.get(i + 1), tokens.get(i + 2))
        {
            items.children.push(name.clone());
            i += 3;
            continue;
        }
        if let Token::Ident(first) = &tokens[i].0 {
            let starts_path = matches!(first.as_str(), "crate" | "super" | "self")
                && tokens.get(i + 1).map(|t| &t.0) == Some(&Token::PathSep)
                // `foo::crate` cannot be, but `x.self` is no path: only at a path's start.
                && !matches!(tokens.get(i.wrapping_sub(1)).map(|t| &t.0), Some(Token::PathSep));
            if starts_path {
                let line = tokens[i].1;
                let (paths, next) = use_tree(&tokens, i, &[]);
                for segments in paths {
                    items.references.push(Reference { segments, line });
                }
                i = next.max(i + 1);
                continue;
            }
        }
        i += 1;
    }
    items
}

fn skip_attribute(tokens: &[(Token, usize)], i: usize) -> usize {
    let mut j = i + 2;
    let mut depth = 1;
    while j < tokens.len() && depth > 0 {
        match tokens[j].0 {
            Token::Punct('[') => depth += 1,
            Token::Punct(']') => depth -= 1,
            _ => {}
        }
        j += 1;
    }
    j
}

/// Every module of the crate rooted at `root_file`, with what its file holds.
fn crate_modules(root_file: &Path) -> BTreeMap<ModulePath, (PathBuf, FileItems)> {
    let mut modules = BTreeMap::new();
    let mut pending = vec![(Vec::new(), root_file.to_path_buf())];
    while let Some((path, file)) = pending.pop() {
        let source =
            fs::read_to_string(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let items = file_items(&source);
        let owns_directory = matches!(
            file.file_name().and_then(|n| n.to_str()),
            Some("mod.rs" | "lib.rs" | "main.rs")
        );
        let directory = if owns_directory {
            file.parent().expect("a file has a parent").to_path_buf()
        } else {
            file.with_extension("")
        };
        for child in &items.children {
            let flat = directory.join(format!("{child}.rs"));
            let nested = directory.join(child).join("mod.rs");
            let child_file = if flat.exists() { flat } else { nested };
            assert!(
                child_file.exists(),
                "module {child} of {} has no file",
                file.display()
            );
            let mut child_path = path.clone();
            child_path.push(child.clone());
            pending.push((child_path, child_file));
        }
        modules.insert(path, (file, items));
    }
    modules
}

/// The module a path written in `from` names: the longest known module prefix.
fn target(
    modules: &BTreeMap<ModulePath, (PathBuf, FileItems)>,
    from: &ModulePath,
    segments: &[String],
) -> Option<ModulePath> {
    let mut base = from.clone();
    let mut rest = segments;
    match rest.first().map(String::as_str) {
        Some("crate") => {
            base.clear();
            rest = &rest[1..];
        }
        Some("self") => rest = &rest[1..],
        Some("super") => {
            while rest.first().map(String::as_str) == Some("super") {
                base.pop()?;
                rest = &rest[1..];
            }
        }
        _ => return None,
    }
    let mut found = base.clone();
    let mut candidate = base;
    for segment in rest {
        candidate.push(segment.clone());
        if modules.contains_key(&candidate) {
            found = candidate.clone();
        } else {
            break;
        }
    }
    Some(found)
}

/// The cycles among sibling modules, each as its modules and one reference per edge.
fn cycles(root_file: &Path) -> Vec<String> {
    let modules = crate_modules(root_file);
    // (parent, from child, to child) -> an example "file:line".
    let mut edges: BTreeMap<(ModulePath, String, String), String> = BTreeMap::new();
    for (from, (file, items)) in &modules {
        for reference in &items.references {
            let Some(to) = target(&modules, from, &reference.segments) else {
                continue;
            };
            let common = from.iter().zip(&to).take_while(|(a, b)| a == b).count();
            if from.len() > common && to.len() > common {
                edges
                    .entry((
                        from[..common].to_vec(),
                        from[common].clone(),
                        to[common].clone(),
                    ))
                    .or_insert_with(|| format!("{}:{}", file.display(), reference.line));
            }
        }
    }
    let mut found = Vec::new();
    let parents: BTreeSet<&ModulePath> = edges.keys().map(|(p, _, _)| p).collect();
    for parent in parents {
        let graph: BTreeMap<&str, Vec<&str>> = edges.keys().filter(|(p, _, _)| p == parent).fold(
            BTreeMap::new(),
            |mut g, (_, a, b)| {
                g.entry(a.as_str())
                    .or_insert_with(Vec::new)
                    .push(b.as_str());
                g
            },
        );
        // A cycle is a path back to where it started: depth-first from each node.
        let mut reported = BTreeSet::new();
        for &start in graph.keys() {
            let mut stack = vec![(start, vec![start])];
            while let Some((node, trail)) = stack.pop() {
                for &next in graph.get(node).map(Vec::as_slice).unwrap_or_default() {
                    if next == start {
                        let mut members: Vec<&str> = trail.clone();
                        members.sort_unstable();
                        if reported.insert(members) {
                            let mut loop_ = trail.clone();
                            loop_.push(start);
                            let steps: Vec<String> = loop_
                                .windows(2)
                                .map(|w| {
                                    let at = &edges
                                        [&(parent.clone(), w[0].to_string(), w[1].to_string())];
                                    format!("{} -> {} ({at})", w[0], w[1])
                                })
                                .collect();
                            let place = match parent.is_empty() {
                                true => "the crate root".to_string(),
                                false => format!("crate::{}", parent.join("::")),
                            };
                            found.push(format!("in {place}: {}", steps.join(", ")));
                        }
                    } else if !trail.contains(&next) {
                        let mut longer = trail.clone();
                        longer.push(next);
                        stack.push((next, longer));
                    }
                }
            }
        }
    }
    found
}

/// The repository: two levels above this crate. A test of the smallest crate, as the
/// documents' link check is: it reads only files.
fn repository() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("the repository")
}

#[test]
fn no_two_modules_of_a_crate_import_each_other() {
    let roots = [
        "crates/core/src/lib.rs",
        "crates/mavlink/src/lib.rs",
        "crates/sim/src/lib.rs",
        "src/lib.rs",
        "src/main.rs",
    ];
    let mut all = Vec::new();
    for root in roots {
        let root = repository().join(root);
        assert!(
            crate_modules(&root).len() > 1,
            "{} declares modules",
            root.display()
        );
        all.extend(
            cycles(&root)
                .into_iter()
                .map(|c| format!("{}: {c}", root.display())),
        );
    }
    assert!(all.is_empty(), "module cycles:\n{}", all.join("\n"));
}

/// The check itself finds what it is for, on sources written to show it.
#[test]
fn the_check_finds_a_cycle_through_use_trees_and_super() {
    let dir = std::env::temp_dir().join(format!("sarpilot-module-cycles-{}", std::process::id()));
    fs::create_dir_all(dir.join("b")).expect("temporary directory");
    let write = |name: &str, text: &str| fs::write(dir.join(name), text).expect("write");
    write("lib.rs", "mod a;\nmod b;\nmod c;\n");
    write(
        "a.rs",
        "use crate::{b::{self, Thing as _}, c};\n// use crate::c::Nothing;\n",
    );
    write("b/mod.rs", "mod inner;\npub struct Thing;\n");
    write(
        "b/inner.rs",
        "fn f() { let _ = \"crate::c::no\"; super::super::c::g(); }\n",
    );
    write(
        "c.rs",
        "pub fn g() {}\n#[cfg(test)]\nmod tests { use crate::a::X; }\nfn h() { crate::a::f(); }\n",
    );
    let found = cycles(&dir.join("lib.rs"));
    fs::remove_dir_all(&dir).ok();
    // a -> b, a -> c, b -> c (from b::inner), c -> a: the loops a-c and a-b-c.
    assert_eq!(found.len(), 2, "{found:#?}");
    assert!(
        found
            .iter()
            .any(|c| c.contains("a -> c") && c.contains("c -> a")),
        "{found:#?}"
    );
    assert!(
        found
            .iter()
            .any(|c| c.contains("b -> c") && c.contains("inner.rs")),
        "{found:#?}"
    );
}
