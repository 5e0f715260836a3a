"""``wovenscan check FOLDER``: validate a scan folder's manifest and files (no computing)."""

from __future__ import annotations

HELP = "validate a scan folder: scene.toml and the files it lists (headers and counts only)"


def add_arguments(parser) -> None:
    parser.add_argument("folder", help="scan folder (or its scene.toml)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def _summary(chk) -> str:
    m = chk.manifest
    p = m.prototype
    what = p.corner or p.assembly
    lines = [
        f"scene:      {m.name} ({m.path})",
        f"prototype:  {what}, {'woven' if p.woven else 'continuous'}, "
        f"{p.ribbons.count} ribbons/group {p.ribbons.width:g} x {p.ribbons.thickness:g} mm, "
        f"gap {p.ribbons.gap:g} mm, pins {p.pins}",
        f"material:   E {p.material.E:g} MPa, nu {p.material.nu:g}, sigma_y {p.material.sigma_y:g} MPa",
    ]
    if isinstance(p.patch_lengths, float):
        lines.append(f"patches:    every side {p.patch_lengths:g} mm")
    elif p.patch_lengths:
        rows = "; ".join(f"P{i + 1} {a:g} x {b:g}" for i, (a, b) in enumerate(p.patch_lengths))
        lines.append(f"patches:    {rows} mm")
    lines.append(f"analyses:   {', '.join(m.analyses) or 'none'}"
                 + (f"; options {m.options}" if m.options else ""))
    for f in chk.files:
        if f.role == "patch lengths":
            lines.append(f"  [{'ok' if f.ok else 'ERROR'}] prototype: patch lengths "
                         + ("compatible" if f.ok else "incompatible (see below)"))
            continue
        counts = []
        if f.n_points is not None:
            counts.append(f"{f.n_points} {'rows' if f.role == 'force-displacement' else 'points'}")
        if f.n_faces is not None:
            counts.append(f"{f.n_faces} faces")
        status = "ok" if f.ok else "ERROR"
        detail = ", ".join(counts) if f.ok else f.problem
        lines.append(f"  [{status}] {f.name}: {f.role}, {f.format or '?'}, {f.bytes} bytes"
                     + (f", {detail}" if detail else ""))
    return "\n".join(lines)


def run(args) -> int:
    import sys
    from dataclasses import asdict

    from .. import geometry  # noqa: F401 - registers the prototype checks (patch lengths)
    from ..files import to_json
    from ..io.scene import check_scene

    chk = check_scene(args.folder)
    if args.json:
        sys.stdout.write(to_json({"ok": chk.ok, "manifest": chk.manifest.as_dict(),
                                  "files": [asdict(f) for f in chk.files], "warnings": chk.warnings}))
    else:
        print(_summary(chk))
        for w in chk.warnings:
            print(f"warning: {w}", file=sys.stderr)
    for prob in chk.problems:
        print(f"error: {prob}", file=sys.stderr)
    if chk.ok and not args.json:
        print(f"ok: {len(chk.files)} file(s) checked")
    return 0 if chk.ok else 2
