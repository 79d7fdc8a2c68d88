"""Compare the installed distributions with a lock file (``requirements/*.lock``).

    python requirements/drift.py requirements/dev.lock          # print the differences
    python requirements/drift.py requirements/dev.lock --strict # exit 1 if there are any

``make test-latest`` prints them before it runs the suite in drift mode; the test suite's
``tests/test_lock.py`` asserts, in the environment ``make test`` builds, that there are none.
"""

from __future__ import annotations

import argparse
import re
import sys
from importlib import metadata
from pathlib import Path

_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;\\]+)")


def canonical(name: str) -> str:
    """A distribution name as pip compares it (PEP 503)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def locked(path: Path) -> dict[str, str]:
    """``{canonical name: version}`` of every ``name==version`` line of a lock file."""
    pins: dict[str, str] = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        match = _PIN.match(line.strip())
        if match:
            pins[canonical(match.group(1))] = match.group(2)
    return pins


def installed() -> dict[str, str]:
    """``{canonical name: version}`` of every distribution the running Python sees."""
    found: dict[str, str] = {}
    for dist in metadata.distributions():
        name = dist.metadata["Name"]
        if name:
            found.setdefault(canonical(name), dist.version)
    return found


#: installed but never locked: the venv's own installer and the project itself
UNLOCKED = frozenset({"pip", "mmctrl"})


def differences(lock: Path) -> list[tuple[str, str | None, str | None]]:
    """``(name, locked version, installed version)`` for every package that differs."""
    pins, have = locked(lock), installed()
    rows = []
    for name in sorted(set(pins) | set(have)):
        want, got = pins.get(name), have.get(name)
        if want != got and not (want is None and name in UNLOCKED):
            rows.append((name, want, got))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("lock", type=Path)
    parser.add_argument("--strict", action="store_true", help="exit 1 on any difference")
    args = parser.parse_args(argv)
    rows = differences(args.lock)
    if not rows:
        print(f"every installed package is the version in {args.lock}")
        return 0
    print(f"{len(rows)} package(s) differ from {args.lock}:")
    for name, want, got in rows:
        print(f"  {name}: locked {want or '(not locked)'}, installed {got or '(not installed)'}")
    return 1 if args.strict else 0


if __name__ == "__main__":
    sys.exit(main())
