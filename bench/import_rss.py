"""Import cost in resident memory: what each module adds to a fresh interpreter, in order.

One child interpreter imports the modules one after the other and reads its own VmRSS from
/proc/self/status before the first and after each import, so every figure is what that module
adds on top of the ones before it (a module's own dependencies already loaded count for
nothing). Anchor, in the same child: the bare interpreter's RSS; `ratio_to_anchor` is the
total over it.

    python bench/import_rss.py [--json] [MODULE ...]

The default chain is a service's floor (numpy, zenoh, msgspec, the service runtime) followed by
the scipy modules the onboard services keep out of their imports.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

DEFAULT_MODULES = (
    "numpy",
    "zenoh",
    "msgspec",
    "shared.mesh.runtime",
    "scipy.special",
    "scipy.optimize",
    "scipy.interpolate",
)

CHILD = """
import importlib, json, sys

def rss_mb():
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")

rows, before = [], rss_mb()
bare = before
for name in sys.argv[1:]:
    importlib.import_module(name)
    after = rss_mb()
    rows.append({"module": name, "adds_mb": round(after - before, 1), "rss_mb": round(after, 1)})
    before = after
print(json.dumps({"bare_rss_mb": round(bare, 1), "imports": rows}))
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="one JSON object")
    parser.add_argument("modules", nargs="*", help="modules in import order (default: see above)")
    args = parser.parse_args()
    modules = args.modules or list(DEFAULT_MODULES)
    child = subprocess.run(
        [sys.executable, "-c", CHILD, *modules], capture_output=True, text=True, check=False
    )
    if child.returncode != 0:
        print(f"import_rss: the child failed: {child.stderr.strip()}", file=sys.stderr)
        return 1
    result = json.loads(child.stdout)
    total = result["imports"][-1]["rss_mb"] if result["imports"] else result["bare_rss_mb"]
    result["anchor"] = "bare interpreter RSS, same child"
    result["ratio_to_anchor"] = round(total / result["bare_rss_mb"], 2)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"bare interpreter: {result['bare_rss_mb']:.1f} MB")
        for row in result["imports"]:
            print(f"+ {row['module']:<24} {row['adds_mb']:6.1f} MB  → {row['rss_mb']:.1f} MB")
        print(f"total / bare: {result['ratio_to_anchor']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
