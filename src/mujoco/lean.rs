//! The lean physics model: the same MJCF without its visual-only geoms.
//!
//! Why: MuJoCo 2.2.2's broadphase (`mj_broadphase`, `engine_collision_driver.c`)
//! walks *every* geom every step, collidable or not: the covariance of all
//! non-world geom centres, `mju_eig3` on it, an AABB per body over all its
//! geoms; and `mj_kinematics` places every geom. The shipped machine has 39
//! mass-less visual geoms (`contype = conaffinity = 0`) against 4 collision
//! geoms and the floor, so about half of a bare `mj_step` went to geoms that
//! can never touch anything.
//!
//! What is removed: a `<geom>` inside `<worldbody>` whose effective
//! `contype` and `conaffinity` (own attribute, else its class chain: own
//! `class`, else the nearest ancestor body's `childclass`, else `main`, then
//! the parent classes, else MuJoCo's default 1) are both 0, that has no
//! `name` (a name may be referenced by a pair, sensor or tendon), and whose
//! body either is the world body or has an explicit `<inertial>` (then geoms
//! carry no mass: `inertiafromgeom="auto"`). Nothing is removed from a body
//! without `<inertial>`, and nothing at all but world geoms under
//! `<compiler inertiafromgeom="true">`.
//!
//! How: the main file and every `<include>` (resolved like MuJoCo 2.2.2
//! does, relative to the main file's folder) are read, the removed elements
//! are blanked (spaces, newlines kept, so MuJoCo's line numbers in errors
//! stay true), and the rewritten texts go into MuJoCo's virtual file system
//! under their base names, where `mj_loadXML` and its include handling look
//! first (2.2.2 `xml.cc`). Meshes and textures still come from disk. Bodies,
//! joints, sites, tendons and actuators are untouched, so their ids and the
//! state layout are the full model's; [`Model::check_same_physics`]
//! compares the masses bit for bit (tests/lean_model.rs).
//!
//! [`Model::check_same_physics`]: super::Model::check_same_physics

use super::error::MjError;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One XML element of one file.
#[derive(Debug)]
struct Elem {
    name: String,
    attrs: Vec<(String, String)>,
    file: usize,
    /// Byte range of the whole element (start tag to end tag) in its file.
    start: usize,
    end: usize,
    children: Vec<usize>,
}

