//! The documentation against the code: docs/config.md lists exactly the keys the render and
//! training configs accept, and every link between the README and docs/ resolves (files and
//! heading anchors).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde_json::Value;

use dihgen_model::config::TrainConfig;
use dihgen_synth::config::{BackgroundsConfig, RenderConfig};

/// Dotted key paths of a serialized config: tables are walked, everything else is a leaf.
fn keys(value: &Value, prefix: &str, out: &mut BTreeSet<String>) {
    match value {
        Value::Object(map) if !map.is_empty() => {
            for (k, v) in map {
                let path = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                keys(v, &path, out);
            }
        }
        _ => {
            out.insert(prefix.to_string());
        }
    }
}

fn config_keys(value: Value) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    keys(&value, "", &mut out);
    out
}

/// The backticked keys in the first column of the tables of each `## ` section of a markdown
/// file, by section title; `<placeholder>` components are dropped (`character_weights.<id>`
/// documents the table `character_weights`).
fn documented_keys(text: &str) -> Vec<(String, BTreeSet<String>)> {
    let mut sections: Vec<(String, BTreeSet<String>)> = Vec::new();
    for line in text.lines() {
        if let Some(title) = line.strip_prefix("## ") {
            sections.push((title.to_string(), BTreeSet::new()));
        } else if let (Some(rest), Some((_, set))) = (line.strip_prefix("| `"), sections.last_mut())
        {
            let key = rest.split('`').next().unwrap();
            let key = key.split(".<").next().unwrap();
            set.insert(key.to_string());
        }
    }
    sections
}

#[test]
fn config_docs_list_exactly_the_keys_the_configs_accept() {
    let text = std::fs::read_to_string(dihgen_testkit::repo().join("docs/config.md")).unwrap();
    let sections = documented_keys(&text);
    let section = |title: &str| {
        sections
            .iter()
            .find(|(t, _)| t.starts_with(title))
            .unwrap_or_else(|| panic!("docs/config.md has no section {title:?}"))
            .1
            .clone()
    };
    let render = config_keys(
        serde_json::to_value(RenderConfig {
            backgrounds: Some(BackgroundsConfig::new("default".into())),
            ..Default::default()
        })
        .unwrap(),
    );
    let train = config_keys(serde_json::to_value(TrainConfig::default()).unwrap());
    let split = |all: &BTreeSet<String>| -> (BTreeSet<String>, BTreeSet<String>) {
        all.iter()
            .cloned()
            .partition(|k| !k.starts_with("pipeline."))
    };
    let (render_own, render_pipeline) = split(&render);
    let (train_own, train_pipeline) = split(&train);
    assert_eq!(render_pipeline, train_pipeline, "one [pipeline] in both");
    for (title, code) in [
        ("Render config", render_own),
        ("Training config", train_own),
        ("`[pipeline]`", train_pipeline),
    ] {
        let doc = section(title);
        let undocumented: Vec<_> = code.difference(&doc).collect();
        let unknown: Vec<_> = doc.difference(&code).collect();
        assert!(
            undocumented.is_empty() && unknown.is_empty(),
            "docs/config.md, {title}: keys the code accepts but the docs lack: {undocumented:?}; \
             documented keys the code does not accept: {unknown:?}"
        );
    }
}

/// GitHub's anchor of a heading: lower case, spaces to `-`, other punctuation dropped.
fn anchor(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

fn anchors(text: &str) -> BTreeSet<String> {
    let mut in_code = false;
    let mut out = BTreeSet::new();
    for line in text.lines() {
        if line.starts_with("```") {
            in_code = !in_code;
        } else if !in_code && line.starts_with('#') {
            out.insert(anchor(line.trim_start_matches('#')));
        }
    }
    out
}

/// The `(target)` of every `[text](target)` outside code blocks and code spans.
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut in_code = false;
    for line in text.lines() {
        if line.starts_with("```") {
            in_code = !in_code;
            continue;
        }
        if in_code {
            continue;
        }
        let prose: String = line.split('`').step_by(2).collect::<Vec<_>>().join(" ");
        let mut rest = prose.as_str();
        while let Some(i) = rest.find("](") {
            let after = &rest[i + 2..];
            let Some(end) = after.find(')') else { break };
            out.push(after[..end].to_string());
            rest = &after[end..];
        }
    }
    out
}

