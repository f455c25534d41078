//! The house: the import graph of `src/` has no circle, and no file uses a layer above
//! its own, against the layer order written in `src/lib.rs` (the line after
//! `Layers, lowest first`). Comments and `#[cfg(test)]` items are not read: a test may
//! use what it likes.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use crate::common::repo_path;

/// One source file: its path under `src/` (`model/forward.rs`) and its text.
struct Source {
    path: String,
    text: String,
}

/// The text without comments, string and char literals' contents, and `#[cfg(test)]`
/// items (the item after the attribute, up to its matching brace or its `;`).
fn code_of(text: &str) -> String {
    // pass 1: comments and literals out (a literal's content becomes spaces)
    let b = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        if c == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if c == b'/' && b.get(i + 1) == Some(&b'*') {
            i += 2;
            while i + 1 < b.len() && !(b[i] == b'*' && b[i + 1] == b'/') {
                i += 1;
            }
            i += 2;
        } else if c == b'"' {
            // a raw string r"…" or r#"…"#: find its end by the hashes
            let mut hashes = 0;
            let mut k = i;
            while k > 0 && b[k - 1] == b'#' {
                hashes += 1;
                k -= 1;
            }
            let raw = k > 0 && b[k - 1] == b'r';
            out.push('"');
            i += 1;
            while i < b.len() {
                if !raw && b[i] == b'\\' {
                    i += 2;
                    continue;
                }
                if b[i] == b'"' && (0..hashes).all(|h| b.get(i + 1 + h) == Some(&b'#')) {
                    break;
                }
                i += 1;
            }
            out.push('"');
            i += 1 + hashes;
        } else if c == b'\'' && b.get(i + 2) == Some(&b'\'') {
            out.push_str("' '");
            i += 3;
        } else if c == b'\'' && b.get(i + 1) == Some(&b'\\') {
            // '\n', '\'', '\u{..}'
            let mut k = i + 2;
            while k < b.len() && b[k] != b'\'' {
                k += 1;
            }
            out.push_str("' '");
            i = k + 1;
        } else {
            out.push(c as char);
            i += 1;
        }
    }
    // pass 2: #[cfg(test)] items out
    let mut s = out;
    while let Some(at) = s.find("#[cfg(test)]") {
        let rest = &s[at..];
        let open = rest.find('{');
        let semi = rest.find(';');
        let end = match (open, semi) {
            (Some(o), Some(e)) if e < o => at + e + 1,
            (Some(o), _) => {
                let mut depth = 0usize;
                let mut end = s.len();
                for (k, ch) in s[at + o..].char_indices() {
                    match ch {
                        '{' => depth += 1,
                        '}' => {
                            depth -= 1;
                            if depth == 0 {
                                end = at + o + k + 1;
                                break;
                            }
                        }
                        _ => {}
                    }
                }
                end
            }
            (None, Some(e)) => at + e + 1,
            (None, None) => s.len(),
        };
        s.replace_range(at..end, "");
    }
    s
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// Every path that starts at `crate::`, `self::`, `super::` or `eoshape::` in `code`, or at
/// one of `children` (the modules the file declares, which a path may name without
/// `self::`), as segments with the start as `crate`, `self`, `super` or `eoshape`, and
/// `use a::{b, c::d}` groups expanded.
fn paths_in(code: &str, children: &[String]) -> Vec<(Vec<String>, Vec<String>)> {
    let mut starts: Vec<(String, Vec<String>)> = ["crate", "self", "super", "eoshape"]
        .iter()
        .map(|s| (format!("{s}::"), vec![(*s).to_string()]))
        .collect();
    for c in children {
        starts.push((format!("{c}::"), vec!["self".to_string(), c.clone()]));
    }
    let mut found = Vec::new();
    let chars: Vec<char> = code.chars().collect();
    // the inline modules (`mod name { … }`) around the scan, with the depth they opened at
    let mut inline: Vec<(String, usize)> = Vec::new();
    let mut depth = 0usize;
    let mut i = 0;
    while i < chars.len() {
        let free = i == 0 || !(is_ident(chars[i - 1]) || chars[i - 1] == ':');
        match chars[i] {
            '{' => depth += 1,
            '}' => {
                depth = depth.saturating_sub(1);
                if inline.last().is_some_and(|(_, d)| *d == depth) {
                    inline.pop();
                }
            }
            _ => {}
        }
        if free && chars[i..].iter().take(4).copied().eq("mod ".chars()) {
            let mut k = i + 4;
            let s = k;
            while k < chars.len() && is_ident(chars[k]) {
                k += 1;
            }
            let name: String = chars[s..k].iter().collect();
            while k < chars.len() && chars[k].is_whitespace() {
                k += 1;
            }
            if chars.get(k) == Some(&'{') && !name.is_empty() {
                inline.push((name, depth));
                depth += 1;
                i = k + 1;
                continue;
            }
        }
        let hit = starts
            .iter()
            .find(|(s, _)| free && chars[i..].iter().take(s.len()).copied().eq(s.chars()));
        let Some((start, head)) = hit else {
            i += 1;
            continue;
        };
        i += start.chars().count();
        let mut paths = Vec::new();
        i = expand(&chars, &mut i, head.clone(), &mut paths);
        let around: Vec<String> = inline.iter().map(|(n, _)| n.clone()).collect();
        found.extend(paths.into_iter().map(|p| (around.clone(), p)));
    }
    found
}

