"""``wovenscan init FOLDER``: write a starter ``scene.toml`` from the files found."""

from __future__ import annotations

HELP = "write a starter scene.toml for a scan folder from the files it holds"


def add_arguments(parser) -> None:
    parser.add_argument("folder", help="scan folder")
    parser.add_argument("--force", action="store_true", help="overwrite an existing scene.toml")
    parser.add_argument("--stdout", action="store_true", help="print the manifest instead of writing it")


def run(args) -> int:
    import sys
    from pathlib import Path

    from ..errors import ManifestError
    from ..files import write_text_atomic
    from ..io.manifest import MANIFEST_NAME
    from ..io.scene import starter_manifest

    folder = Path(args.folder)
    target = folder / MANIFEST_NAME
    if target.exists() and not (args.force or args.stdout):
        raise ManifestError(f"{target}: already exists; not overwritten (use --force to replace it)")
    draft = starter_manifest(folder)
    if args.stdout:
        sys.stdout.write(draft.text)
        return 0
    write_text_atomic(target, draft.text)
    n_scans = len(draft.doc.get("scans", []))
    fd = "yes" if "force_displacement" in draft.doc else "no"
    print(f"wrote {target}: {n_scans} scan(s), force-displacement table: {fd}")
    for note in draft.notes:
        print(f"note: {note}")
    print(f"edit the lines marked 'check'/'TODO', then run: wovenscan check {folder}")
    return 0
