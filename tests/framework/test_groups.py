"""Typed parameter groups (flowears.groups): declared once, checked when the graph loads, passed as one object."""

from __future__ import annotations

import dataclasses

import pytest

from flowears import In, Out
from flowears.block import Block, ParamProblems
from flowears.groups import Group, Uses
from flowears.params import Param, ParamError
from flowears.ports import Samples
from flowears.reference import block_text, reference_markdown


class Band(Group):
    """The frequencies used."""

    f_low = Param(float, default=100.0, ge=0, unit="Hz", doc="lowest frequency")
    f_high = Param(float, default=4000.0, gt=0, unit="Hz", doc="highest frequency")

    def check(self):
        if self.f_low >= self.f_high:
            return [("f_low", f"must be below f_high ({self.f_high:g} Hz); got {self.f_low:g} Hz")]
        return []


class Model(Group):
    """A motion model."""

    motion = Param(list[float], default=[0.5, 0.2], names=("alpha", "beta"), ge=0, unit="1/s", doc="velocity")
    still = Param(list[float], default=None, names=("alpha", "beta"), ge=0, unit="1/s", doc="still model")


class Wide(Block):
    """Uses two groups and a parameter of its own."""

    samples = In(Samples("M", "H"))
    out = Out(Samples("M", "H"))
    gain = Param(float, default=1.0, doc="gain")
    band = Uses(Band, defaults={"f_high": 6000.0})
    model = Uses(Model)

    def process(self, samples):
        return {"out": samples}


class Narrow(Block):
    """A sibling that takes the same model but has no use for its still model."""

    samples = In(Samples("M", "H"))
    out = Out(Samples("M", "H"))
    model = Uses(Model, ignored={"still": "one motion model only; the still model is the Kalman filter's"})


def test_a_group_checks_its_values_and_is_immutable():
    band = Band(f_high=6000)
    assert band.f_low == 100.0 and band.f_high == 6000.0 and band == Band(f_low=100, f_high=6000.0)
    with pytest.raises(ParamError) as exc:
        Band(f_low=7000, f_high=6000)
    assert str(exc.value) == "f_low must be below f_high (6000 Hz); got 7000 Hz"
    with pytest.raises(ParamError) as exc:
        Band(f_low=-1, f_hihg=3)
    assert exc.value.problems == ["Band has no parameter 'f_hihg' (it has f_low, f_high)",
                                  "f_low must be >= 0 Hz; got -1.0 Hz"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        band.f_low = 3.0
    assert band.replace(f_low=200).f_low == 200.0 and band.f_low == 100.0
    assert repr(band) == "Band(f_low=100.0, f_high=6000.0)"


def test_a_block_takes_the_group_parameters_as_its_own_and_reads_the_group():
    block = Wide(f_low=300, motion=[1, 2])
    assert list(Wide.params) == ["gain", "f_low", "f_high", "motion", "still"]
    assert block.band == Band(f_low=300, f_high=6000) and block.f_high == 6000.0
    assert block.model.motion == [1.0, 2.0] and block.model.still is None
    assert isinstance(block.band, Band)


def test_group_problems_are_reported_at_their_parameter():
    with pytest.raises(ParamProblems) as exc:
        Wide(f_low=8000)
    assert exc.value.problems == [("f_low", "must be below f_high (6000 Hz); got 8000 Hz")]
    with pytest.raises(ParamProblems) as exc:
        Wide(motion=[1], gain="x")
    assert sorted(exc.value.problems) == [("gain", "needs a number, got 'x'"),
                                          ("motion", "needs 2 numbers [alpha, beta], got 1 ([1])")]


def test_siblings_accept_the_same_lines_and_say_what_they_ignore():
    assert Narrow(motion=[1, 2], still=[0.5, 0.005]).model.still == [0.5, 0.005]
    text = block_text(Narrow)
    assert "[model: Model — A motion model.]" in text
    assert "not used by Narrow: one motion model only; the still model is the Kalman filter's" in text


def test_tunable_group_parameters_are_checked_together():
    class Tuned(Group):
        lo = Param(float, default=1.0, tunable=True)
        hi = Param(float, default=2.0, tunable=True)

        def check(self):
            return [("lo", f"must be below hi ({self.hi:g})")] if self.lo >= self.hi else []

    class B(Block):
        samples = In(Samples("M", "H"))
        limits = Uses(Tuned)

    b = B()
    b.set_param("lo", 1.5)
    assert b.limits.lo == 1.5
    with pytest.raises(ParamProblems) as exc:
        b.set_param("lo", 3.0)
    assert exc.value.problems == [("lo", "must be below hi (2)")] and b.limits.lo == 1.5 and b.lo == 1.5


def test_a_default_that_does_not_fit_or_a_name_used_twice_fails_at_declaration():
    with pytest.raises(ParamError):
        Uses(Band, defaults={"f_high": -1.0}).block_params()
    with pytest.raises(TypeError, match="no parameter f_hi in the group"):
        Uses(Band, defaults={"f_hi": 3.0})
    with pytest.raises(TypeError, match="parameter 'f_low' of group 'band' is declared twice"):
        class Twice(Block):
            f_low = Param(float, default=1.0)
            band = Uses(Band)


def test_the_reference_shows_the_library_groups():
    text = reference_markdown()
    assert text.startswith("# Block reference")