/// The modules `code` declares (`mod name;`, with any visibility).
fn children_of(code: &str) -> Vec<String> {
    code.lines()
        .filter_map(|l| {
            let l = l.trim();
            let rest = l.strip_suffix(';')?;
            let name = rest.rsplit_once("mod ")?.1;
            let before = rest.rsplit_once("mod ")?.0.trim();
            (before.is_empty() || before.starts_with("pub") || before.starts_with("#["))
                .then(|| name.trim().to_string())
                .filter(|n| n.chars().all(is_ident))
        })
        .collect()
}

/// Reads `seg::seg::…` or a `{…}` group from `chars[*i..]` after `prefix`; pushes every
/// full path into `found`; returns where it stopped.
fn expand(
    chars: &[char],
    i: &mut usize,
    prefix: Vec<String>,
    found: &mut Vec<Vec<String>>,
) -> usize {
    let mut path = prefix;
    loop {
        while *i < chars.len() && chars[*i].is_whitespace() {
            *i += 1;
        }
        if *i < chars.len() && chars[*i] == '{' {
            *i += 1;
            loop {
                while *i < chars.len() && (chars[*i].is_whitespace() || chars[*i] == ',') {
                    *i += 1;
                }
                if *i >= chars.len() || chars[*i] == '}' {
                    *i += 1;
                    return *i;
                }
                let before = *i;
                expand(chars, i, path.clone(), found);
                if *i == before {
                    *i += 1;
                }
            }
        }
        let s = *i;
        while *i < chars.len() && is_ident(chars[*i]) {
            *i += 1;
        }
        if *i > s {
            path.push(chars[s..*i].iter().collect());
        }
        if chars.get(*i) == Some(&':') && chars.get(*i + 1) == Some(&':') {
            *i += 2;
            continue;
        }
        found.push(path);
        return *i;
    }
}

/// The module path of a file: `model/forward.rs` → `[model, forward]`, `model/mod.rs` →
/// `[model]`, `lib.rs` and `main.rs` → `[]`.
fn module_of(path: &str) -> Vec<String> {
    let p = path.trim_end_matches(".rs");
    let mut segs: Vec<String> = p.split('/').map(str::to_string).collect();
    if segs
        .last()
        .is_some_and(|s| s == "mod" || s == "lib" || s == "main")
    {
        segs.pop();
    }
    segs
}

fn in_binary(path: &str) -> bool {
    path == "main.rs" || path.starts_with("cli/")
}

/// The file that the deepest module of `module` names, among `files`.
fn file_of(module: &[String], binary: bool, files: &BTreeSet<String>) -> String {
    for k in (1..=module.len()).rev() {
        let base = module[..k].join("/");
        for cand in [format!("{base}.rs"), format!("{base}/mod.rs")] {
            if files.contains(&cand) && in_binary(&cand) == binary {
                return cand;
            }
        }
    }
    if binary { "main.rs" } else { "lib.rs" }.to_string()
}

