"""GSS's adaptation step in C (blocks/sep/_gss.c) gives the numpy step's bits."""

from __future__ import annotations

import numpy as np
import pytest

from flowears.arrays import MicArray
from flowears.blocks import native
from flowears.blocks.sep import gss as gss_module
from flowears.blocks.sep.gss import GeometricSourceSeparation
from flowears.blocks.sep.steering import Steering


def _compiled() -> int:
    form = gss_module.compiled_form()
    if form is None:
        pytest.skip("the C kernels are not built (pip install -e .), or give other bits here")
    return form


def _separator(slots: int = 6) -> GeometricSourceSeparation:
    arr = MicArray.from_param("cube8")
    return GeometricSourceSeparation(Steering(arr.positions, 48000, 1024), slots)


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_one_step_same_bits(n: int) -> None:
    _compiled()
    rng = np.random.default_rng(n)
    sep = _separator()
    w = ((rng.standard_normal((n, 8, 513)) + 1j * rng.standard_normal((n, 8, 513))) * 0.1).astype(np.complex64)
    v = np.empty((n + 1, 8, 513), np.complex64)
    v[0] = (rng.standard_normal((8, 513)) + 1j * rng.standard_normal((8, 513))).astype(np.complex64)
    sep.steering.vectors(rng.standard_normal((n, 3)), out=v[1:])
    v[0, :, :4] = 0                                    # silent bins: the norm's floor
    vc = np.conj(v)
    power = rng.random(513).astype(np.float32)
    power[:4] = 0
    w_c, y_c = w.copy(), np.empty((n, 513), np.complex64)
    sep._adapt(w_c, v, vc, power, y_c)
    w_np, y_np = w.copy(), np.empty((n, 513), np.complex64)
    sep._adapt_numpy(w_np, v, vc, power, y_np)
    assert w_c.tobytes() == w_np.tobytes() and y_c.tobytes() == y_np.tobytes()


def test_a_run_with_sources_coming_and_going_same_bits(monkeypatch: pytest.MonkeyPatch) -> None:
    _compiled()
    rng = np.random.default_rng(0)
    t_total, slots = 60, 6
    x = (rng.standard_normal((t_total, 8, 513)) + 1j * rng.standard_normal((t_total, 8, 513))).astype(np.complex64)
    tracks = np.full((t_total, slots, 5), -1.0)
    tracks[5:50, 0] = [1, 0.6, 0.0, 0.8, 1]
    tracks[20:, 3] = [2, -0.5, 0.5, 0.707, 1]
    tracks[30:40, 1] = [3, 0.0, -1.0, 0.0, 1]
    tracks[:, :, 1:4] += rng.normal(0, 0.01, (t_total, slots, 3)) * (tracks[:, :, :1] >= 0)
    compiled = _separator(slots).process(x, tracks)
    one_by_one = _separator(slots)
    compiled_t1 = np.concatenate([one_by_one.process(x[t:t + 1], tracks[t:t + 1]) for t in range(t_total)])
    monkeypatch.setattr(gss_module, "compiled_form", lambda: None)
    numpy_path = _separator(slots).process(x, tracks)
    assert compiled.tobytes() == numpy_path.tobytes() == compiled_t1.tobytes()


def test_without_the_library_numpy_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(native, "library", lambda: None)
    gss_module.compiled_form.cache_clear()
    try:
        assert gss_module.compiled_form() is None
    finally:
        gss_module.compiled_form.cache_clear()
