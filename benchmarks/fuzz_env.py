"""Run the env's property tests (tests/test_properties.py) at scale: 10,000 random configurations and
action sequences of one vessel and 5,000 of a two-vessel fleet by default.

    python benchmarks/fuzz_env.py                  # about 20 CPU minutes
    python benchmarks/fuzz_env.py --examples 2000

Prints pytest's summary; a failure shows hypothesis's smallest failing example.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--examples", type=int, default=10_000, help="examples per single-vessel property")
    args = parser.parse_args()
    if args.examples < 1:
        parser.error(f"--examples must be >= 1, got {args.examples}")
    env = {**os.environ, "HYPOTHESIS_PROFILE": "fuzz", "SB3_OCEAN_FUZZ_EXAMPLES": str(args.examples)}
    tests = Path(__file__).resolve().parents[1] / "tests" / "test_properties.py"
    return subprocess.call(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(tests)], env=env
    )


if __name__ == "__main__":
    raise SystemExit(main())
