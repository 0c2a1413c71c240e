"""The flight's fingerprint: truth.csv and modem.tlog of the default hover, pinned.

A redesign step (issue 13's vehicle composition, say) must not change what the aircraft does:
the default 10 s hover (seed 7, the embedded paper configuration) gives the same `truth.csv`
and `modem.tlog`, byte for byte, in-process and in lockstep, as at the commit the hashes were
taken at (`PINNED_AT`). A change that is *meant* to alter the flight re-pins them:

    .venv/bin/python -m tools.golden_hashes --write
"""

from __future__ import annotations

import pytest

from tools import golden_hashes as gh

# BEGIN GOLDEN (written by `python -m tools.golden_hashes --write`)
PINNED_AT = "eec4033"
GOLDEN = {
    "inprocess": {
        "truth.csv": "8c1d9d0cbe8dfd4ec20781a5eae3f2970cd4f11674417274de66e198c291b983",
        "modem.tlog": "d874a83fe66939652a6b996da69a07c5fdd591ab1f0af3f49528835099a99416",
    },
    "lockstep": {
        "truth.csv": "8c1d9d0cbe8dfd4ec20781a5eae3f2970cd4f11674417274de66e198c291b983",
        "modem.tlog": "d874a83fe66939652a6b996da69a07c5fdd591ab1f0af3f49528835099a99416",
    },
}
# END GOLDEN


@pytest.mark.parametrize("mode", gh.MODES)
def test_default_hover_logs_match_the_pinned_hashes(mode, tmp_path):
    gh.fly(mode, tmp_path)
    got = {name: gh.sha256(tmp_path / name) for name in gh.FILES}
    assert got == GOLDEN[mode], (
        f"the {mode} hover's logs differ from those pinned at {PINNED_AT}: the flight changed "
        "(re-pin with `python -m tools.golden_hashes --write` only if that was intended)")


def test_another_seed_changes_the_hashes(tmp_path):
    """The fingerprint can fail: a different seed flies a different flight."""
    gh.fly("inprocess", tmp_path, duration_s=2.0, seed=8)
    assert gh.sha256(tmp_path / "truth.csv") != GOLDEN["inprocess"]["truth.csv"]


def test_write_pinned_rewrites_only_the_block(tmp_path):
    module = tmp_path / "m.py"
    module.write_text("x = 1\n# BEGIN GOLDEN\nold\n# END GOLDEN\ny = 2\n", encoding="utf-8")
    gh.write_pinned({"inprocess": {"truth.csv": "ab"}}, "c0ffee", module)
    text = module.read_text(encoding="utf-8")
    assert text.startswith("x = 1\n# BEGIN GOLDEN\nPINNED_AT = \"c0ffee\"\n")
    assert '"truth.csv": "ab",' in text and "old" not in text and text.endswith("y = 2\n")
    ns: dict = {}
    exec(text, ns)  # noqa: S102 - the block is Python the test module imports
    assert ns["GOLDEN"] == {"inprocess": {"truth.csv": "ab"}} and ns["PINNED_AT"] == "c0ffee"
