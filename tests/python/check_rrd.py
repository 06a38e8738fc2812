#!/usr/bin/env python3
"""Checks an .rrd with the rerun CLI of the PyPI rerun-sdk (same version as the crate).

Usage: check_rrd.py RERUN_CLI FILE.rrd ENTITY...

`rerun rrd verify` must report exactly one file verified (it exits 0 with "0 files verified" on
input that is not an RRD at all), and `rerun rrd print` must list every ENTITY path given.
Prints the entity paths found with their components, one per line.
"""
import re
import subprocess
import sys


def main():
    cli, rrd, wanted = sys.argv[1], sys.argv[2], sys.argv[3:]
    verify = subprocess.run([cli, "rrd", "verify", rrd], capture_output=True, text=True)
    output = verify.stdout + verify.stderr
    if verify.returncode != 0:
        raise AssertionError(f"rerun rrd verify exited {verify.returncode}: {output[-2000:]}")
    counts = re.findall(r"(\d+) files? verified without error", output)
    if counts != ["1"]:
        raise AssertionError(f"rerun rrd verify did not verify exactly one file: {output[-2000:]}")
    print("rerun rrd verify: 1 file verified without error")

    printed = subprocess.run([cli, "rrd", "print", rrd], capture_output=True, text=True)
    if printed.returncode != 0:
        raise AssertionError(f"rerun rrd print exited {printed.returncode}: {printed.stderr[-2000:]}")
    entities = {}
    for match in re.finditer(r"- (/\S*) - data columns: \[([^\]]*)\]", printed.stdout):
        entities.setdefault(match.group(1), set()).update(match.group(2).split())
    for path in sorted(entities):
        print(f"entity {path}: {' '.join(sorted(entities[path]))}")
    missing = [w for w in wanted if w not in entities]
    if missing:
        raise AssertionError(f"entities missing from the rrd: {missing}; found {sorted(entities)}")


if __name__ == "__main__":
    try:
        main()
    except AssertionError as e:
        print(f"MISMATCH: {e}", file=sys.stderr)
        sys.exit(1)
