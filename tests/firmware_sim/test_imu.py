"""The IMU's 26-byte serial frame (quantisation, clipping, CRC, resync) and its noise model."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from firmware_sim.imu_frame import DEG, FRAME_LEN, ImuFrameDecoder, ImuScales, encode
from firmware_sim.vehicle.imu import Imu, ImuParams
from firmware_sim.vehicle.params import G
from protocol.records import ImuSample

SCALES = ImuScales()


def random_samples(n: int, seed: int = 0) -> list[ImuSample]:
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        g = rng.uniform(-290, 290, 3) * DEG
        a = rng.uniform(-5.9, 5.9, 3) * G
        m = rng.uniform(-3.9, 3.9, 3)
        out.append(ImuSample(20_000 * k + 123, tuple(map(float, g)), tuple(map(float, a)),
                             tuple(map(float, m))))
    return out


def assert_close(got: ImuSample, want: ImuSample, scales: ImuScales = SCALES) -> None:
    assert got.t_us == want.t_us & 0xFFFFFFFF
    for field, lsb in (("gyro_rad_s", scales.gyro_lsb), ("accel_m_s2", scales.accel_lsb),
                       ("mag_gauss", scales.mag_lsb)):
        for g, w in zip(getattr(got, field), getattr(want, field), strict=True):
            assert abs(g - w) <= 0.5 * lsb * (1 + 1e-9), (field, g, w)


def test_frame_layout() -> None:
    s = random_samples(1)[0]
    frame = encode(s, SCALES)
    assert len(frame) == FRAME_LEN == 26
    assert frame[:2] == b"\xa5\x5a"
    assert struct.unpack_from("<I", frame, 2)[0] == s.t_us
    assert SCALES.gyro_lsb == pytest.approx(300 * DEG / 32768)
    assert SCALES.accel_lsb == pytest.approx(6 * G / 32768)


def test_round_trip_within_half_an_lsb() -> None:
    samples = random_samples(500)
    dec = ImuFrameDecoder(SCALES)
    got = dec.feed(b"".join(encode(s, SCALES) for s in samples))
    assert len(got) == 500
    for g, w in zip(got, samples, strict=True):
        assert_close(g, w)
    assert dec.frames == 500 and dec.crc_errors == 0 and dec.bytes_skipped == 0


def test_time_stamp_wraps_at_32_bits() -> None:
    s = ImuSample(2**32 + 5, (0.0, 0.0, 0.0), (0.0, 0.0, G), (0.25, 0.0, -0.4))
    (got,) = ImuFrameDecoder(SCALES).feed(encode(s, SCALES))
    assert got.t_us == 5


def test_clipping_at_the_sensor_ranges() -> None:
    big = ImuSample(0, (10.0, -10.0, 400 * DEG), (7 * G, -100.0, 0.0), (9.0, -9.0, 0.0))
    (got,) = ImuFrameDecoder(SCALES).feed(encode(big, SCALES))
    gyro_dps = [v / DEG for v in got.gyro_rad_s]
    accel_g = [v / G for v in got.accel_m_s2]
    assert gyro_dps[0] == pytest.approx(300.0, abs=0.01)  # +full scale (32767 counts)
    assert gyro_dps[1] == pytest.approx(-300.0, abs=1e-9)  # −full scale (−32768 counts)
    assert gyro_dps[2] == pytest.approx(300.0, abs=0.01)
    assert accel_g[0] == pytest.approx(6.0, abs=1e-3)
    assert accel_g[1] == pytest.approx(-6.0, abs=1e-9)
    assert got.mag_gauss[0] == pytest.approx(4.0, abs=1e-3)
    assert got.mag_gauss[1] == pytest.approx(-4.0, abs=1e-9)
    assert max(abs(v) for v in gyro_dps) <= 300.0
    # Other ranges clip where they say.
    narrow = ImuScales(gyro_range_dps=150.0, accel_range_g=2.0)
    (got,) = ImuFrameDecoder(narrow).feed(encode(big, narrow))
    assert got.gyro_rad_s[0] / DEG == pytest.approx(150.0, abs=0.01)
    assert got.accel_m_s2[0] / G == pytest.approx(2.0, abs=1e-3)


def test_non_finite_values_do_not_break_the_frame() -> None:
    s = ImuSample(7, (math.nan, math.inf, 0.1), (0.0, 0.0, G), (0.0, 0.0, 0.0))
    (got,) = ImuFrameDecoder(SCALES).feed(encode(s, SCALES))
    assert all(math.isfinite(v) for v in got.gyro_rad_s)


def test_corrupted_byte_is_counted_and_the_next_frame_decodes() -> None:
    samples = random_samples(3, seed=1)
    frames = [bytearray(encode(s, SCALES)) for s in samples]
    for pos in range(2, FRAME_LEN):  # every byte after the sync word
        bad = bytearray(frames[0])
        bad[pos] ^= 0x10
        dec = ImuFrameDecoder(SCALES)
        got = dec.feed(bytes(bad) + bytes(frames[1]) + bytes(frames[2]))
        assert dec.crc_errors >= 1, pos
        assert [s.t_us for s in got] == [samples[1].t_us, samples[2].t_us], pos
        assert_close(got[0], samples[1])
        assert dec.frames == 2


def test_corrupted_sync_word_loses_only_that_frame() -> None:
    samples = random_samples(2, seed=6)
    bad = bytearray(encode(samples[0], SCALES))
    bad[1] = 0x00
    dec = ImuFrameDecoder(SCALES)
    got = dec.feed(bytes(bad) + encode(samples[1], SCALES))
    assert [s.t_us for s in got] == [samples[1].t_us]
    assert dec.bytes_skipped >= FRAME_LEN - 1


def test_garbage_between_frames_is_skipped_and_never_raises() -> None:
    rng = np.random.default_rng(3)
    samples = random_samples(200, seed=2)
    stream = bytearray()
    garbage = 0
    for s in samples:
        junk = rng.integers(0, 256, int(rng.integers(0, 40)), dtype=np.uint8).tobytes()
        if rng.random() < 0.2:
            junk += b"\xa5\x5a" + junk[:5]  # a false sync word
        garbage += len(junk)
        stream += junk + encode(s, SCALES)
    dec = ImuFrameDecoder(SCALES)
    got = dec.feed(bytes(stream))
    assert [g.t_us for g in got] == [s.t_us for s in samples]
    assert dec.bytes_skipped > 0
    assert dec.bytes_skipped <= garbage
    # Pure noise: no exception, (almost surely) no frame, the buffer does not grow.
    noise = rng.integers(0, 256, 200_000, dtype=np.uint8).tobytes()
    dec2 = ImuFrameDecoder(SCALES)
    for k in range(0, len(noise), 997):
        assert dec2.feed(noise[k:k + 997]) == []
    assert dec2.bytes_skipped > 190_000
    assert len(dec2._buf) < FRAME_LEN
    # After the noise, good frames decode again.
    assert len(dec2.feed(encode(samples[0], SCALES) + encode(samples[1], SCALES))) == 2


def test_stream_split_at_every_byte_boundary_decodes_the_same() -> None:
    samples = random_samples(3, seed=4)
    stream = b"\x00\xa5" + b"".join(encode(s, SCALES) for s in samples) + b"\xa5"
    reference = ImuFrameDecoder(SCALES).feed(stream)
    assert len(reference) == 3
    for cut in range(len(stream) + 1):
        dec = ImuFrameDecoder(SCALES)
        got = dec.feed(stream[:cut]) + dec.feed(stream[cut:])
        assert got == reference, cut
    for cut1 in range(0, len(stream) + 1, 3):
        for cut2 in range(cut1, len(stream) + 1, 5):
            dec = ImuFrameDecoder(SCALES)
            got = dec.feed(stream[:cut1]) + dec.feed(stream[cut1:cut2]) + dec.feed(stream[cut2:])
            assert got == reference, (cut1, cut2)
    dec = ImuFrameDecoder(SCALES)
    one_by_one = [s for b in stream for s in dec.feed(bytes([b]))]
    assert one_by_one == reference


# -- the sensor model --------------------------------------------------------------------------
ZERO_R = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def draw(seed: int, n: int, params: ImuParams | None = None) -> tuple[Imu, np.ndarray]:
    imu = Imu(params or ImuParams(), np.random.default_rng(seed))
    rows = []
    for k in range(n):
        s = imu.sample(k * 20_000, [0.0, 0.0, 0.0], [0.0, 0.0, G], ZERO_R)
        rows.append((*s.gyro_rad_s, *s.accel_m_s2, *s.mag_gauss))
    return imu, np.array(rows)


def test_imu_draws_are_reproducible_for_a_seed() -> None:
    imu_a, a = draw(7, 200)
    imu_b, b = draw(7, 200)
    _, c = draw(8, 200)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(imu_a.gyro_b, imu_b.gyro_b)
    np.testing.assert_array_equal(imu_a.accel_k, imu_b.accel_k)
    assert not np.array_equal(a, c)


def test_white_noise_sigma_matches_the_configuration() -> None:
    p = ImuParams()
    imu, x = draw(11, 5000, p)
    std = x.std(axis=0, ddof=1)
    np.testing.assert_allclose(std[0:3], p.gyro_noise_dps * DEG, rtol=0.05)
    np.testing.assert_allclose(std[3:6], p.accel_noise_m_s2, rtol=0.05)
    np.testing.assert_allclose(std[6:9], p.mag_noise_gauss, rtol=0.05)
    # The mean is the constant error: bias (gyro at rest), scale·g + bias (accel z).
    mean = x.mean(axis=0)
    se = p.gyro_noise_dps * DEG / math.sqrt(5000)
    np.testing.assert_allclose(mean[0:3], imu.gyro_b, atol=5 * se)
    assert mean[5] == pytest.approx(imu.accel_k[2] * G + imu.accel_b[2], abs=5e-3)
    # The magnetometer sees the earth field in the body frame.
    np.testing.assert_allclose(mean[6:9], p.earth_field_gauss, atol=2e-4)


def test_bias_and_scale_spread_match_the_configuration() -> None:
    p = ImuParams()
    biases, scales = [], []
    for seed in range(400):
        imu = Imu(p, np.random.default_rng(seed))
        biases.append(imu.gyro_b)
        scales.append(imu.gyro_k)
    assert np.std(biases) == pytest.approx(p.gyro_bias_dps * DEG, rel=0.1)
    assert np.std(scales) == pytest.approx(p.gyro_scale_error, rel=0.1)
    assert np.mean(scales) == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("kwargs", [{"rate_hz": 0.0}, {"rate_hz": -5.0},
                                    {"gyro_range_dps": 0.0}, {"gyro_noise_dps": -0.1}])
def test_invalid_imu_params_are_rejected(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        ImuParams(**kwargs)


def test_imu_period_is_20_ms_at_50_hz() -> None:
    assert ImuParams().period_us == 20_000
