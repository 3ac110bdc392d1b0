//! The shipped Foxglove layout against a fresh MCAP from a 2 s run: every
//! topic and message path the layout references exists in the file, and
//! every plot's unit in its title (`... [unit]`) is the unit docs/mcap.md
//! documents for each field it plots. And docs/mcap.md is complete: every
//! field of the project's own channels in the fresh file is listed, with
//! the unit its name's suffix declares.
//!
//! Checks whatever the fresh MCAP contains, so a renamed field fails here
//! until the layout and the field reference follow.

mod common;

use std::collections::BTreeMap;

use imstwin::log::foxglove::unit_of_field;
use serde_json::Value;

/// First message of each topic, as JSON, and each topic's schema name.
fn first_messages(path: &std::path::Path) -> BTreeMap<String, (String, Value)> {
    let bytes = std::fs::read(path).unwrap();
    let mut out = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default();
        out.entry(m.channel.topic.clone())
            .or_insert_with(|| (schema, serde_json::from_slice(&m.data).unwrap()));
    }
    out
}

/// docs/mcap.md: (channel pattern, field) -> unit, from each `## ` section's
/// table rows `| \`field\` | unit | ... |`. A heading lists its channels in
/// backticks; `<joint>` matches any path segment text.
fn documented_units() -> Vec<(Vec<String>, String, String)> {
    let text = std::fs::read_to_string(common::root().join("docs/mcap.md")).unwrap();
    let mut out = Vec::new();
    let mut channels: Vec<String> = Vec::new();
    for line in text.lines() {
        if let Some(h) = line.strip_prefix("## ") {
            channels = h
                .split('`')
                .skip(1)
                .step_by(2)
                .filter(|s| s.starts_with('/'))
                .map(str::to_string)
                .collect();
            continue;
        }
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        if cells.len() < 4 || channels.is_empty() || !cells[1].starts_with('`') {
            continue;
        }
        for field in cells[1].split(',') {
            let field = field.trim().trim_matches('`').to_string();
            out.push((channels.clone(), field, cells[2].to_string()));
        }
    }
    out
}

fn pattern_matches(pattern: &str, topic: &str) -> bool {
    match pattern.split_once("<joint>") {
        Some((pre, post)) => {
            topic.len() > pre.len() + post.len()
                && topic.starts_with(pre)
                && topic.ends_with(post)
                && !topic[pre.len()..topic.len() - post.len()].contains('/')
        }
        None => pattern == topic,
    }
}

fn doc_unit<'a>(
    docs: &'a [(Vec<String>, String, String)],
    topic: &str,
    field: &str,
) -> Option<&'a str> {
    docs.iter()
        .find(|(chs, f, _)| f == field && chs.iter().any(|p| pattern_matches(p, topic)))
        .map(|(_, _, u)| u.as_str())
}

/// `q_deg` or `position[0]` looked up in a message.
fn resolve<'a>(msg: &'a Value, path: &str) -> Option<&'a Value> {
    let mut v = msg;
    for part in path.split('.') {
        let (name, index) = match part.split_once('[') {
            Some((n, rest)) => (n, rest.trim_end_matches(']').parse::<usize>().ok()),
            None => (part, None),
        };
        v = v.get(name)?;
        if let Some(i) = index {
            v = v.get(i)?;
        }
    }
    Some(v)
}

fn same_unit(a: &str, b: &str) -> bool {
    let norm = |u: &str| {
        if u == "-" {
            "1".to_string()
        } else {
            u.to_string()
        }
    };
    norm(a) == norm(b)
}

#[test]
fn layout_paths_exist_in_a_fresh_mcap_with_the_documented_units() {
    let mcap = common::run_to_mcap("layout", "flat-ground.toml", "2", "[1.0]");
    let messages = first_messages(&mcap);
    let docs = documented_units();
    let layout: Value = serde_json::from_str(
        &std::fs::read_to_string(common::root().join("docs/foxglove-layout.json")).unwrap(),
    )
    .unwrap();
    let panels = layout["configById"].as_object().unwrap();
    let mut plots = 0;
    let mut problems = Vec::new();
    for (id, cfg) in panels {
        let mut topics: Vec<String> = Vec::new();
        if id.starts_with("3D!") {
            topics.extend(cfg["topics"].as_object().unwrap().keys().cloned());
        }
        if let Some(t) = cfg["imageMode"]["imageTopic"].as_str() {
            topics.push(t.to_string());
        }
        if let Some(t) = cfg["topicToRender"].as_str() {
            topics.push(t.to_string());
        }
        for t in &topics {
            if !messages.contains_key(t) {
                problems.push(format!("{id}: topic {t} is not in a fresh MCAP"));
            }
        }
        if !id.starts_with("Plot!") {
            continue;
        }
        plots += 1;
        let title = cfg["title"].as_str().unwrap_or("");
        let Some(title_unit) = title
            .rfind('[')
            .and_then(|s| title[s + 1..].strip_suffix(']'))
        else {
            problems.push(format!("{id}: title {title:?} names no unit"));
            continue;
        };
        for p in cfg["paths"].as_array().unwrap() {
            let path = p["value"].as_str().unwrap();
            // The topic is the longest prefix that is a topic of the file.
            let Some(topic) = messages
                .keys()
                .filter(|t| path.starts_with(&format!("{t}.")))
                .max_by_key(|t| t.len())
            else {
                problems.push(format!("{id}: {path}: no such topic in a fresh MCAP"));
                continue;
            };
            let field = &path[topic.len() + 1..];
            match resolve(&messages[topic].1, field) {
                Some(v) if v.is_number() || v.is_null() => {}
                other => problems.push(format!(
                    "{id}: {path}: not a number in the MCAP ({other:?})"
                )),
            }
            let bare = field.split('[').next().unwrap();
            match doc_unit(&docs, topic, bare) {
                Some(u) if same_unit(u, title_unit) => {}
                Some(u) => problems.push(format!(
                    "{id}: {path} is in [{u}] (docs/mcap.md), the title says [{title_unit}]"
                )),
                None => problems.push(format!("{id}: {path}: not in docs/mcap.md")),
            }
        }
    }
    // docs/mcap.md lists every field of the project's own channels, with the
    // unit the field's name declares.
    for (topic, (schema, msg)) in &messages {
        if !schema.starts_with("imstwin.") {
            continue;
        }
        for key in msg.as_object().unwrap().keys() {
            match (doc_unit(&docs, topic, key), unit_of_field(key)) {
                (None, _) => problems.push(format!("docs/mcap.md misses {topic}.{key}")),
                (Some(doc), Some(suffix)) if !same_unit(doc, suffix) => problems.push(format!(
                    "docs/mcap.md: {topic}.{key} in [{doc}], its name says [{suffix}]"
                )),
                _ => {}
            }
        }
    }
    assert!(plots >= 10, "the layout has {plots} plots");
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}
