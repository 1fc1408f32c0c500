#!/usr/bin/env python3
"""Check that every vcan test collected on the host passed in a pytest junit.xml.

    check_junit.py --expected COLLECTED.txt [--allow-skips] JUNIT.xml

COLLECTED.txt is the output of ``pytest -m vcan --collect-only -q tests/vcan`` (its node ids, one a
line, up to the first blank line). The check passes only when the junit file exists, parses, and
holds exactly those tests, each one passed: none failed, errored, skipped or missing, and none that
the host did not collect. A pytest exit status of 0 alone cannot show that (a run where every test
skipped also exits 0), which is why the vcan stage counts. ``--allow-skips`` (a laptop without vcan)
also accepts skipped tests, but still no failed, errored or missing one.

Prints one line: ``vcan: junit: …`` when the check passes (exit 0), ``vcan: error: junit …`` when it
does not (exit 1); a usage or input error prints ``error: …`` and exits 2.
"""

from __future__ import annotations

import argparse
import re
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

# Far above any real junit.xml of this suite (a few kB): a bound on the work, not a limit in practice.
MAX_BYTES = 64 * 1024 * 1024
# How many names a one-line message lists before "…".
MAX_NAMES = 4


class UsageError(Exception):
    """Bad arguments or an unreadable expected-tests file: exit 2."""


def junit_key(nodeid: str) -> tuple[str, str]:
    """The (classname, name) pytest's junitxml plugin writes for a node id (its mangle_test_address).

    ``tests/vcan/test_a.py::TestX::test_b[p::q]`` → (``tests.vcan.test_a.TestX``, ``test_b[p::q]``).
    """
    path, bracket, params = nodeid.partition("[")
    names = path.split("::")
    names[0] = re.sub(r"\.py$", "", names[0].replace("/", "."))
    names[-1] += bracket + params
    return ".".join(names[:-1]), names[-1]


def parse_collected(text: str) -> list[str]:
    """The node ids in ``pytest --collect-only -q`` output: the first block of lines, before the summary."""
    ids: list[str] = []
    for line in text.splitlines():
        if not line.strip():
            break
        if "::" in line and not line[0].isspace():
            ids.append(line.strip())
    return ids


@dataclass
class Outcomes:
    passed: set[tuple[str, str]] = field(default_factory=set)
    skipped: set[tuple[str, str]] = field(default_factory=set)
    failed: set[tuple[str, str]] = field(default_factory=set)  # failure or error (in call, setup or teardown)


def read_junit(path: Path) -> Outcomes:
    """Each testcase's outcome; raises ValueError (with the reason) if the file is missing or unreadable."""
    try:
        size = path.stat().st_size
    except OSError as err:
        raise ValueError(f"{path} missing ({err.strerror})") from None
    if size > MAX_BYTES:
        raise ValueError(f"{path} is {size} bytes, over the {MAX_BYTES}-byte bound")
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as err:
        raise ValueError(f"{path} is not readable junit XML ({err})") from None
    out = Outcomes()
    for case in root.iter("testcase"):
        key = (case.get("classname", ""), case.get("name", ""))
        tags = {child.tag for child in case}
        if tags & {"failure", "error"}:
            out.failed.add(key)
        elif "skipped" in tags:
            out.skipped.add(key)
        else:
            out.passed.add(key)
    # A teardown error is reported as a second testcase of the same name: failed wins over passed.
    out.passed -= out.failed
    out.skipped -= out.failed
    out.passed -= out.skipped
    return out


def _names(keys: set[tuple[str, str]], ids: dict[tuple[str, str], str]) -> str:
    shown = sorted(ids.get(k, f"{k[0]}::{k[1]}") for k in keys)
    more = len(shown) - MAX_NAMES
    return ", ".join(shown[:MAX_NAMES]) + (f", … ({more} more)" if more > 0 else "")


def verdict(expected_ids: list[str], junit: Path, allow_skips: bool) -> tuple[bool, str]:
    """(passed, the one line to print)."""
    if not expected_ids:
        return False, "vcan: error: junit check: the host collected no vcan tests, so none can have passed"
    ids = {junit_key(i): i for i in expected_ids}
    try:
        got = read_junit(junit)
    except ValueError as err:
        return False, f"vcan: error: junit {err}: no evidence that the {len(ids)} vcan tests ran"
    expected = set(ids)
    seen = got.passed | got.skipped | got.failed
    passed, skipped, failed = got.passed & expected, got.skipped & expected, got.failed & expected
    missing, unexpected = expected - seen, seen - expected
    problems: list[str] = []
    if failed:
        problems.append(f"failed: {_names(failed, ids)}")
    if skipped and not allow_skips:
        problems.append(f"skipped: {_names(skipped, ids)}")
    if missing:
        problems.append(f"not run: {_names(missing, ids)}")
    if unexpected:
        problems.append(f"not collected on the host: {_names(unexpected, ids)}")
    n = len(expected)
    if problems:
        return False, f"vcan: error: junit: {len(passed)} of {n} expected vcan tests passed ({'; '.join(problems)})"
    if skipped:
        return True, f"vcan: junit: {len(passed)} of {n} expected vcan tests passed, {len(skipped)} skipped"
    return True, f"vcan: junit: {len(passed)} of {n} expected vcan tests passed"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("junit", type=Path, help="the junit.xml pytest wrote")
    parser.add_argument("--expected", type=Path, required=True, help="`pytest --collect-only -q` output")
    parser.add_argument("--allow-skips", action="store_true", help="accept skipped tests (not in CI)")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed its usage line
        return 2 if exc.code else 0
    try:
        try:
            text = args.expected.read_text(errors="replace")
        except OSError as err:
            raise UsageError(f"cannot read {args.expected}: {err.strerror}") from None
        ok, line = verdict(parse_collected(text), args.junit, args.allow_skips)
    except UsageError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(line)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
