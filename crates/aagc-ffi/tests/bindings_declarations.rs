//! The hand-written declarations of the bindings cannot drift from the header: every function
//! of `include/aagc.h` is declared in `bindings/python/aagc/_capi.py` (ctypes prototypes) and
//! `bindings/csharp/Runtime/Aagc.cs` (P/Invoke), with the same number of parameters and the same kind
//! of each parameter and of the result (a pointer, `double`, `uint32_t`, `int32_t`, `size_t`),
//! no binding declares a function the header lacks, and both status enums hold the header's
//! `AagcStatus` values. (`include/aagc.h` itself is checked against the Rust source by
//! `tests/header.rs`; the struct layouts by each binding's own test.)
//!
//! Why hand-written declarations with this test, and not generated ones: docs/decisions.md,
//! "Bindings that cannot drift".

use std::collections::BTreeMap;
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// The kind of a parameter or result, as a C ABI sees it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Pointer,
    F64,
    U32,
    I32,
    Usize,
    /// `enum AagcStatus` (an `int`-sized enum).
    Status,
    Void,
}

/// A function: its result and parameters.
#[derive(Debug, PartialEq, Eq)]
struct Sig {
    result: Kind,
    params: Vec<Kind>,
}

fn c_kind(ty: &str) -> Kind {
    let ty = ty.trim();
    if ty.contains('*') {
        return Kind::Pointer;
    }
    match ty.trim_start_matches("const ") {
        "double" => Kind::F64,
        "uint32_t" => Kind::U32,
        "int32_t" => Kind::I32,
        "size_t" => Kind::Usize,
        "enum AagcStatus" => Kind::Status,
        "void" => Kind::Void,
        other => panic!("include/aagc.h: unknown C type `{other}`"),
    }
}

/// Every function prototype of the header (declarations at column 0 that end in `);`).
fn header_functions() -> BTreeMap<String, Sig> {
    let header = read("include/aagc.h");
    let mut out = BTreeMap::new();
    let mut decl = String::new();
    for line in header.lines() {
        let starts = !line.starts_with([' ', '*', '/', '#', '}', '{']) && line.contains("aagc_");
        if decl.is_empty() && !(starts && line.contains('(')) {
            continue;
        }
        decl.push_str(line.trim());
        decl.push(' ');
        if !line.trim_end().ends_with(");") {
            continue;
        }
        let (head, rest) = decl
            .split_once('(')
            .expect("a prototype has a parameter list");
        let name_at = head
            .rfind(|c: char| !(c.is_alphanumeric() || c == '_'))
            .unwrap()
            + 1;
        let (result, name) = head.split_at(name_at);
        let params = rest.trim().trim_end_matches(");").trim();
        let params = if params == "void" || params.is_empty() {
            Vec::new()
        } else {
            params
                .split(',')
                .map(|p| {
                    // Drop the parameter's name: the last identifier (a `*` stays with the type).
                    let p = p.trim();
                    let cut = p
                        .rfind(|c: char| !(c.is_alphanumeric() || c == '_'))
                        .unwrap_or(0);
                    c_kind(&p[..=cut])
                })
                .collect()
        };
        let result = c_kind(result);
        out.insert(name.trim().to_string(), Sig { result, params });
        decl.clear();
    }
    assert!(
        out.len() > 20,
        "only {} prototypes found in the header",
        out.len()
    );
    out
}

fn python_kind(ty: &str) -> Kind {
    match ty.trim() {
        "c_double" => Kind::F64,
        "c_uint32" => Kind::U32,
        "c_int32" => Kind::I32,
        "c_size_t" => Kind::Usize,
        "status" => Kind::Status,
        "None" => Kind::Void,
        t if t.starts_with("POINTER(") || ["Handle", "c_char_p", "out_handle"].contains(&t) => {
            Kind::Pointer
        }
        other => panic!("bindings/python/aagc/_capi.py: unknown ctypes type `{other}`"),
    }
}

/// The `protos` table of `_capi.py`: `"aagc_x": (RESULT, [ARGS...]),`, possibly over lines.
fn python_functions() -> BTreeMap<String, Sig> {
    let src = read("bindings/python/aagc/_capi.py");
    let table = src
        .split_once("protos = {")
        .expect("_capi.py has a `protos = {` table")
        .1
        .split_once("\n    }")
        .expect("the table ends")
        .0;
    let mut out = BTreeMap::new();
    for entry in table.split("\"aagc_").skip(1) {
        let (name, rest) = entry.split_once("\":").expect("\"name\": (...)");
        let body: String = rest.split_whitespace().collect::<Vec<_>>().join(" ");
        let body = body.trim().trim_start_matches('(');
        let (result, args) = body.split_once(',').expect("(result, [args])");
        let args = args.trim();
        let args = &args[args.find('[').expect("[") + 1..args.rfind(']').expect("]")];
        let params = args
            .split(',')
            .map(str::trim)
            .filter(|a| !a.is_empty())
            .map(python_kind)
            .collect();
        out.insert(
            format!("aagc_{name}"),
            Sig {
                result: python_kind(result),
                params,
            },
        );
    }
    out
}