/// The import graph: file → the files it uses (itself left out).
fn graph(sources: &[Source]) -> BTreeMap<String, BTreeSet<String>> {
    let files: BTreeSet<String> = sources.iter().map(|s| s.path.clone()).collect();
    let mut g = BTreeMap::new();
    for src in sources {
        let binary = in_binary(&src.path);
        let me = module_of(&src.path);
        let mut uses = BTreeSet::new();
        let code = code_of(&src.text);
        for (around, p) in paths_in(&code, &children_of(&code)) {
            let mut me = me.clone();
            me.extend(around);
            let (module, into_binary) = match p[0].as_str() {
                "eoshape" => (p[1..].to_vec(), false),
                "crate" => (p[1..].to_vec(), binary),
                "self" => {
                    let mut m = me.clone();
                    m.extend(p[1..].iter().cloned());
                    (m, binary)
                }
                _ => {
                    // super::super::x: up one module for each
                    let ups = p.iter().take_while(|s| *s == "super").count();
                    let mut m = me.clone();
                    for _ in 0..ups {
                        m.pop();
                    }
                    m.extend(p[ups..].iter().cloned());
                    (m, binary)
                }
            };
            let f = file_of(&module, into_binary, &files);
            if f != src.path {
                uses.insert(f);
            }
        }
        g.insert(src.path.clone(), uses);
    }
    g
}

/// The circles of `g`: each strongly connected set of more than one file (Tarjan).
fn circles(g: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct T<'a> {
        g: &'a BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        on: BTreeSet<&'a str>,
        out: Vec<Vec<String>>,
    }
    fn visit<'a>(t: &mut T<'a>, v: &'a str) {
        let n = t.index.len();
        t.index.insert(v, n);
        t.low.insert(v, n);
        t.stack.push(v);
        t.on.insert(v);
        if let Some(ws) = t.g.get(v) {
            for w in ws {
                let w = w.as_str();
                if !t.g.contains_key(w) {
                    continue;
                }
                if !t.index.contains_key(w) {
                    visit(t, w);
                    let lw = t.low[w];
                    let lv = t.low[v];
                    t.low.insert(v, lv.min(lw));
                } else if t.on.contains(w) {
                    let iw = t.index[w];
                    let lv = t.low[v];
                    t.low.insert(v, lv.min(iw));
                }
            }
        }
        if t.low[v] == t.index[v] {
            let mut comp = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on.remove(w);
                comp.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                t.out.push(comp);
            }
        }
    }
    let mut t = T {
        g,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in g.keys() {
        if !t.index.contains_key(v.as_str()) {
            visit(&mut t, v);
        }
    }
    t.out
}

/// The layer order of `src/lib.rs`: the groups of the backquoted line after the line
/// that starts `Layers, lowest first`, split at `<`, each a list of top-level modules
/// (`lib` the crate root, `main` the binary's).
fn layers(lib: &str) -> Option<Vec<Vec<String>>> {
    let mut lines = lib.lines().map(|l| l.trim_start_matches("//!").trim());
    lines.find(|l| l.starts_with("Layers, lowest first"))?;
    let line = lines.next()?.trim_matches('`');
    Some(
        line.split('<')
            .map(|g| g.split_whitespace().map(str::to_string).collect())
            .collect(),
    )
}

/// The top-level module a file belongs to (`model/forward.rs` → `model`, `lib.rs` →
/// `lib`, `main.rs` → `main`, `cli/design.rs` → `cli`).
fn top_of(path: &str) -> String {
    path.split('/')
        .next()
        .unwrap_or(path)
        .trim_end_matches(".rs")
        .to_string()
}

/// What is wrong with the house of `sources` against `layer_order`: one line each.
fn faults(sources: &[Source], layer_order: &[Vec<String>]) -> Vec<String> {
    let level: BTreeMap<&str, usize> = layer_order
        .iter()
        .enumerate()
        .flat_map(|(k, g)| g.iter().map(move |m| (m.as_str(), k)))
        .collect();
    let g = graph(sources);
    let mut out = Vec::new();
    for c in circles(&g) {
        out.push(format!("a circle of imports: {}", c.join(" ↔ ")));
    }
    for (from, uses) in &g {
        let Some(&lf) = level.get(top_of(from).as_str()) else {
            out.push(format!(
                "{from}: its module {} is in no layer",
                top_of(from)
            ));
            continue;
        };
        for to in uses {
            if let Some(&lt) = level.get(top_of(to).as_str()) {
                if lt > lf {
                    out.push(format!(
                        "{from} reaches up into {to} ({} is above {})",
                        top_of(to),
                        top_of(from)
                    ));
                }
            }
        }
    }
    out
}

