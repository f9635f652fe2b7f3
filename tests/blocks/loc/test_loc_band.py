"""The band's top for small arrays (``f_high_aperture``): the lobe width of a larger array at ``f_high``."""

import pytest

from flowears.arrays import MicArray
from flowears.blocks.loc import srp_phat as sp
from flowears.blocks.loc.groups import Band


@pytest.mark.parametrize("name,rate,top", [
    ("cube8", 48000, 6000.0),                 # 0.55 m: 3300 / 0.55 is below f_high, which stays
    ("uma16", 48000, 18515.625),              # 0.18 m: 3300 / 0.178 = 18.5 kHz (the bin at or below it)
    ("respeaker_4mic_hat", 16000, 8000.0),    # 8 cm: 41 kHz, clipped to Nyquist
])
def test_a_small_array_gets_a_band_as_much_higher_as_it_is_smaller(name, rate, top):
    positions = MicArray.from_param(name).positions
    tables = sp.make_tables(positions, rate, 1024, Band(f_high=6000, f_high_aperture=3300))
    assert tables.bins[-1] * rate / 1024 == top
    plain = sp.make_tables(positions, rate, 1024, Band(f_high=6000))
    assert plain.bins[-1] * rate / 1024 == min(6000.0, rate / 2)


def test_the_top_is_f_high_without_an_aperture_product():
    assert Band(f_high=5000).top(0.05) == 5000
    assert Band(f_high=5000, f_high_aperture=1000).top(0.5) == 5000
    assert Band(f_high=5000, f_high_aperture=1000).top(0.1) == 10000
