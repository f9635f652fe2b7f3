"""native.address: the data pointer handed to the C kernels."""

import numpy as np
import pytest

from flowears.blocks import native


def test_address_is_the_data_pointer() -> None:
    for a in (np.zeros((2, 513), np.float32), np.zeros(3, np.complex64), np.zeros((0, 3))):
        assert native.address(a) == a.ctypes.data
    ro = np.arange(4.0)
    ro.flags.writeable = False
    assert native.address(ro) == ro.ctypes.data


def test_address_refuses_what_is_not_one_c_order_block() -> None:
    if native.library() is None:
        pytest.skip("the C kernels are not built (pip install -e .)")
    with pytest.raises((ValueError, BufferError)):
        native.address(np.zeros((4, 6))[:, ::2])