impl Elem {
    fn attr(&self, key: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
}

struct Doc {
    files: Vec<(PathBuf, String)>,
    elems: Vec<Elem>,
}

fn bad(path: &Path, message: String) -> MjError {
    MjError::Load {
        path: path.display().to_string(),
        message: format!("lean physics model: {message}"),
    }
}

/// Parse one file's text into `doc.elems`; returns the root elements.
fn parse(doc: &mut Doc, file: usize) -> Result<Vec<usize>, MjError> {
    let path = doc.files[file].0.clone();
    let text = doc.files[file].1.clone();
    let b = text.as_bytes();
    let find = |from: usize, pat: &str| -> Result<usize, MjError> {
        text[from..].find(pat).map(|i| from + i).ok_or_else(|| {
            bad(
                &path,
                format!("unterminated markup at byte {from} (no '{pat}')"),
            )
        })
    };
    let mut roots = Vec::new();
    let mut stack: Vec<usize> = Vec::new();
    let mut i = 0;
    while let Some(off) = text[i..].find('<') {
        let s = i + off;
        let rest = &text[s..];
        if rest.starts_with("<!--") {
            i = find(s + 4, "-->")? + 3;
        } else if rest.starts_with("<![CDATA[") {
            i = find(s + 9, "]]>")? + 3;
        } else if rest.starts_with("<?") {
            i = find(s + 2, "?>")? + 2;
        } else if rest.starts_with("<!") {
            i = find(s + 2, ">")? + 1;
        } else if rest.starts_with("</") {
            let e = find(s + 2, ">")?;
            let name = text[s + 2..e].trim();
            let open = stack
                .pop()
                .ok_or_else(|| bad(&path, format!("closing </{name}> without an opening tag")))?;
            if doc.elems[open].name != name {
                return Err(bad(
                    &path,
                    format!("</{name}> closes <{}>", doc.elems[open].name),
                ));
            }
            doc.elems[open].end = e + 1;
            i = e + 1;
        } else {
            // Start tag: name, attributes, '>' or '/>' (quotes may hold '>').
            let mut j = s + 1;
            while j < b.len() && !b[j].is_ascii_whitespace() && b[j] != b'>' && b[j] != b'/' {
                j += 1;
            }
            let name = text[s + 1..j].to_string();
            let mut attrs = Vec::new();
            let closed_self;
            loop {
                while j < b.len() && b[j].is_ascii_whitespace() {
                    j += 1;
                }
                if j >= b.len() {
                    return Err(bad(&path, format!("unterminated <{name}>")));
                }
                if b[j] == b'>' {
                    closed_self = false;
                    j += 1;
                    break;
                }
                if b[j] == b'/' && b.get(j + 1) == Some(&b'>') {
                    closed_self = true;
                    j += 2;
                    break;
                }
                let k0 = j;
                while j < b.len() && b[j] != b'=' && !b[j].is_ascii_whitespace() {
                    j += 1;
                }
                let key = text[k0..j].to_string();
                while j < b.len() && b[j].is_ascii_whitespace() {
                    j += 1;
                }
                if b.get(j) != Some(&b'=') {
                    return Err(bad(
                        &path,
                        format!("<{name}>: attribute {key} has no value"),
                    ));
                }
                j += 1;
                while j < b.len() && b[j].is_ascii_whitespace() {
                    j += 1;
                }
                let q = *b
                    .get(j)
                    .ok_or_else(|| bad(&path, format!("<{name}>: unterminated attribute {key}")))?;
                if q != b'"' && q != b'\'' {
                    return Err(bad(
                        &path,
                        format!("<{name}>: attribute {key} is not quoted"),
                    ));
                }
                let v0 = j + 1;
                let v1 = find(v0, if q == b'"' { "\"" } else { "'" })?;
                attrs.push((key, text[v0..v1].to_string()));
                j = v1 + 1;
            }
            let id = doc.elems.len();
            doc.elems.push(Elem {
                name,
                attrs,
                file,
                start: s,
                end: j,
                children: Vec::new(),
            });
            match stack.last() {
                Some(&p) => doc.elems[p].children.push(id),
                None => roots.push(id),
            }
            if !closed_self {
                stack.push(id);
            }
            i = j;
        }
    }
    if let Some(&open) = stack.last() {
        return Err(bad(
            &path,
            format!("<{}> is never closed", doc.elems[open].name),
        ));
    }
    Ok(roots)
}

/// Replace every `<include>` below `e` by the children of the included
/// file's root (recursively), as MuJoCo 2.2.2 does, with paths relative to
/// `dir` (the main file's folder).
fn resolve_includes(doc: &mut Doc, e: usize, dir: &Path, depth: usize) -> Result<(), MjError> {
    if depth > 32 {
        return Err(bad(dir, "includes nest more than 32 deep".into()));
    }
    let mut out = Vec::new();
    for c in std::mem::take(&mut doc.elems[e].children) {
        if doc.elems[c].name == "include" {
            let file_attr = doc.elems[c].attr("file").ok_or_else(|| {
                bad(
                    &doc.files[doc.elems[c].file].0,
                    "<include> without file".into(),
                )
            })?;
            let path = dir.join(file_attr);
            if doc.files.iter().any(|(p, _)| p == &path) {
                return Err(bad(&path, "included twice".into()));
            }
            // MuJoCo opens includes by name: a FIFO would block it (and
            // us, read here), a device would be read without end.
            if let Ok(m) = std::fs::metadata(&path) {
                if !m.file_type().is_file() {
                    return Err(bad(
                        &path,
                        format!(
                            "the MJCF include is {}, not a file (MuJoCo reads it by name)",
                            crate::input::kind_of(&m.file_type())
                        ),
                    ));
                }
            }
            let text = crate::input::read_text(&path, crate::input::MAX_TEXT_BYTES)
                .map_err(|err| bad(&path, format!("cannot read the include: {err}")))?;
            doc.files.push((path.clone(), text));
            let roots = parse(doc, doc.files.len() - 1)?;
            let root = *roots
                .first()
                .ok_or_else(|| bad(&path, "include has no root element".into()))?;
            resolve_includes(doc, root, dir, depth + 1)?;
            out.extend(doc.elems[root].children.clone());
        } else {
            resolve_includes(doc, c, dir, depth + 1)?;
            out.push(c);
        }
    }
    doc.elems[e].children = out;
    Ok(())
}

/// Default classes: name -> (parent, attributes of its `<geom>`).
type Classes = BTreeMap<String, (Option<String>, Vec<(String, String)>)>;

fn collect_classes(doc: &Doc, e: usize, parent: Option<&str>, classes: &mut Classes) {
    let el = &doc.elems[e];
    let name = match parent {
        None => el.attr("class").unwrap_or("main").to_string(),
        Some(_) => el.attr("class").unwrap_or("").to_string(),
    };
    let entry = classes
        .entry(name.clone())
        .or_insert_with(|| (parent.map(str::to_string), Vec::new()));
    for &c in &el.children {
        if doc.elems[c].name == "geom" {
            entry.1.extend(doc.elems[c].attrs.iter().cloned());
        }
    }
    for &c in &el.children {
        if doc.elems[c].name == "default" {
            collect_classes(doc, c, Some(&name), classes);
        }
    }
}

/// The effective value of a geom attribute through its class chain.
fn lookup<'a>(classes: &'a Classes, class: &str, key: &str) -> Option<&'a str> {
    let mut c = Some(class.to_string());
    let mut guard = 0;
    while let Some(name) = c {
        let (parent, attrs) = classes.get(&name)?;
        if let Some((_, v)) = attrs.iter().rev().find(|(k, _)| k == key) {
            return Some(v);
        }
        c = parent.clone();
        guard += 1;
        if guard > 64 {
            return None;
        }
    }
    None
}

