//! The README's two set-up commands are the whole set-up of a fresh Debian
//! machine: whatever a test needs, one of them installs, and `.ci/run`
//! runs exactly them and installs nothing of its own.
//!
//! What is checked (statically, from the files): every Python module that a
//! test, the Python package's tests or an example imports is in the
//! standard library, is the project's own, or comes from a requirement that
//! the test command installs (`tests/requirements.txt` or the package's own
//! dependencies in `python/pyproject.toml`); every Debian package a test
//! asks for in its error message is in the test command's `apt-get
//! install`; `.ci/run` has no install line of its own.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The shell lines of the README's set-up section, one per code block.
fn setup_commands() -> Vec<String> {
    let readme = read(&root().join("README.md"));
    let mut out = Vec::new();
    let (mut in_setup, mut in_block) = (false, false);
    for line in readme.lines() {
        if line.starts_with("## ") {
            in_setup = line == "## Set up on a fresh Debian machine";
            continue;
        }
        if in_setup && line == "```sh" {
            in_block = true;
            out.push(String::new());
        } else if in_block && line == "```" {
            in_block = false;
        } else if in_setup && in_block {
            let cmd = out.last_mut().unwrap();
            cmd.push_str(line);
        }
    }
    out
}

/// The Debian packages an `apt-get install -y ...` in `cmd` installs.
fn apt_packages(cmd: &str) -> Vec<String> {
    let mut pkgs = Vec::new();
    for part in cmd.split("&&") {
        let words: Vec<&str> = part.split_whitespace().collect();
        if let Some(i) = words.windows(2).position(|w| w == ["apt-get", "install"]) {
            pkgs.extend(
                words[i + 2..]
                    .iter()
                    .filter(|w| !w.starts_with('-'))
                    .map(|w| w.to_string()),
            );
        }
    }
    pkgs
}

fn files_with_ext(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == ext))
        .collect();
    out.sort();
    out
}

#[test]
fn the_readme_has_two_setup_commands_and_ci_runs_only_them() {
    let cmds = setup_commands();
    assert_eq!(cmds.len(), 2, "README.md set-up section: {cmds:?}");
    let (main_job, tests) = (&cmds[0], &cmds[1]);
    // The build needs MuJoCo, OSMesa and libclang (bindgen); both commands
    // install them, so the test command also works on its own.
    for pkg in ["libmujoco-dev", "libosmesa6-dev", "libclang-dev"] {
        assert!(
            apt_packages(main_job).iter().any(|p| p == pkg),
            "main command lacks {pkg}"
        );
        assert!(
            apt_packages(tests).iter().any(|p| p == pkg),
            "test command lacks {pkg}"
        );
    }
    assert!(
        main_job.contains("imstwin run scenarios/"),
        "the main command runs a shipped scenario"
    );
    assert!(
        tests.contains("pip install -r tests/requirements.txt"),
        "the test command installs the test requirements: {tests}"
    );
    assert!(tests.contains("cargo test --release"), "{tests}");
    assert!(tests.contains("pytest"), "{tests}");

    // .ci/run: no install of its own (comments aside).
    let ci = read(&root().join(".ci/run"));
    for (n, line) in ci.lines().enumerate() {
        let code = line.split('#').next().unwrap_or("");
        for word in [
            "apt-get",
            "apt ",
            "pip install",
            "pip3",
            "dpkg -i",
            "cargo install",
        ] {
            assert!(
                !code.contains(word),
                ".ci/run:{}: installs on its own: {line}",
                n + 1
            );
        }
    }
    assert!(
        ci.contains("README.md"),
        ".ci/run reads its commands from the README"
    );
}