fn read_tree(dir: &Path, under: &str, out: &mut Vec<Source>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<_> = entries.flatten().collect();
    entries.sort_by_key(std::fs::DirEntry::file_name);
    for e in entries {
        let name = e.file_name().to_string_lossy().into_owned();
        let rel = if under.is_empty() {
            name.clone()
        } else {
            format!("{under}/{name}")
        };
        let p = e.path();
        if p.is_dir() {
            read_tree(&p, &rel, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            let text = std::fs::read_to_string(&p).expect("a source file of this crate reads");
            out.push(Source { path: rel, text });
        }
    }
}

fn source(path: &str, text: &str) -> Source {
    Source {
        path: path.to_string(),
        text: text.to_string(),
    }
}

#[test]
fn src_has_no_circle_of_imports_and_no_layer_reaching_up() {
    let mut sources = Vec::new();
    read_tree(&repo_path("src"), "", &mut sources);
    assert!(sources.len() > 50, "read {} files of src/", sources.len());
    let lib = sources
        .iter()
        .find(|s| s.path == "lib.rs")
        .expect("src/lib.rs");
    let order = layers(&lib.text).expect("lib.rs states its layers after `Layers, lowest first`");
    assert!(order.len() > 8, "{order:?}");
    let faults = faults(&sources, &order);
    assert!(faults.is_empty(), "{}", faults.join("\n"));
    // and the graph is really read: the forward map uses the basis, the binary the library
    let g = graph(&sources);
    assert!(g["model/forward.rs"].contains("model/basis.rs"));
    assert!(g["design/bounded.rs"].contains("solvers/constrained/mod.rs"));
    assert!(g["solvers/splitting/polish.rs"].contains("solvers/splitting/admm.rs"));
    assert!(g["cli/prelude.rs"].contains("cli/args.rs"));
    assert!(g["cli/design.rs"].contains("lib.rs"));
}

#[test]
fn the_house_check_finds_a_planted_circle_and_an_upward_edge() {
    let order = vec![
        vec!["error".to_string()],
        vec!["model".to_string()],
        vec!["solvers".to_string()],
        vec!["lib".to_string()],
    ];
    let clean = [
        source("lib.rs", "mod model;\npub use model::a::A;\n"),
        source("error.rs", "pub struct Error;\n"),
        source(
            "model/a.rs",
            "use crate::error::Error;\nuse super::b::{B, C};\n// use crate::solvers::x;\n",
        ),
        source(
            "model/b.rs",
            "pub struct B;\n#[cfg(test)]\nmod tests { use crate::solvers::x::X; use super::super::a::A; }\n",
        ),
        source("solvers/x.rs", "use crate::model::{a::A, b::B};\nconst S: &str = \"crate::lib::Z\";\n"),
    ];
    assert_eq!(faults(&clean, &order), Vec::<String>::new());
    let g = graph(&clean);
    assert_eq!(
        g["solvers/x.rs"].iter().cloned().collect::<Vec<_>>(),
        ["model/a.rs", "model/b.rs"]
    );
    assert_eq!(
        g["model/a.rs"].iter().cloned().collect::<Vec<_>>(),
        ["error.rs", "model/b.rs"]
    );
    // b uses a back: a circle; a reaches up into solvers
    let mut bad = clean;
    bad[3] = source("model/b.rs", "use super::a::A;\n");
    bad[2] = source(
        "model/a.rs",
        "use super::b::B;\nfn f() { crate::solvers::x::g() }\n",
    );
    let f = faults(&bad, &order);
    assert_eq!(f.len(), 2, "{f:?}");
    // a parent that uses its child by a relative path, while the child uses the parent
    let family = [
        source("lib.rs", ""),
        source(
            "model/mod.rs",
            "mod kid;\nuse kid::K;\npub(crate) struct P;\n",
        ),
        source("model/kid.rs", "use super::P;\npub(crate) struct K;\n"),
    ];
    let f2 = faults(&family, &order);
    // inside an inline module, `super` is the file's own module
    let inline = [
        source("lib.rs", ""),
        source(
            "model/a.rs",
            "mod inner {\n    use super::Own;\n    use super::super::b::B;\n}\nstruct Own;\n",
        ),
        source("model/b.rs", "pub struct B;\n"),
    ];
    assert_eq!(
        graph(&inline)["model/a.rs"]
            .iter()
            .cloned()
            .collect::<Vec<_>>(),
        ["model/b.rs"]
    );
    assert_eq!(
        f2,
        ["a circle of imports: model/kid.rs ↔ model/mod.rs"],
        "{f2:?}"
    );
    assert!(
        f[0].starts_with("a circle of imports: model/a.rs ↔ model/b.rs"),
        "{f:?}"
    );
    assert!(
        f[1].contains("model/a.rs reaches up into solvers/x.rs"),
        "{f:?}"
    );
}