/// Rewritten XML files: (base name, text) for MuJoCo's virtual file system.
pub type LeanFiles = Vec<(String, Vec<u8>)>;

/// What the rewrite did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LeanReport {
    /// Visual-only geoms removed.
    pub removed_geoms: usize,
    /// Non-colliding geoms kept because their body takes its mass from its
    /// geoms (no `<inertial>`) or they are named.
    pub kept_geoms: usize,
}

/// Rewrite the MJCF at `path` and its includes; returns (base name, text)
/// per XML file for MuJoCo's virtual file system, and what was removed.
pub fn lean_files_report(path: &Path) -> Result<(LeanFiles, LeanReport), MjError> {
    let text = crate::input::read_text(path, crate::input::MAX_TEXT_BYTES)
        .map_err(|e| bad(path, format!("cannot read the file: {e}")))?;
    let dir = path.parent().unwrap_or(Path::new("")).to_path_buf();
    let mut doc = Doc {
        files: vec![(path.to_path_buf(), text)],
        elems: Vec::new(),
    };
    let roots = parse(&mut doc, 0)?;
    let root = *roots
        .iter()
        .find(|&&r| doc.elems[r].name == "mujoco")
        .ok_or_else(|| bad(path, "no <mujoco> root element".into()))?;
    resolve_includes(&mut doc, root, &dir, 0)?;

    let top = doc.elems[root].children.clone();
    let mut classes = Classes::new();
    classes.insert("main".into(), (None, Vec::new()));
    let mut inertia_from_geom = false;
    for &c in &top {
        match doc.elems[c].name.as_str() {
            "default" => collect_classes(&doc, c, None, &mut classes),
            "compiler" if doc.elems[c].attr("inertiafromgeom") == Some("true") => {
                inertia_from_geom = true;
            }
            _ => {}
        }
    }

    // Walk the bodies: (element, body is world, body has <inertial>, childclass).
    let mut removed: Vec<usize> = Vec::new();
    let mut report = LeanReport::default();
    let mut stack: Vec<(usize, bool, bool, String)> = Vec::new();
    for &c in &top {
        if doc.elems[c].name == "worldbody" {
            stack.push((c, true, true, "main".into()));
        }
    }
    while let Some((body, is_world, has_inertial, childclass)) = stack.pop() {
        for &c in &doc.elems[body].children {
            let el = &doc.elems[c];
            match el.name.as_str() {
                "body" => {
                    let inertial = el.children.iter().any(|&k| doc.elems[k].name == "inertial");
                    let cc = el.attr("childclass").unwrap_or(&childclass).to_string();
                    stack.push((c, false, inertial, cc));
                }
                "geom" => {
                    let class = el.attr("class").unwrap_or(&childclass);
                    let get = |key: &str| -> Option<i64> {
                        el.attr(key)
                            .or_else(|| lookup(&classes, class, key))
                            .map(|v| v.trim().parse::<i64>().unwrap_or(1))
                    };
                    let contype = get("contype").unwrap_or(1);
                    let conaffinity = get("conaffinity").unwrap_or(1);
                    if contype != 0 || conaffinity != 0 {
                        continue;
                    }
                    let massless = is_world || (has_inertial && !inertia_from_geom);
                    if massless && el.attr("name").is_none() {
                        removed.push(c);
                    } else {
                        report.kept_geoms += 1;
                    }
                }
                _ => {}
            }
        }
    }
    report.removed_geoms = removed.len();

    // Blank the removed elements, keeping newlines (line numbers stay).
    let mut texts: Vec<Vec<u8>> = doc
        .files
        .iter()
        .map(|(_, t)| t.clone().into_bytes())
        .collect();
    for &r in &removed {
        let el = &doc.elems[r];
        for byte in &mut texts[el.file][el.start..el.end] {
            if *byte != b'\n' {
                *byte = b' ';
            }
        }
    }
    let mut out = Vec::new();
    for ((p, _), bytes) in doc.files.iter().zip(texts) {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .ok_or_else(|| bad(p, "no file name".into()))?;
        out.push((name, bytes));
    }
    Ok((out, report))
}

