"""The paper's EMG kernel filter (eq. 1-4): kernel, direct and recursive forms, N_EMG."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from rehab_gym.physiology import (
    DEFAULT_TS_SAMPLES,
    StreamingKernelFilter,
    alpha_kernel,
    emg_norm,
    initial_state,
    kernel_dc_gain,
    kernel_filter_direct,
    kernel_filter_streaming,
    kernel_length,
)

TS_VALUES = [0.5, 1.0, 3.7, 10.0, 25.25]


def assert_agree(
    a: np.ndarray, b: np.ndarray, x: np.ndarray | None = None, rel: float = 1e-9
) -> None:
    """Agreement relative to the output's peak (or the input's, if larger).

    FFT and recursion round-off scale with the largest values, not with each sample, so
    per-sample relative error is not meaningful where the output is (nearly) zero.
    """
    assert a.shape == b.shape
    scale = float(np.max(np.abs(b), initial=0.0))
    if x is not None:
        scale = max(scale, float(np.max(np.abs(x), initial=0.0)))
    assert float(np.max(np.abs(a - b), initial=0.0)) <= rel * max(scale, 1e-300)


@pytest.mark.parametrize("ts", [1, 2, 5, 10, 37])
def test_kernel_peaks_at_ts_with_value_one(ts: int) -> None:
    k = alpha_kernel(6 * ts + 1, ts)
    assert k[0] == 0.0
    assert int(np.argmax(k)) == ts
    assert k[ts] == 1.0
    assert np.all(np.diff(k[: ts + 1]) > 0) and np.all(np.diff(k[ts:]) < 0)


@pytest.mark.parametrize(("i", "ts"), [(3, 2.5), (1, 10.0), (40, 10.0), (7, 0.5)])
def test_kernel_matches_eq1_by_hand(i: int, ts: float) -> None:
    assert alpha_kernel(i + 1, ts)[i] == pytest.approx(i / ts * math.exp(1 - i / ts), rel=1e-15)


def test_default_ts_is_ten_samples() -> None:
    assert DEFAULT_TS_SAMPLES == 10


@pytest.mark.parametrize("ts", TS_VALUES)
def test_kernel_truncation_is_below_tail_and_dc_gain_is_kernel_sum(ts: float) -> None:
    n = kernel_length(ts)
    long = alpha_kernel(20 * n, ts)
    assert long[n - 1] < 1e-16
    assert kernel_dc_gain(ts) == pytest.approx(long.sum(), rel=1e-13)


def test_dc_gain_default_and_large_ts() -> None:
    assert kernel_dc_gain(10) == pytest.approx(27.16018, rel=1e-6)
    assert kernel_dc_gain(1000) == pytest.approx(math.e * 1000, rel=1e-6)


@pytest.mark.parametrize("form", [kernel_filter_direct, kernel_filter_streaming])
def test_normalized_constant_input_settles_at_its_magnitude(form) -> None:
    y = form(np.full((2000, 3), -4.0), 10.0, normalize=True)
    assert y[-1] == pytest.approx([4.0, 4.0, 4.0], rel=1e-12)


@pytest.mark.parametrize("form", [kernel_filter_direct, kernel_filter_streaming])
@pytest.mark.parametrize("ts", TS_VALUES)
def test_impulse_response_is_the_kernel(form, ts: float) -> None:
    x = np.zeros(300)
    x[0] = -1.0  # rectified to 1
    assert_agree(form(x, ts), alpha_kernel(300, ts), x, rel=1e-12)


@pytest.mark.parametrize("ts", TS_VALUES)
@pytest.mark.parametrize("shape", [(500,), (500, 1), (500, 8), (3, 8)])
def test_streaming_equals_direct(ts: float, shape: tuple[int, ...]) -> None:
    x = np.random.default_rng(1).normal(0, 30, size=shape)
    assert_agree(kernel_filter_streaming(x, ts), kernel_filter_direct(x, ts), x)


@settings(max_examples=60, deadline=None)
@given(
    x=arrays(
        np.float64, st.tuples(st.integers(1, 400), st.integers(1, 8)), elements=st.floats(-128, 127)
    ),
    ts=st.floats(0.3, 60.0),
    normalize=st.booleans(),
)
def test_streaming_equals_direct_random(x: np.ndarray, ts: float, normalize: bool) -> None:
    assert_agree(
        kernel_filter_streaming(x, ts, normalize=normalize),
        kernel_filter_direct(x, ts, normalize=normalize),
        x,
    )


@settings(max_examples=60, deadline=None)
@given(
    x=arrays(np.int8, st.tuples(st.integers(2, 300), st.just(8))),
    ts=st.floats(0.5, 40.0),
    cuts=st.lists(st.integers(0, 300), max_size=6),
)
def test_chunked_equals_single_pass(x: np.ndarray, ts: float, cuts: list[int]) -> None:
    whole = kernel_filter_streaming(x, ts)
    z = initial_state(8)
    parts = []
    for chunk in np.split(x, sorted(c % (len(x) + 1) for c in cuts)):
        y, z = kernel_filter_streaming(chunk, ts, zi=z)
        parts.append(y)
    np.testing.assert_array_equal(np.concatenate(parts), whole)
    f = StreamingKernelFilter(8, ts)
    blocks = [f.process(c) for c in np.split(x, sorted(c % (len(x) + 1) for c in cuts))]
    np.testing.assert_array_equal(np.concatenate(blocks), whole)


def test_chunked_1d_with_zi() -> None:
    x = np.random.default_rng(2).normal(size=100)
    y1, z = kernel_filter_streaming(x[:37], 4.2, zi=initial_state())
    y2, _ = kernel_filter_streaming(x[37:], 4.2, zi=z)
    np.testing.assert_array_equal(np.concatenate([y1, y2]), kernel_filter_streaming(x, 4.2))


@pytest.mark.parametrize("ts", [2.0, 10.0, 13.3])
def test_streaming_class_step_process_state_and_reset(ts: float) -> None:
    x = np.random.default_rng(3).integers(-128, 128, size=(400, 8)).astype(np.int8)
    ref = kernel_filter_streaming(x, ts)
    f = StreamingKernelFilter(8, ts)
    stepped = np.array([f.step(s) for s in x[:150]])
    saved = f.state
    rest = f.process(x[150:])
    assert_agree(np.concatenate([stepped, rest]), ref, rel=1e-12)
    g = StreamingKernelFilter(8, ts)
    g.state = saved
    assert_agree(g.process(x[150:]), ref[150:], rel=1e-12)
    f.reset()
    assert_agree(f.process(x), ref, rel=0.0)
    with pytest.raises(ValueError, match="state"):
        g.state = np.zeros((3, 8))


def test_step_output_depends_on_past_samples_only() -> None:
    f = StreamingKernelFilter(2, 10.0)
    assert np.all(f.step([100.0, -100.0]) == 0.0)
    assert np.all(f.step([0.0, 0.0]) > 0.0)


@pytest.mark.parametrize("ts", [0, -1.0, math.nan, math.inf, "10", None, True])
def test_invalid_ts_is_rejected(ts) -> None:
    with pytest.raises(ValueError, match="Ts must be a positive finite"):
        kernel_filter_streaming(np.ones(10), ts)
    with pytest.raises(ValueError, match="Ts must be a positive finite"):
        kernel_filter_direct(np.ones(10), ts)
    with pytest.raises(ValueError, match="Ts must be a positive finite"):
        StreamingKernelFilter(8, ts)


@pytest.mark.parametrize(
    ("emg", "match"),
    [
        (np.ones((2, 2, 2)), "shape"),
        (np.array([1.0, np.nan]), "NaN"),
        (np.array(["a", "b"]), "numeric"),
        (np.ones(3, dtype=complex), "numeric"),
    ],
)
def test_invalid_signal_is_rejected(emg: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        kernel_filter_streaming(emg)
    with pytest.raises(ValueError, match=match):
        kernel_filter_direct(emg)


def test_wrong_shapes_for_state_step_and_block() -> None:
    with pytest.raises(ValueError, match="zi must have shape"):
        kernel_filter_streaming(np.ones((5, 8)), zi=initial_state())
    f = StreamingKernelFilter(8)
    with pytest.raises(ValueError, match="sample"):
        f.step(np.ones(7))
    with pytest.raises(ValueError, match="block"):
        f.process(np.ones((5, 7)))
    with pytest.raises(ValueError, match="n_channels"):
        StreamingKernelFilter(0)


def test_empty_signal_and_empty_chunk_keep_the_state() -> None:
    assert kernel_filter_direct(np.zeros((0, 8))).shape == (0, 8)
    assert kernel_filter_streaming(np.zeros((0, 8))).shape == (0, 8)
    z = np.arange(16.0).reshape(2, 8)
    y, zf = kernel_filter_streaming(np.zeros((0, 8)), zi=z)
    assert y.shape == (0, 8)
    np.testing.assert_array_equal(zf, z)
    f = StreamingKernelFilter(8)
    f.state = z
    assert f.process(np.zeros((0, 8))).shape == (0, 8)
    np.testing.assert_array_equal(f.state, z)


@pytest.mark.parametrize(
    ("s", "expected"),
    [
        ([3.0, 4.0, 0, 0, 0, 0, 0, 0], 5.0),
        ([1.0] * 8, math.sqrt(8)),
        ([[1.0, 2.0, 2.0], [0.0, 0.0, 0.0]], [3.0, 0.0]),
        ([[2.0] * 8, [1, 2, 3, 4, 5, 6, 7, 8]], [math.sqrt(32), math.sqrt(204)]),
    ],
)
def test_emg_norm_by_hand(s, expected) -> None:
    np.testing.assert_allclose(emg_norm(s), expected, rtol=1e-15)
