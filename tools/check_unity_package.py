#!/usr/bin/env python3
"""Checks the Unity package in bindings/csharp (UPM layout), or writes its missing .meta files.

    python3 tools/check_unity_package.py bindings/csharp           # check (tools/check)
    python3 tools/check_unity_package.py bindings/csharp --write   # add missing .meta files

Checks: `package.json` is valid, its `name` is a lower-case reverse-domain name, its `version`
is the workspace's (Cargo.toml), every sample `path` exists; every `.asmdef` is valid JSON; and
every file and folder Unity imports (all but those inside a folder whose name ends in `~`, which
Unity ignores) has a `.meta` beside it with a GUID of 32 hex digits, unique in the package, and
no `.meta` is left without its asset. A package installed from git is immutable in Unity, so
the `.meta` files must come with it (Unity would otherwise warn and give the assets new GUIDs
in every project). New metas get the MD5 of the package-relative path as GUID: stable, and
unique for distinct paths.
"""

import hashlib
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

FOLDER_META = """fileFormatVersion: 2
guid: {guid}
folderAsset: yes
DefaultImporter:
  externalObjects: {{}}
  userData: 
  assetBundleName: 
  assetBundleVariant: 
"""
IMPORTERS = {
    ".cs": "MonoImporter:\n  externalObjects: {}\n  serializedVersion: 2\n  defaultReferences: []\n"
    "  executionOrder: 0\n  icon: {instanceID: 0}\n  userData: \n  assetBundleName: \n"
    "  assetBundleVariant: \n",
    ".asmdef": "AssemblyDefinitionImporter:\n  externalObjects: {}\n  userData: \n"
    "  assetBundleName: \n  assetBundleVariant: \n",
}
TEXT_IMPORTER = ("TextScriptImporter:\n  externalObjects: {}\n  userData: \n  assetBundleName: \n"
                 "  assetBundleVariant: \n")


def imported(pkg):
    """Every path Unity imports, relative to `pkg`, sorted (folders and files, no .meta)."""
    out = []
    for p in sorted(pkg.rglob("*")):
        rel = p.relative_to(pkg)
        if any(part.endswith("~") or part.startswith(".") for part in rel.parts):
            continue
        if p.suffix == ".meta":
            continue
        out.append(rel)
    return out


def meta_text(pkg, rel):
    guid = hashlib.md5(rel.as_posix().encode()).hexdigest()
    if (pkg / rel).is_dir():
        return FOLDER_META.format(guid=guid)
    importer = IMPORTERS.get(rel.suffix, TEXT_IMPORTER)
    return f"fileFormatVersion: 2\nguid: {guid}\n{importer}"


def workspace_version():
    text = (ROOT / "Cargo.toml").read_text()
    section = text.split("[workspace.package]", 1)[1]
    return re.search(r'^version = "([^"]+)"', section, re.M).group(1)


def check(pkg, write):
    errors = []
    manifest = json.loads((pkg / "package.json").read_text())
    if not re.fullmatch(r"[a-z0-9-]+(\.[a-z0-9-]+){2,}", manifest.get("name", "")):
        errors.append(f"package.json: name {manifest.get('name')!r} is not a reverse-domain name")
    if manifest.get("version") != workspace_version():
        errors.append(f"package.json: version {manifest.get('version')} is not the workspace's "
                      f"{workspace_version()}")
    for key in ("displayName", "unity", "description"):
        if not manifest.get(key):
            errors.append(f"package.json: `{key}` missing")
    for s in manifest.get("samples", []):
        if not (pkg / s["path"]).is_dir():
            errors.append(f"package.json: sample path {s['path']} not found")
    for asmdef in pkg.rglob("*.asmdef"):
        json.loads(asmdef.read_text())
    guids = {}
    for rel in imported(pkg):
        meta = pkg / (str(rel) + ".meta")
        if not meta.is_file():
            if write:
                meta.write_text(meta_text(pkg, rel))
                print(f"wrote {meta.relative_to(ROOT)}")
            else:
                errors.append(f"{rel}: no .meta (run: python3 tools/check_unity_package.py {pkg.relative_to(ROOT)} --write)")
                continue
        m = re.search(r"^guid: ([0-9a-f]{32})$", meta.read_text(), re.M)
        if not m:
            errors.append(f"{rel}.meta: no guid of 32 hex digits")
            continue
        if m.group(1) in guids:
            errors.append(f"{rel}.meta: guid also used by {guids[m.group(1)]}")
        guids[m.group(1)] = rel
    for meta in pkg.rglob("*.meta"):
        rel = meta.relative_to(pkg)
        if any(part.endswith("~") for part in rel.parts):
            continue
        if not meta.with_suffix("").exists():
            errors.append(f"{rel}: its asset does not exist")
    for e in errors:
        print(f"error: {e}", file=sys.stderr)
    if not errors:
        print(f"unity package {manifest['name']} {manifest['version']}: {len(guids)} assets, "
              f"each with a .meta and a unique GUID; {len(manifest.get('samples', []))} sample(s)")
    return not errors


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    if len(args) != 1:
        sys.exit(__doc__)
    pkg = (Path.cwd() / args[0]).resolve()
    sys.exit(0 if check(pkg, "--write" in sys.argv) else 1)