/// Every range of `dihgen_types::bounds::RANGES` appears in the range column of its key's rows
/// in docs/config.md, with its unit: the code's one table and the documentation agree.
#[test]
fn config_docs_show_the_ranges_the_code_checks() {
    let text = std::fs::read_to_string(dihgen_testkit::repo().join("docs/config.md")).unwrap();
    let mut rows: Vec<(String, String)> = Vec::new();
    for line in text.lines() {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        if let [_, key, _, range, ..] = cells.as_slice() {
            if let Some(key) = key.strip_prefix('`').and_then(|k| k.strip_suffix('`')) {
                rows.push((key.to_string(), range.to_string()));
            }
        }
    }
    for r in dihgen_types::bounds::RANGES {
        let cells: Vec<&String> = rows
            .iter()
            .filter(|(k, _)| k == r.key)
            .map(|(_, c)| c)
            .collect();
        assert!(!cells.is_empty(), "docs/config.md has no row for {}", r.key);
        let unit = if r.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", r.unit)
        };
        // A range may be documented as half-open where a separate rule excludes its end.
        let closed = format!("`[{}, {}]`{unit}", r.lo, r.hi);
        let open = format!("`({}, {}]`{unit}", r.lo, r.hi);
        for cell in cells {
            assert!(
                cell.contains(&closed) || cell.contains(&open),
                "docs/config.md shows {} as {cell:?}, the code checks {closed}",
                r.key
            );
        }
    }
}

#[test]
fn links_between_the_readme_and_docs_resolve() {
    let repo = dihgen_testkit::repo();
    let mut files: Vec<PathBuf> = vec![repo.join("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(repo.join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    docs.sort();
    for required in [
        "architecture",
        "config",
        "evaluation",
        "format",
        "performance",
        "pipeline",
        "training",
    ] {
        assert!(
            docs.contains(&repo.join(format!("docs/{required}.md"))),
            "docs/{required}.md is missing"
        );
    }
    files.extend(docs);
    let mut broken = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        for link in links(&text) {
            if link.starts_with("http://") || link.starts_with("https://") {
                continue;
            }
            let (path, fragment) = link.split_once('#').unwrap_or((&link, ""));
            let target = if path.is_empty() {
                file.clone()
            } else {
                file.parent().unwrap_or(Path::new(".")).join(path)
            };
            if !target.exists() {
                broken.push(format!("{}: {link} (no such file)", file.display()));
            } else if !fragment.is_empty() {
                let text = std::fs::read_to_string(&target).unwrap_or_default();
                if !anchors(&text).contains(fragment) {
                    broken.push(format!("{}: {link} (no such heading)", file.display()));
                }
            }
        }
    }
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

#[test]
fn the_link_and_key_parsers_see_what_they_should() {
    assert_eq!(
        anchor(" The 17 keypoints and 16 limbs"),
        "the-17-keypoints-and-16-limbs"
    );
    assert_eq!(
        anchor(" `[pipeline]`: the data path"),
        "pipeline-the-data-path"
    );
    assert_eq!(
        links("see [a](a.md#x) and `[b](not.md)` or [c](https://e.org)"),
        ["a.md#x", "https://e.org"]
    );
    let doc = documented_keys("## One\n| `a.b` | 1 |\n| `c.<id>` | 2 |\n## Two\n| `d` | 3 |\n");
    assert_eq!(
        doc[0].1,
        BTreeSet::from(["a.b".to_string(), "c".to_string()])
    );
    assert_eq!(doc[1].1, BTreeSet::from(["d".to_string()]));
}