fn csharp_kind(param: &str) -> Kind {
    // Without attributes (`[In]`, `[Out]`) and the parameter's name.
    let mut p = param.trim();
    while let Some(rest) = p.strip_prefix('[') {
        p = rest.split_once(']').map_or("", |(_, r)| r).trim();
    }
    let mut words: Vec<&str> = p.split_whitespace().collect();
    if words.len() > 1 {
        words.pop();
    }
    match words.as_slice() {
        ["ref" | "out", ..] => Kind::Pointer,
        [t] if t.ends_with("[]") || t.ends_with("Handle") || *t == "IntPtr" || *t == "string" => {
            Kind::Pointer
        }
        ["double"] => Kind::F64,
        ["uint"] => Kind::U32,
        ["int"] => Kind::I32,
        ["UIntPtr"] => Kind::Usize,
        ["Status"] => Kind::Status,
        ["void"] => Kind::Void,
        other => panic!("bindings/csharp/Runtime/Aagc.cs: unknown parameter `{param}` ({other:?})"),
    }
}

/// Every `static extern` of `Aagc.cs`, by its entry point (`EntryPoint = "…"` or its name);
/// an entry point declared twice (two C# overloads of one C function) is checked twice.
fn csharp_functions() -> Vec<(String, Sig)> {
    let src = read("bindings/csharp/Runtime/Aagc.cs");
    let mut out = Vec::new();
    let mut entry: Option<String> = None;
    for line in src.lines().map(str::trim) {
        if line.starts_with("[DllImport") {
            entry = line
                .split_once("EntryPoint = \"")
                .map(|(_, r)| r.split('"').next().unwrap_or_default().to_string());
            continue;
        }
        let Some(decl) = line.strip_prefix("public static extern ") else {
            continue;
        };
        let (head, params) = decl.split_once('(').expect("extern with parameters");
        let (result, name) = head.rsplit_once(' ').expect("result and name");
        let params = params.trim_end_matches(");");
        let params = params
            .split(',')
            .filter(|p| !p.trim().is_empty())
            .map(csharp_kind)
            .collect();
        let name = entry.take().unwrap_or_else(|| name.to_string());
        out.push((
            name,
            Sig {
                result: csharp_kind(&format!("{result} r")),
                params,
            },
        ));
    }
    out
}

#[test]
fn python_declarations_match_the_header() {
    let header = header_functions();
    let py = python_functions();
    for (name, sig) in &header {
        let got = py
            .get(name)
            .unwrap_or_else(|| panic!("_capi.py does not declare `{name}` (add it to `protos`)"));
        assert_eq!(got, sig, "_capi.py's `{name}` differs from include/aagc.h");
    }
    for name in py.keys() {
        assert!(
            header.contains_key(name),
            "_capi.py declares `{name}`, which the header lacks"
        );
    }
}

#[test]
fn csharp_declarations_match_the_header() {
    let header = header_functions();
    let cs = csharp_functions();
    for (name, sig) in &cs {
        let want = header
            .get(name)
            .unwrap_or_else(|| panic!("Aagc.cs declares `{name}`, which the header lacks"));
        assert_eq!(sig, want, "Aagc.cs's `{name}` differs from include/aagc.h");
    }
    for name in header.keys() {
        assert!(
            cs.iter().any(|(n, _)| n == name),
            "Aagc.cs does not declare `{name}` (add a DllImport to `Native`)"
        );
    }
}

/// `NAME = VALUE` pairs of the first enum body after `marker` in `src`, with the names
/// normalised to upper snake case without the `AAGC_` prefix.
fn enum_values(src: &str, marker: &str, end: &str) -> BTreeMap<String, i64> {
    let body = src
        .split_once(marker)
        .unwrap_or_else(|| panic!("`{marker}` not found"))
        .1
        .split_once(end)
        .expect("enum end")
        .0;
    body.lines()
        .filter_map(|l| {
            let (name, value) = l.trim().trim_end_matches(',').split_once('=')?;
            let value = value.trim().parse::<i64>().ok()?;
            let name = name.trim().trim_start_matches("AAGC_");
            // CamelCase (C#) to UPPER_SNAKE; upper-case names stay.
            let camel = name.chars().any(|c| c.is_ascii_lowercase());
            let mut upper = String::new();
            for (i, c) in name.chars().enumerate() {
                if camel && c.is_ascii_uppercase() && i > 0 {
                    upper.push('_');
                }
                upper.push(c.to_ascii_uppercase());
            }
            Some((upper, value))
        })
        .collect()
}

#[test]
fn status_enums_match_the_header() {
    let header = enum_values(&read("include/aagc.h"), "typedef enum AagcStatus {", "}");
    assert!(header.len() >= 10, "{header:?}");
    let py = enum_values(
        &read("bindings/python/aagc/__init__.py"),
        "class Status(enum.IntEnum):",
        "\n\n\n",
    );
    let cs = enum_values(
        &read("bindings/csharp/Runtime/Aagc.cs"),
        "public enum Status : int",
        "}",
    );
    assert_eq!(py, header, "Python's Status differs from AagcStatus");
    assert_eq!(cs, header, "C#'s Status differs from AagcStatus");
}
