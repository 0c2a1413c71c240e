"""`python -m tools.golden_hashes [--write]`: the flight's fingerprint, for refactors.

Flies the default hover (seed 7, the embedded paper configuration, `DURATION_S` of session
time) in-process and in lockstep and prints the sha256 of `truth.csv` and `modem.tlog` of
each. `tests/integration/test_golden_hashes.py` pins these: a change that is meant to leave
the flight alone (a redesign step) must leave them as they are; a change that is meant to
alter the flight re-pins them with `--write` (which rewrites the test's pinned block and
records the commit the hashes were taken at).
"""

from __future__ import annotations

import argparse
import hashlib
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TEST_MODULE = ROOT / "tests" / "integration" / "test_golden_hashes.py"
DURATION_S = 10.0
SEED = 7
FILES = ("truth.csv", "modem.tlog")
MODES = ("inprocess", "lockstep")


def overrides(duration_s: float = DURATION_S, seed: int = SEED) -> list[str]:
    """The `--set` overrides of the pinned hover (everything else: the defaults)."""
    return [f"session.duration_s={duration_s}", f"session.seed={seed}"]


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def fly(mode: str, out: Path, duration_s: float = DURATION_S, seed: int = SEED) -> None:
    """One pinned hover into `out` (in-process or lockstep)."""
    if mode == "inprocess":
        from tools.config import load_config
        from tools.session import InProcessSession

        InProcessSession(load_config(overrides=overrides(duration_s, seed)), out).run()
    elif mode == "lockstep":
        from tools.two_process import run_two_process

        run_two_process("lockstep", out, None, overrides(duration_s, seed), gcs="")
    else:
        raise ValueError(f"mode must be one of {MODES}, not {mode!r}")


def hashes(modes: tuple[str, ...] = MODES, duration_s: float = DURATION_S,
           seed: int = SEED) -> dict[str, dict[str, str]]:
    """{mode: {file: sha256}} of the pinned hover in each mode."""
    out: dict[str, dict[str, str]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for mode in modes:
            d = Path(tmp) / mode
            fly(mode, d, duration_s, seed)
            out[mode] = {name: sha256(d / name) for name in FILES}
    return out


def current_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, check=True,
                              capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def pinned_block(values: dict[str, dict[str, str]], commit: str) -> str:
    """The Python text between the test module's BEGIN/END markers."""
    lines = [f'PINNED_AT = "{commit}"', "GOLDEN = {"]
    for mode, files in values.items():
        lines.append(f'    "{mode}": {{')
        lines += [f'        "{name}": "{h}",' for name, h in files.items()]
        lines.append("    },")
    lines.append("}")
    return "\n".join(lines)


def write_pinned(values: dict[str, dict[str, str]], commit: str,
                 path: Path = TEST_MODULE) -> None:
    """Rewrite the pinned block of the test module."""
    text = path.read_text(encoding="utf-8")
    pat = re.compile(r"(# BEGIN GOLDEN[^\n]*\n).*?(\n# END GOLDEN)", re.S)
    if not pat.search(text):
        raise RuntimeError(f"{path}: no '# BEGIN GOLDEN … # END GOLDEN' block")
    path.write_text(pat.sub(lambda m: m.group(1) + pinned_block(values, commit) + m.group(2),
                            text), encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--write", action="store_true",
                    help=f"re-pin: rewrite the block in {TEST_MODULE.relative_to(ROOT)}")
    args = ap.parse_args(argv)
    values = hashes()
    commit = current_commit()
    print(pinned_block(values, commit))
    for mode in MODES[1:]:
        if values[mode] != values[MODES[0]]:
            print(f"WARNING: {mode} differs from {MODES[0]} (they must be bit-identical)",
                  file=sys.stderr)
    if args.write:
        write_pinned(values, commit)
        print(f"written to {TEST_MODULE}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
