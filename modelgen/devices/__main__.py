"""``python -m modelgen.devices [FORMAT.md]``: rewrite the device-model section of ``cases/FORMAT.md``.

Everything after :data:`modelgen.registry.FORMAT_MARKER` is replaced by
:meth:`modelgen.registry.Registry.markdown` (the part before it is written by
``python -m cases.convert``); ``cases/psse/dyr_targets.json`` (the DYR-name map of the PSS/E
converter) is rewritten from :meth:`modelgen.registry.Registry.dyr_targets`.  Run it after
adding or changing a device model.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import cases
from modelgen.devices import REGISTRY
from modelgen.registry import FORMAT_MARKER


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    path = Path(argv[0]) if argv else Path(cases.__file__).resolve().parent / "FORMAT.md"
    text = path.read_text()
    head = text.split(FORMAT_MARKER)[0].rstrip("\n")
    path.write_text(head + "\n\n" + REGISTRY.markdown() + "\n")
    print(f"{path}: device-model section rewritten ({len(REGISTRY.models())} models)")  # noqa: T201
    if not argv:
        targets = Path(cases.__file__).resolve().parent / "psse" / "dyr_targets.json"
        mapping = REGISTRY.dyr_targets()
        targets.write_text(json.dumps(mapping, indent=1) + "\n")
        print(f"{targets}: DYR-name map of {len(mapping)} models rewritten")  # noqa: T201
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