#[test]
fn every_debian_package_a_test_asks_for_is_installed_by_the_test_command() {
    let installed = apt_packages(&setup_commands()[1]);
    let mut asked = Vec::new();
    for f in files_with_ext(&root().join("tests"), "rs") {
        for line in read(&f).lines() {
            if let Some(i) = line.find("apt-get install -y ") {
                let rest = &line[i + "apt-get install -y ".len()..];
                for w in rest.split(|c: char| !(c.is_ascii_alphanumeric() || c == '-')) {
                    if w.is_empty() {
                        break;
                    }
                    asked.push((
                        f.file_name().unwrap().to_string_lossy().to_string(),
                        w.to_string(),
                    ));
                }
            }
        }
    }
    assert!(!asked.is_empty(), "the Slurm test names its packages");
    for (file, pkg) in asked {
        assert!(
            installed.contains(&pkg),
            "tests/{file} needs Debian's {pkg}; the README's test command does not install it"
        );
    }
}

/// Import names whose distribution is named otherwise.
const DISTRIBUTION_OF: &[(&str, &str)] = &[
    ("yaml", "pyyaml"),
    ("PIL", "pillow"),
    ("google", "protobuf"),
    ("mcap_protobuf", "mcap-protobuf-support"),
    ("mcap_ros2", "mcap-ros2-support"),
];

#[test]
fn every_python_module_a_test_imports_is_installed_by_the_test_command() {
    let root = root();
    let mut sources: Vec<PathBuf> = Vec::new();
    for dir in ["tests", "python/tests", "examples"] {
        sources.extend(files_with_ext(&root.join(dir), "py"));
    }
    // Modules imported from inside `python3 -c "..."` in the Rust tests.
    let mut inline = String::new();
    for f in files_with_ext(&root.join("tests"), "rs") {
        for line in read(&f).lines() {
            let l = line.trim();
            if let Some(i) = l.find("\"import ") {
                let body: String = l[i + 1..].chars().take_while(|&c| c != '"').collect();
                inline.push_str(&body);
                inline.push('\n');
            }
        }
    }
    // The requirement names the test command gives: tests/requirements.txt
    // and the package's own dependencies.
    let mut provided: Vec<String> = Vec::new();
    for line in read(&root.join("tests/requirements.txt")).lines() {
        let l = line.split('#').next().unwrap().trim();
        if !l.is_empty() {
            provided.push(
                l.split(|c: char| "<>=!~[; ".contains(c))
                    .next()
                    .unwrap()
                    .to_lowercase(),
            );
        }
    }
    let pyproject = read(&root.join("python/pyproject.toml"));
    let deps = pyproject
        .lines()
        .find(|l| l.starts_with("dependencies"))
        .expect("python/pyproject.toml lists its dependencies");
    for part in deps.split('"').skip(1).step_by(2) {
        provided.push(
            part.split(|c: char| "<>=!~[; ".contains(c))
                .next()
                .unwrap()
                .to_lowercase(),
        );
    }

    // Python's own parser collects the top-level names imported.
    let script = r#"
import ast, sys
names = set()
local = set()
for path in sys.argv[1:]:
    local.add(path.rsplit('/', 1)[-1][:-3])
    tree = ast.parse(open(path).read())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split('.')[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split('.')[0])
import re
for line in sys.stdin.read().replace('\\n', '\n').splitlines():
    m = re.match(r'\s*(?:import|from)\s+([A-Za-z_][\w.]*(?:\s*,\s*[A-Za-z_][\w.]*)*)', line)
    if m:
        names.update(n.strip().split('.')[0] for n in m.group(1).split(','))
std = set(sys.stdlib_module_names)
print('\n'.join(sorted(n for n in names if n not in std and n not in local)))
"#;
    let mut child = Command::new("python3")
        .arg("-c")
        .arg(script)
        .args(&sources)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("python3 must be installed");
    use std::io::Write;
    child
        .stdin
        .take()
        .unwrap()
        .write_all(inline.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "the import scan failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let imported = String::from_utf8(out.stdout).unwrap();
    let mut missing = Vec::new();
    for module in imported.lines().filter(|m| *m != "imstwin") {
        let dist = DISTRIBUTION_OF
            .iter()
            .find(|(m, _)| *m == module)
            .map_or(module.to_lowercase(), |(_, d)| d.to_string());
        if !provided.contains(&dist) {
            missing.push(module.to_string());
        }
    }
    assert!(
        missing.is_empty(),
        "tests import {missing:?}, which neither tests/requirements.txt nor python/pyproject.toml provides"
    );
}
