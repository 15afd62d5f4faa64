//! `include/aagc.h` is what cbindgen makes of this crate, and its version macros are the
//! crate's version.
//!
//! Refresh the committed header: `AAGC_UPDATE_HEADER=1 cargo test -p aagc-ffi --test header`.

use std::path::PathBuf;

fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn header_path() -> PathBuf {
    crate_dir().join("../../include/aagc.h")
}

/// The header cbindgen generates now, in memory.
fn generate() -> String {
    let dir = crate_dir();
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("cbindgen.toml");
    let bindings = cbindgen::Builder::new()
        .with_crate(&dir)
        .with_config(config)
        .generate()
        .expect("cbindgen generates the header");
    let mut out = Vec::new();
    bindings.write(&mut out);
    String::from_utf8(out).expect("the header is UTF-8")
}

#[test]
fn header_is_up_to_date() {
    let fresh = generate();
    let path = header_path();
    if std::env::var_os("AAGC_UPDATE_HEADER").is_some() {
        std::fs::write(&path, &fresh).expect("write include/aagc.h");
        eprintln!("wrote {}", path.display());
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    if committed != fresh {
        let line = committed
            .lines()
            .zip(fresh.lines())
            .position(|(a, b)| a != b)
            .map_or_else(|| "the end".to_string(), |i| format!("line {}", i + 1));
        panic!(
            "{} is stale (first difference at {line}): regenerate it with \
             `AAGC_UPDATE_HEADER=1 cargo test -p aagc-ffi --test header` and commit it",
            path.display()
        );
    }
}

/// The value of `#define NAME <value>` in `header`.
fn define(header: &str, name: &str) -> Option<String> {
    header.lines().find_map(|l| {
        let mut it = l.split_whitespace();
        (it.next() == Some("#define") && it.next() == Some(name))
            .then(|| it.collect::<Vec<_>>().join(" "))
    })
}

#[test]
fn header_version_macros_are_the_crate_version() {
    let header = std::fs::read_to_string(header_path()).expect("include/aagc.h");
    // Read the version from Cargo.toml itself (the workspace's, which the crate inherits),
    // not from the constants the header was generated from.
    let manifest = std::fs::read_to_string(crate_dir().join("../../Cargo.toml")).unwrap();
    let version = manifest
        .lines()
        .skip_while(|l| l.trim() != "[workspace.package]")
        .find_map(|l| l.trim().strip_prefix("version = "))
        .map(|v| v.trim_matches('"').to_string())
        .expect("[workspace.package] version in Cargo.toml");
    assert_eq!(version, env!("CARGO_PKG_VERSION"));
    let want: Vec<&str> = version.split('.').collect();
    for (name, want) in [
        "AAGC_VERSION_MAJOR",
        "AAGC_VERSION_MINOR",
        "AAGC_VERSION_PATCH",
    ]
    .iter()
    .zip(&want)
    {
        assert_eq!(define(&header, name).as_deref(), Some(*want), "{name}");
    }
}

#[test]
fn header_names_every_exported_function() {
    // Every `#[unsafe(no_mangle)]` function of the crate appears in the header (cbindgen
    // skips items it cannot translate, silently).
    let header = generate();
    let src = crate_dir().join("src");
    let mut names = Vec::new();
    for entry in std::fs::read_dir(&src).unwrap() {
        let text = std::fs::read_to_string(entry.unwrap().path()).unwrap();
        let mut lines = text.lines();
        while let Some(l) = lines.next() {
            if l.trim() == "#[unsafe(no_mangle)]" {
                let sig = lines.next().unwrap_or_default();
                let name = sig
                    .split("fn ")
                    .nth(1)
                    .and_then(|s| s.split('(').next())
                    .unwrap_or_default()
                    .to_string();
                names.push(name);
            }
        }
    }
    assert!(names.len() >= 20, "found only {names:?}");
    for n in &names {
        assert!(n.starts_with("aagc_"), "{n} lacks the aagc_ prefix");
        let declared = header.contains(&format!(" {n}(")) || header.contains(&format!("*{n}("));
        assert!(declared, "{n} is missing from the header");
    }
}
