"""The standalone link emulator: a UDP proxy that delivers MAVLink datagrams unchanged, at the
link model's time, loses what the model loses, and refuses bad configuration with status 2.

Loopback only (127.0.0.1, ephemeral ports). Every wait is bounded by a deadline and ends on a
condition (a datagram arrived, a counter reached a value), never on a fixed sleep.
"""

from __future__ import annotations

import json
import math
import os
import queue
import re
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from protocol.link import PRESETS, Link, LinkConfig
from tools.link_emulator import LinkEmulator, build_emulator, link_configs, main

DEADLINE_S = 5.0
REPO = Path(__file__).resolve().parents[2]


# --------------------------------------------------------------------------------------------
# helpers


def mavlink_frames(n: int, sysid: int = 1, compid: int = 1) -> list[bytes]:
    """`n` packed MAVLink 2 frames (seq 0, 1, …): HEARTBEAT and VISION_POSITION_ESTIMATE."""
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    out = []
    for i in range(n):
        if i % 2:
            msg = mavlink2.MAVLink_vision_position_estimate_message(
                i * 55_000, 0.01 * i, -0.02 * i, -1.5, 0.0, 0.0, 0.1 * i)
        else:
            msg = mavlink2.MAVLink_heartbeat_message(
                mavlink2.MAV_TYPE_OCTOROTOR, mavlink2.MAV_AUTOPILOT_GENERIC, 0, 0, 3, 3)
        out.append(bytes(msg.pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    return out


def udp_socket() -> socket.socket:
    """A loopback UDP socket on an ephemeral port."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    return s


def poll_until(fn: Callable[[], object], deadline_s: float = DEADLINE_S) -> object:
    """Call `fn` until it returns something truthy; fail after the deadline."""
    end = time.monotonic() + deadline_s
    while True:
        value = fn()
        if value:
            return value
        if time.monotonic() > end:
            raise AssertionError(f"condition not met within {deadline_s} s")
        time.sleep(0.0005)


def receive(sock: socket.socket, n: int, deadline_s: float = DEADLINE_S) -> list[bytes]:
    """Exactly `n` datagrams from `sock`, or fail at the deadline."""
    out: list[bytes] = []
    end = time.monotonic() + deadline_s
    while len(out) < n:
        left = end - time.monotonic()
        if left <= 0:
            raise AssertionError(f"received {len(out)} of {n} datagrams within {deadline_s} s")
        if select.select([sock], [], [], left)[0]:
            out.append(sock.recv(65535))
    return out


def drain(sock: socket.socket) -> list[bytes]:
    """Every datagram already waiting on `sock` (loopback sends land in the buffer at once)."""
    out: list[bytes] = []
    while select.select([sock], [], [], 0)[0]:
        out.append(sock.recv(65535))
    return out


@contextmanager
def running_emulator(b_port: int, *args: str, duration_s: float = 15.0
                     ) -> Iterator[LinkEmulator]:
    """A LinkEmulator (A = udpin on an ephemeral port, B = udpout to `b_port`) in a thread.

    `duration_s` bounds the thread even if a test fails before stopping it. MAVLink parsing
    happens in the loop's idle time, so read `stats()` after the block for complete figures.
    """
    emu, _ = build_emulator(
        ["--a", "udpin:127.0.0.1:0", "--b", f"udpout:127.0.0.1:{b_port}", "--quiet", *args])
    thread = threading.Thread(target=emu.run, kwargs={"duration_s": duration_s}, daemon=True)
    thread.start()
    try:
        yield emu
    finally:
        emu.stop()
        thread.join(DEADLINE_S)
        emu.close()
        assert not thread.is_alive(), "the emulator loop did not stop"


# --------------------------------------------------------------------------------------------
# forwarding


def test_ideal_link_forwards_bytes_unchanged_both_ways() -> None:
    sock_a, sock_b = udp_socket(), udp_socket()
    up_frames = mavlink_frames(40, sysid=255)
    down_frames = mavlink_frames(30, sysid=1)
    with sock_a, sock_b, running_emulator(sock_b.getsockname()[1]) as emu:
        a_addr = emu.a.local_address
        b_addr = emu.b.local_address

        # B speaks before anyone spoke to A: udpin has no peer yet, so it is counted, not sent.
        sock_b.sendto(down_frames[0], b_addr)
        poll_until(lambda: emu.down.stats.write_drops == 1)

        for f in up_frames:
            sock_a.sendto(f, a_addr)
        assert receive(sock_b, len(up_frames)) == up_frames

        for f in down_frames[1:]:
            sock_b.sendto(f, b_addr)
        assert receive(sock_a, len(down_frames) - 1) == down_frames[1:]
        assert drain(sock_a) == [] and drain(sock_b) == []

        poll_until(lambda: emu.down.stats.datagrams_out == len(down_frames) - 1)
    stats = emu.stats()  # after the loop stopped: every copy has been parsed
    up, down = stats["up"], stats["down"]
    assert up["datagrams_in"] == up["datagrams_out"] == len(up_frames)
    assert up["bytes_in"] == up["bytes_out"] == sum(map(len, up_frames))
    assert up["lost"] == up["duplicated"] == 0
    assert up["mavlink_in"]["messages"] == up["mavlink_out"]["messages"] == len(up_frames)
    assert up["mavlink_in"]["by_type"] == {"HEARTBEAT": 20, "VISION_POSITION_ESTIMATE": 20}
    assert up["mavlink_in"]["bad_frames"] == 0 and up["mavlink_out"]["seq_lost"] == 0
    assert down["datagrams_in"] == len(down_frames)
    assert down["write_drops"] == 1
    assert down["datagrams_out"] == len(down_frames) - 1
    assert down["mavlink_in"]["messages"] == len(down_frames)
    assert down["mavlink_out"]["messages"] == len(down_frames) - 1


def test_malformed_datagrams_are_forwarded_and_counted_never_fatal() -> None:
    good = mavlink_frames(4)
    bad_crc = bytearray(good[1])
    bad_crc[-1] ^= 0xFF
    garbage = [b"\x00\x01\x02 not mavlink", b"\xfd\xff", good[0][:-3], bytes(bad_crc),
               bytes(range(256)) * 4, b"\xfe" * 300]
    sent = [*garbage, good[2], good[3]]
    sock_a, sock_b = udp_socket(), udp_socket()
    with sock_a, sock_b, running_emulator(sock_b.getsockname()[1]) as emu:
        for d in sent:
            sock_a.sendto(d, emu.a.local_address)
        sock_a.sendto(b"", emu.a.local_address)  # zero-length: counted, cannot be re-sent
        assert receive(sock_b, len(sent)) == sent
        poll_until(lambda: emu.up.stats.empty_datagrams == 1)
    up = emu.stats()["up"]
    assert up["datagrams_in"] == len(sent) + 1
    assert up["datagrams_out"] == len(sent)
    mav = up["mavlink_in"]
    assert mav["messages"] == 2
    assert mav["crc_errors"] >= 1 and mav["truncated_frames"] >= 1 and mav["junk_bytes"] > 0
    assert mav["observer_errors"] == 0
    assert up["mavlink_out"]["messages"] == 2


# --------------------------------------------------------------------------------------------
# timing


def test_modem9600_latency_is_serialisation_plus_propagation() -> None:
    """Pairs of frames sent back to back every 120 ms over the 9600-baud modem preset: each
    datagram's latency is at least its own serialisation + propagation, and it arrives no
    more than 30 ms after the FIFO model's delivery time (the second of a pair queues)."""
    cfg = PRESETS["modem9600"]
    frames = mavlink_frames(16)
    period_s = 0.12
    sock_a, sock_b = udp_socket(), udp_socket()
    sent_ns: dict[bytes, int] = {}
    arrived_ns: dict[bytes, int] = {}
    with sock_a, sock_b, running_emulator(sock_b.getsockname()[1], "--preset",
                                          "modem9600") as emu:
        a_addr = emu.a.local_address
        t0 = time.monotonic_ns()
        pairs = [frames[i:i + 2] for i in range(0, len(frames), 2)]
        next_pair = 0
        end = time.monotonic() + DEADLINE_S
        while len(arrived_ns) < len(frames):
            now_ns = time.monotonic_ns()
            due_ns = t0 + int(next_pair * period_s * 1e9)
            if next_pair < len(pairs) and now_ns >= due_ns:
                for f in pairs[next_pair]:
                    sent_ns[f] = time.monotonic_ns()
                    sock_a.sendto(f, a_addr)
                next_pair += 1
                continue
            left = end - time.monotonic()
            assert left > 0, f"only {len(arrived_ns)} of {len(frames)} datagrams arrived"
            timeout = left if next_pair >= len(pairs) else max(0.0, (due_ns - now_ns) / 1e9)
            if select.select([sock_b], [], [], min(timeout, left))[0]:
                data = sock_b.recv(65535)
                arrived_ns[data] = time.monotonic_ns()
    late = emu.stats()["up"]

    assert set(arrived_ns) == set(frames)
    # The FIFO model evaluated on the test's own send times.
    busy_until_ns = 0
    errors_ms = []
    for f in frames:
        tx_start = max(sent_ns[f], busy_until_ns)
        busy_until_ns = tx_start + cfg.serialisation_us(len(f)) * 1000
        expected_ns = busy_until_ns + cfg.propagation_us * 1000
        latency_s = (arrived_ns[f] - sent_ns[f]) / 1e9
        floor_s = len(f) * 10 / 9600 + cfg.propagation_us / 1e6
        assert latency_s >= floor_s, (len(f), latency_s, floor_s)
        error_ms = (arrived_ns[f] - expected_ns) / 1e6
        assert -0.01 <= error_ms <= 30.0, (len(f), error_ms)
        errors_ms.append(error_ms)
    errors_ms.sort()
    print(f"\nmodem9600 latency error vs model over {len(frames)} datagrams: "
          f"median {errors_ms[len(errors_ms) // 2]:.3f} ms, max {errors_ms[-1]:.3f} ms; "
          f"emulator release lateness mean {late['late_mean_us']:.0f} us, "
          f"max {late['late_max_us']} us")


# --------------------------------------------------------------------------------------------
# loss


def test_bernoulli_loss_is_within_4_sigma_and_follows_the_seed() -> None:
    n, p, seed = 400, 0.5, 7
    frames = mavlink_frames(n)
    sock_a, sock_b = udp_socket(), udp_socket()
    received: list[bytes] = []
    with sock_a, sock_b, running_emulator(
            sock_b.getsockname()[1], "--set", f"up.loss_probability={p}",
            "--seed", str(seed)) as emu:
        a_addr = emu.a.local_address
        # In chunks, so no socket buffer on the way can overflow and add loss of its own.
        for start in range(0, n, 25):
            for f in frames[start:start + 25]:
                sock_a.sendto(f, a_addr)
            poll_until(lambda end=start + 25: emu.up.stats.datagrams_in == min(end, n)
                       and emu.up.stats.in_flight == 0)
            received += drain(sock_b)
    stats = emu.stats()["up"]

    lost = n - len(received)
    sigma = math.sqrt(p * (1 - p) / n)
    print(f"\nloss {lost}/{n} = {lost / n:.3f} (p = {p}, 4 sigma = {4 * sigma:.3f})")
    assert abs(lost / n - p) <= 4 * sigma
    assert stats["lost"] == lost and stats["config"]["loss"] == "bernoulli"
    # Sequence gaps on the way out see every loss between the first and last frame received.
    hidden = frames.index(received[0]) + (n - 1 - frames.index(received[-1]))
    assert stats["mavlink_out"]["seq_lost"] == lost - hidden
    # The same seed gives the same model decisions offline: exactly these frames are lost.
    model = Link("up", link_configs(overrides=[f"up.loss_probability={p}"])["up"], seed)
    expected = [f for i, f in enumerate(frames) if model.send(i * 1000, len(f))]
    assert received == expected


def test_duplicates_arrive_twice_and_are_counted_at_both_levels() -> None:
    frames = mavlink_frames(10)
    sock_a, sock_b = udp_socket(), udp_socket()
    with sock_a, sock_b, running_emulator(
            sock_b.getsockname()[1], "--set", "up.duplicate_probability=1.0") as emu:
        for f in frames:
            sock_a.sendto(f, emu.a.local_address)
        got = receive(sock_b, 2 * len(frames))
    assert sorted(got) == sorted(frames * 2)
    up = emu.stats()["up"]
    assert up["duplicated"] == len(frames) and up["datagrams_out"] == 2 * len(frames)
    assert up["mavlink_out"]["seq_duplicates"] == len(frames)
    assert up["mavlink_out"]["seq_lost"] == 0


def test_no_parse_keeps_datagram_counters_only() -> None:
    sock_a, sock_b = udp_socket(), udp_socket()
    with sock_a, sock_b, running_emulator(sock_b.getsockname()[1], "--no-parse") as emu:
        sock_a.sendto(mavlink_frames(1)[0], emu.a.local_address)
        receive(sock_b, 1)
    up = emu.stats()["up"]
    assert up["datagrams_out"] == 1 and "mavlink_in" not in up and "mavlink_out" not in up


# --------------------------------------------------------------------------------------------
# configuration and command line


def test_preset_config_file_and_overrides_combine(tmp_path: Path) -> None:
    path = tmp_path / "link.toml"
    path.write_text("[up]\nbaud = 57600\npropagation_us = 2000\n"
                    "[down]\nloss = 'gilbert_elliott'\nge_p_good_to_bad = 0.01\n")
    cfgs = link_configs("modem9600", path, ["down.duplicate_probability=0.1",
                                           "up.jitter_std_us=500"])
    assert cfgs["up"] == LinkConfig(baud=57600, propagation_us=2000, jitter="normal",
                                    jitter_std_us=500.0)
    assert cfgs["down"] == LinkConfig(baud=9600, propagation_us=5000, loss="gilbert_elliott",
                                      ge_p_good_to_bad=0.01, duplicate_probability=0.1)


@pytest.mark.parametrize(("extra", "key"), [
    (["--set", "up.loss_probabilty=0.1"], "up.loss_probabilty"),
    (["--set", "down.loss_probability=1.5"], "down.loss_probability"),
    (["--set", "up.baud=fast"], "up.baud"),
    (["--set", "loss_probability=0.1"], "loss_probability"),
])
def test_bad_set_key_exits_2_naming_it(extra: list[str], key: str,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["--a", "udpin:127.0.0.1:0", "--b", "udpout:127.0.0.1:9", *extra])
    err = capsys.readouterr().err
    assert rc == 2
    assert f"'{key}'" in err, err


def test_bad_config_file_key_and_bad_arguments_exit_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = ["--a", "udpin:127.0.0.1:0", "--b", "udpout:127.0.0.1:9"]
    bad = tmp_path / "bad.toml"
    bad.write_text("[up]\nbaud = 9600\nbogus = 1\n")
    assert main([*base, "--config", str(bad)]) == 2
    assert "'up.bogus'" in capsys.readouterr().err
    bad.write_text("[link]\nbaud = 9600\n")
    assert main([*base, "--config", str(bad)]) == 2
    assert "'link'" in capsys.readouterr().err
    assert main(["--a", "tcp:127.0.0.1:9", "--b", "udpout:127.0.0.1:9"]) == 2
    assert "--a" in capsys.readouterr().err
    for argv in ([*base, "--preset", "carrier_pigeon"], [*base, "--duration", "-1"],
                 ["--b", "udpout:127.0.0.1:9"]):
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2


def test_half_duplex_shares_one_channel() -> None:
    args = ["--a", "udpin:127.0.0.1:0", "--b", "udpout:127.0.0.1:9", "--quiet"]
    for half, shared in ((["--half-duplex"], True), ([], False)):
        emu, _ = build_emulator([*args, *half])
        try:
            assert (emu.up.link.channel is emu.down.link.channel) is shared
        finally:
            emu.close()


def test_main_stops_after_duration_and_writes_stats(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "stats.json"
    t0 = time.monotonic()
    rc = main(["--a", "udpin:127.0.0.1:0", "--b", "udpout:127.0.0.1:9", "--duration", "0.3",
               "--preset", "sik57600", "--stats-json", str(out)])
    elapsed = time.monotonic() - t0
    assert rc == 0 and 0.3 <= elapsed < 3.0
    stats = json.loads(out.read_text())
    assert stats["up"]["config"]["baud"] == 57600 and stats["elapsed_s"] >= 0.3
    printed = capsys.readouterr().out
    assert "up A->B: 57600 baud" in printed and "[    0.3 s]" in printed


@pytest.mark.skipif(sys.platform == "win32", reason="SIGTERM is a hard kill on Windows")
def test_console_script_proxies_and_writes_stats_on_sigterm(tmp_path: Path) -> None:
    sock_a, sock_b = udp_socket(), udp_socket()
    stats_path = tmp_path / "stats.json"
    cmd = [sys.executable, "-m", "tools.link_emulator", "--a", "udpin:127.0.0.1:0",
           "--b", f"udpout:127.0.0.1:{sock_b.getsockname()[1]}", "--duration", "15",
           "--stats-json", str(stats_path)]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, text=True)
    lines: queue.Queue[str] = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True)
    reader.start()
    try:
        banner = lines.get(timeout=10.0)
        m = re.search(r"A udpin:127\.0\.0\.1:0 \(local 127\.0\.0\.1:(\d+)\)", banner)
        assert m, banner
        frames = mavlink_frames(6)
        with sock_a, sock_b:
            for f in frames:
                sock_a.sendto(f, ("127.0.0.1", int(m.group(1))))
            assert receive(sock_b, len(frames)) == frames
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=DEADLINE_S) == 143  # 128 + SIGTERM, as a shell reports it
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    stats = json.loads(stats_path.read_text())
    assert stats["ended"] == "interrupted" and stats["interrupted_by"] == "SIGTERM"
    assert stats["up"]["datagrams_out"] == len(frames)
    assert stats["up"]["mavlink_in"]["by_type"]["HEARTBEAT"] == 3
