"""Every bad configuration value or command-line argument exits 2, names itself, starts nothing.

Each case runs a real entry point — `sitl run|report`, `firmware-sim`, `groundstation
run|locate|calibrate`, `link-emulator` — and checks: exit status 2 (a `SystemExit(2)` from
argparse counts), the offending key or flag named on stderr, no traceback, the `--out`
directory not created, and (for the two-process modes) no child process started. Most cases
call `main(argv)` in this process (fast); a few representative ones run the installed console
scripts in subprocesses, all at once.
"""

from __future__ import annotations

import socket
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from firmware_sim import cli as vehicle_main
from groundstation import cli as gs_cli
from tools import link_emulator, sitl_cli

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent


@pytest.fixture(scope="module")
def busy_udp() -> Iterator[int]:
    """A loopback UDP port held by this test (binding it again fails: address in use)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        yield s.getsockname()[1]


@pytest.fixture(scope="module")
def busy_tcp() -> Iterator[int]:
    """A loopback TCP port listened on by this test."""
    with socket.create_server(("127.0.0.1", 0)) as s:
        yield s.getsockname()[1]


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """Bad config files: invalid TOML, not UTF-8, a directory, a wrong type, unknown key."""
    d = tmp_path_factory.mktemp("cfg")
    paths = {"invalid": d / "invalid.toml", "binary": d / "binary.toml", "dir": d / "adir",
             "wrongtype": d / "wrongtype.toml", "unknown": d / "unknown.toml",
             "file": d / "plainfile"}
    paths["invalid"].write_text("[session\nduration_s = 3\n")
    paths["binary"].write_bytes(b"\xff\xfe[session]\n")
    paths["dir"].mkdir()
    paths["wrongtype"].write_text("[modem]\nbaud = \"fast\"\n")
    paths["unknown"].write_text("[imu]\nrate_hz = 50.0\nsped = 3\n")
    paths["file"].write_text("not a directory\n")
    return paths


def _sitl(*args: str) -> Callable[[Path, dict], list[str]]:
    return lambda out, ctx: ["run", "--out", str(out), *[a.format(**ctx) for a in args]]


# (id, entry point, argv builder, text that must appear on stderr)
SITL_CASES = [
    ("negative-gain", _sitl("--set", "control.a4=-1"), "control.a4"),
    ("unknown-key", _sitl("--set", "session.nope=1"), "session.nope"),
    ("unknown-section", _sitl("--set", "nosuch.key=1"), "nosuch"),
    ("wrong-type", _sitl("--set", "session.duration_s=\"long\""), "session.duration_s"),
    ("wrong-type-table", _sitl("--set", "session=3"), "session"),
    ("negative-duration", _sitl("--duration", "-5"), "session.duration_s"),
    ("nan-duration", _sitl("--duration", "nan"), "session.duration_s"),
    ("inf-duration", _sitl("--duration", "inf"), "session.duration_s"),
    ("nan-value", _sitl("--set", "mcu1.clock_drift_ppm=nan"), "mcu1.clock_drift_ppm"),
    ("negative-seed", _sitl("--seed", "-1"), "session.seed"),
    ("negative-period", _sitl("--set", "camera.period_us=-55000"), "camera.period_us"),
    ("zero-period", _sitl("--set", "ideal_sensor.period_us=0"), "ideal_sensor.period_us"),
    ("zero-rate", _sitl("--set", "session.physics_rate_hz=0"), "session.physics_rate_hz"),
    ("negative-baud", _sitl("--set", "modem.baud=-9600"), "modem.baud"),
    ("bad-probability", _sitl("--set", "modem.loss_probability=1.5"),
     "modem.loss_probability"),
    ("unknown-choice", _sitl("--set", "modem.loss=\"sometimes\""), "modem.loss"),
    ("set-without-equals", _sitl("--set", "session.duration_s"), "session.duration_s"),
    ("set-empty-key", _sitl("--set", "=3"), "=3"),
    ("unknown-mode", _sitl("--mode", "warp"), "--mode"),
    ("not-a-number-flag", _sitl("--duration", "ten"), "--duration"),
    ("missing-config", _sitl("--config", "{tmp}/missing.toml"), "missing.toml"),
    ("invalid-toml", _sitl("--config", "{invalid}"), "invalid.toml"),
    ("binary-config", _sitl("--config", "{binary}"), "binary.toml"),
    ("config-is-a-directory", _sitl("--config", "{dir}"), "adir"),
    ("config-wrong-type", _sitl("--config", "{wrongtype}"), "modem.baud"),
    ("config-unknown-key", _sitl("--config", "{unknown}"), "imu.sped"),
    ("stereo-needed", _sitl("--mode", "lockstep", "--set",
                            "session.position_source=\"ideal\""), "session.position_source"),
    ("bad-gcs", _sitl("--mode", "lockstep", "--gcs", "udpout:localhost"), "--gcs"),
    ("bad-gcs-port", _sitl("--mode", "realtime", "--gcs", "udpout:127.0.0.1:99999"), "--gcs"),
    ("gcs-port-in-use", _sitl("--mode", "realtime", "--gcs", "udpin:127.0.0.1:{udp}"),
     "--gcs"),
    ("bad-truth", _sitl("--mode", "lockstep", "--truth", "tcp:"), "--truth"),
    ("serial-zero-baud", _sitl("--mode", "lockstep", "--truth", "loop://,0"), "--truth"),
]


@pytest.fixture()
def ctx(tmp_path, files, busy_udp, busy_tcp) -> dict:
    return {"tmp": str(tmp_path), "udp": busy_udp, "tcp": busy_tcp,
            **{k: str(v) for k, v in files.items()}}


@pytest.fixture()
def no_children(monkeypatch) -> list:
    """Fail loudly if anything tries to start a child process."""
    started: list = []

    def refuse(*args, **kwargs):
        started.append(args)
        raise AssertionError(f"a child process was started: {args!r}")

    monkeypatch.setattr(subprocess, "Popen", refuse)
    return started


def run_main(main: Callable[[list[str]], int], argv: list[str]) -> int:
    """main(argv)'s exit status, counting argparse's SystemExit."""
    try:
        return main(argv)
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else 2


def check(code: int, err: str, needle: str, out: Path | None) -> None:
    assert code == 2, err
    assert needle in err, err
    assert "Traceback" not in err, err
    if out is not None:
        assert not out.exists() or not any(out.iterdir()), f"{out} was written"


@pytest.mark.parametrize("argv,needle", [c[1:] for c in SITL_CASES],
                         ids=[c[0] for c in SITL_CASES])
def test_sitl_run_refuses(argv, needle, ctx, tmp_path, capsys, no_children) -> None:
    out = tmp_path / "session"
    code = run_main(sitl_cli.main, argv(out, ctx))
    check(code, capsys.readouterr().err, needle, out)
    assert not no_children


def test_sitl_run_refuses_an_out_path_that_is_a_file(files, capsys, no_children) -> None:
    before = files["file"].read_text()
    code = run_main(sitl_cli.main, ["run", "--out", str(files["file"])])
    check(code, capsys.readouterr().err, "--out", None)
    assert files["file"].read_text() == before


def test_sitl_report_of_a_missing_directory(tmp_path, capsys) -> None:
    code = run_main(sitl_cli.main, ["report", str(tmp_path / "nothing")])
    check(code, capsys.readouterr().err, "nothing", tmp_path / "nothing")


def _vehicle(*extra: str) -> Callable[[Path, dict], list[str]]:
    base = ["--mode", "lockstep", "--radio", "udpin:127.0.0.1:0", "--ground",
            "udpout:127.0.0.1:9", "--video-port", "0"]

    def argv(out: Path, ctx: dict) -> list[str]:
        args = list(base)
        for a in extra:  # later flags of the same name win in argparse
            args.append(a.format(**ctx))
        return [*args, "--out", str(out)]
    return argv


VEHICLE_CASES = [
    ("bad-config", _vehicle("--set", "imu.rate_hz=-50"), "imu.rate_hz"),
    ("unknown-mode", _vehicle("--mode", "inprocess"), "--mode"),
    ("bad-radio", _vehicle("--radio", "udpin:127.0.0.1"), "--radio"),
    ("radio-in-use", _vehicle("--radio", "udpin:127.0.0.1:{udp}"), "--radio"),
    ("bad-ground", _vehicle("--ground", "carrier-pigeon"), "--ground"),
    ("bad-truth", _vehicle("--truth", "udpout:no.such.host.invalid:5"), "--truth"),
    ("video-port-in-use", _vehicle("--video-port", "{tcp}"), "--video-port"),
    ("video-port-out-of-range", _vehicle("--video-port", "70000"), "--video-port"),
    ("video-port-not-a-number", _vehicle("--video-port", "x"), "--video-port"),
    ("bad-radio-peer", _vehicle("--radio-peer", "127.0.0.1"), "--radio-peer"),
    ("bad-downlink-share", _vehicle("--set", "downlink.telemetry_share=0"),
     "downlink.telemetry_share"),
]


@pytest.mark.parametrize("argv,needle", [c[1:] for c in VEHICLE_CASES],
                         ids=[c[0] for c in VEHICLE_CASES])
def test_firmware_sim_refuses(argv, needle, ctx, tmp_path, capsys) -> None:
    out = tmp_path / "session"
    code = run_main(vehicle_main.main, argv(out, ctx))
    check(code, capsys.readouterr().err, needle, out)


def _station(*extra: str) -> Callable[[Path, dict], list[str]]:
    def argv(out: Path, ctx: dict) -> list[str]:
        calib = Path(ctx["tmp"]) / "calibration.yaml"
        if not calib.exists():
            from firmware_sim.vehicle.stereo_rig import StereoRig
            from groundstation.vision.calibration import save_calibration

            save_calibration(calib, StereoRig.paper_default().calibration())
        args = ["run", "--calibration", str(calib), "--video", "127.0.0.1:9",
                "--downlink", "udpin:127.0.0.1:0", "--uplink", "udpout:127.0.0.1:9",
                "--gcs", ""]
        args += [a.format(**ctx) for a in extra]
        return [*args, "--out", str(out)]
    return argv


def _station_local(*extra: str, modem: tuple[str, ...] = ("--modem", "loop://")
                   ) -> Callable[[Path, dict], list[str]]:
    """`groundstation run` with a frame source of this PC (no --video)."""
    def argv(out: Path, ctx: dict) -> list[str]:
        full = _station()(out, ctx)
        calib = full[full.index("--calibration") + 1]
        return ["run", "--calibration", calib, "--gcs", "", *modem,
                *[a.format(**ctx) for a in extra], "--out", str(out)]
    return argv


STATION_CASES = [
    ("bad-vision-key", _station("--set", "vision.nope=1"), "vision.nope"),
    ("bad-vision-value", _station("--set", "vision.processing_ms=nan"),
     "vision.processing_ms"),
    ("bad-config-file", _station("--config", "{invalid}"), "invalid.toml"),
    ("bad-downlink", _station("--downlink", "udpin:127.0.0.1:abc"), "--downlink"),
    ("downlink-in-use", _station("--downlink", "udpin:127.0.0.1:{udp}"), "--downlink"),
    ("bad-uplink", _station("--uplink", "udpout:"), "--uplink"),
    ("bad-uplink-bind", _station("--uplink", "udpout:127.0.0.1:9?bind=x"), "--uplink"),
    ("unknown-uplink-option", _station("--uplink", "udpout:127.0.0.1:9?bond=1"), "--uplink"),
    ("bad-gcs-share", _station("--set", "uplink.gcs_share=2"), "uplink.gcs_share"),
    ("small-gcs-burst", _station("--set", "uplink.gcs_burst_bytes=100"),
     "uplink.gcs_burst_bytes"),
    ("bad-modem-baud", _station("--set", "modem.baud=-1"), "modem.baud"),
    ("bad-modem-alias", _station("--set", "modem.latency_ms=-5"), "modem.latency_ms"),
    ("bad-gcs", _station("--gcs", "udp-out:127.0.0.1:14550"), "--gcs"),
    ("bad-video", _station("--video", "127.0.0.1:0"), "--video"),
    ("negative-host-delay", _station("--host-delay-ms", "-1"), "--host-delay-ms"),
    ("nan-host-delay", _station("--host-delay-ms", "nan"), "--host-delay-ms"),
    ("missing-calibration", _station("--calibration", "{tmp}/nope.yaml"), "nope.yaml"),
    ("two-frame-sources", _station("--cameras", "0,1"), "--cameras"),
    ("one-camera", _station_local("--cameras", "0"), "--cameras"),
    ("no-such-video-file", _station_local("--cameras", "{tmp}/l.avi,{tmp}/r.avi"),
     "l.avi"),
    ("camera-and-file", _station_local("--cameras", "0,{invalid}"), "--cameras"),
    ("pairs-not-a-directory", _station_local("--pairs", "{file}"), "--pairs"),
    ("no-modem", _station_local("--pairs", "{dir}", modem=()), "modem"),
    ("modem-and-downlink", _station_local("--pairs", "{dir}", modem=(
        "--modem", "loop://", "--downlink", "udpin:127.0.0.1:0")), "--modem"),
    ("modem-no-device", _station_local("--pairs", "{dir}", modem=(
        "--modem", "/dev/ttyNOSUCH9,57600")), "--modem"),
    ("lockstep-without-video", _station_local("--pairs", "{dir}", "--lockstep"),
     "--lockstep"),
]


@pytest.mark.parametrize("argv,needle", [c[1:] for c in STATION_CASES],
                         ids=[c[0] for c in STATION_CASES])
def test_groundstation_run_refuses(argv, needle, ctx, tmp_path, capsys) -> None:
    out = tmp_path / "session"
    code = run_main(gs_cli.main, argv(out, ctx))
    check(code, capsys.readouterr().err, needle, out)


def test_groundstation_locate_and_calibrate_refuse(tmp_path, capsys) -> None:
    code = run_main(gs_cli.main, ["locate", "--left", str(tmp_path / "l.png"), "--right",
                                  str(tmp_path / "r.png"), "--calibration",
                                  str(tmp_path / "c.yaml")])
    check(code, capsys.readouterr().err, "c.yaml", None)
    out = tmp_path / "calib.yaml"
    code = run_main(gs_cli.main, ["calibrate", "--pairs", str(tmp_path), "--pattern", "9x6",
                                  "--square", "-0.025", "--out", str(out)])
    check(code, capsys.readouterr().err, "--square", None)
    code = run_main(gs_cli.main, ["calibrate", "--pairs", str(tmp_path), "--pattern", "9by6",
                                  "--square", "0.025", "--out", str(out)])
    check(code, capsys.readouterr().err, "--pattern", None)
    assert not out.exists()


LINK_CASES = [
    (["--a", "udpin:127.0.0.1:{udp}", "--b", "udpout:127.0.0.1:9"], "--a"),
    (["--a", "udpin:127.0.0.1:0", "--b", "tcp:127.0.0.1:9"], "--b"),
    (["--a", "udpin:127.0.0.1:0", "--b", "udpout:127.0.0.1:9", "--set", "up.baud=-1"],
     "up.baud"),
    (["--a", "udpin:127.0.0.1:0", "--b", "udpout:127.0.0.1:9", "--set",
      "down.jitter_std_us=nan"], "down.jitter_std_us"),
    (["--a", "udpin:127.0.0.1:0", "--b", "udpout:127.0.0.1:9", "--duration", "-1"],
     "--duration"),
    (["--a", "udpin:127.0.0.1:0", "--b", "udpout:127.0.0.1:9", "--preset", "telepathy"],
     "--preset"),
]


@pytest.mark.parametrize("argv,needle", LINK_CASES, ids=[c[1] for c in LINK_CASES])
def test_link_emulator_refuses(argv, needle, ctx, tmp_path, capsys) -> None:
    stats = tmp_path / "stats.json"
    code = run_main(link_emulator.main,
                    [a.format(**ctx) for a in argv] + ["--stats-json", str(stats)])
    check(code, capsys.readouterr().err, needle, None)
    assert not stats.exists()


def test_console_scripts_exit_2_naming_the_key(tmp_path, ctx) -> None:
    """The installed entry points themselves (a few representative cases, run together)."""
    out = tmp_path / "out"
    cases = [
        ([str(BIN / "sitl"), "run", "--out", str(out), "--set", "control.a4=-1"], "control.a4"),
        ([str(BIN / "sitl"), "run", "--mode", "realtime", "--out", str(out), "--gcs",
          f"udpin:127.0.0.1:{ctx['udp']}"], "--gcs"),
        ([str(BIN / "firmware-sim"), *_vehicle("--video-port", "{tcp}")(out, ctx)],
         "--video-port"),
        ([str(BIN / "groundstation"), *_station("--downlink", "udpin:127.0.0.1:{udp}")(
            out, ctx)], "--downlink"),
        ([str(BIN / "link-emulator"), "--a", f"udpin:127.0.0.1:{ctx['udp']}", "--b",
          "udpout:127.0.0.1:9"], "--a"),
    ]
    procs = [(subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True), needle) for argv, needle in cases]
    for p, needle in procs:
        _, err = p.communicate(timeout=60)
        check(p.returncode, err, needle, out)