/// [`lean_files_report`] without the report.
pub fn lean_files(path: &Path) -> Result<LeanFiles, MjError> {
    lean_files_report(path).map(|(f, _)| f)
}

/// Every file MuJoCo 2.2.2 reads for the MJCF at `path`: the file, its
/// `<include>`s (relative to the main file's folder) and the files its
/// assets name (`<mesh>`, `<hfield>`, `<skin>` under `<compiler meshdir>`,
/// `<texture>` under `texturedir`, both falling back to `assetdir`), each
/// with what it is (`MJCF`, `MJCF include`, `mesh`, ...). An include or an
/// asset that is not a regular file is an error: MuJoCo opens them by
/// name, so a FIFO would block it and a device would be read without end.
pub fn model_files(path: &Path) -> Result<Vec<(&'static str, PathBuf)>, MjError> {
    if let Ok(m) = std::fs::metadata(path) {
        if !m.file_type().is_file() {
            return Err(MjError::Load {
                path: path.display().to_string(),
                message: format!(
                    "the MJCF is {}, not a file (MuJoCo reads it by name)",
                    crate::input::kind_of(&m.file_type())
                ),
            });
        }
    }
    let text =
        crate::input::read_text(path, crate::input::MAX_TEXT_BYTES).map_err(|e| MjError::Load {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
    let dir = path.parent().unwrap_or(Path::new("")).to_path_buf();
    let mut doc = Doc {
        files: vec![(path.to_path_buf(), text)],
        elems: Vec::new(),
    };
    // The parser's messages say what they are about (not the lean model).
    let plain = |e: MjError| match e {
        MjError::Load { path, message } => MjError::Load {
            path,
            message: message.replacen("lean physics model: ", "", 1),
        },
        other => other,
    };
    let roots = parse(&mut doc, 0).map_err(plain)?;
    for &r in &roots {
        resolve_includes(&mut doc, r, &dir, 0).map_err(plain)?;
    }
    let mut out: Vec<(&'static str, PathBuf)> = doc
        .files
        .iter()
        .enumerate()
        .map(|(i, (p, _))| (if i == 0 { "MJCF" } else { "MJCF include" }, p.clone()))
        .collect();
    let attr = |e: &Elem, k: &str| e.attr(k).map(str::to_string);
    let (mut meshdir, mut texturedir, mut assetdir) = (None, None, None);
    for e in &doc.elems {
        if e.name == "compiler" {
            meshdir = attr(e, "meshdir").or(meshdir);
            texturedir = attr(e, "texturedir").or(texturedir);
            assetdir = attr(e, "assetdir").or(assetdir);
        }
    }
    let under = |sub: &Option<String>, file: &str| -> PathBuf {
        let f = Path::new(file);
        if f.is_absolute() {
            return f.to_path_buf();
        }
        match sub.as_ref().or(assetdir.as_ref()) {
            Some(d) => dir.join(d).join(f),
            None => dir.join(f),
        }
    };
    for e in &doc.elems {
        let (what, sub, keys): (&'static str, &Option<String>, &[&str]) = match e.name.as_str() {
            "mesh" => ("mesh", &meshdir, &["file"]),
            "hfield" => ("height field", &meshdir, &["file"]),
            "skin" => ("skin", &meshdir, &["file"]),
            "texture" => (
                "texture",
                &texturedir,
                &[
                    "file",
                    "fileright",
                    "fileleft",
                    "fileup",
                    "filedown",
                    "filefront",
                    "fileback",
                ],
            ),
            _ => continue,
        };
        for k in keys {
            if let Some(f) = e.attr(k) {
                out.push((what, under(sub, f)));
            }
        }
    }
    for (what, p) in &out[1..] {
        match std::fs::metadata(p) {
            Ok(m) if m.file_type().is_file() => {}
            Ok(m) => {
                return Err(MjError::Load {
                    path: p.display().to_string(),
                    message: format!(
                        "the {what} is {}, not a file (MuJoCo reads it by name)",
                        crate::input::kind_of(&m.file_type())
                    ),
                })
            }
            // A missing asset is MuJoCo's to report, with its own words.
            Err(_) => {}
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn removes_only_massless_non_colliding_geoms() {
        let dir = std::env::temp_dir().join(format!("imstwin-lean-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let part_xml = write(
            &dir,
            "part.xml",
            r#"<mujoco><worldbody>
              <body name="b" childclass="vis"><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
                <geom type="sphere" size="0.1"/>
                <geom type="sphere" size="0.1" class="col"/>
                <geom name="named" type="sphere" size="0.1"/>
              </body>
              <body name="c"><geom type="sphere" size="0.1" contype="0" conaffinity="0"/></body>
            </worldbody></mujoco>"#,
        );
        let main = write(
            &dir,
            "main.xml",
            r#"<mujoco>
              <default><default class="vis"><geom contype="0" conaffinity="0"/></default>
                <default class="col"><geom contype="1"/></default></default>
              <include file="part.xml"/>
            </mujoco>"#,
        );
        let (files, report) = lean_files_report(&main).unwrap();
        // Removed: b's first geom (class vis through childclass). Kept: b's
        // collision geom (collides), the named one, c's geom (c has no
        // <inertial>: its geom is its mass).
        assert_eq!(report.removed_geoms, 1, "{report:?}");
        assert_eq!(report.kept_geoms, 2, "{report:?}");
        let part = String::from_utf8(files[1].1.clone()).unwrap();
        assert_eq!(part.matches("<geom").count(), 3, "{part}");
        // Blanked, not cut: every line is where it was (MuJoCo's error
        // line numbers stay true).
        let original = std::fs::read_to_string(&part_xml).unwrap();
        assert_eq!(part.len(), original.len());
        assert_eq!(part.lines().count(), original.lines().count());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
