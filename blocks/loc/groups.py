"""The parameter groups every localizer takes (``loc.SrpPhat``, ``loc.Music``), so a swap is one line.

With :class:`~flowears.blocks.geometry.NearField` (the propagation model shared with the separators),
a localizer is configured by what it listens to (:class:`Band`), where it looks and how finely
(:class:`SearchGrid`) and what it reports (:class:`Detection`); each block adds only what its method
needs (SRP-PHAT's smoothing and source removal, MUSIC's subspace).
"""

from __future__ import annotations

from flowears.groups import Group
from flowears.params import Param

SEARCHES = ("hierarchical", "exhaustive")
DEFAULT_PROBABILITIES = (0.3, 0.16, 0.03)  # eq 6, q = 1, 2, 3


class Band(Group):
    """The frequencies localized."""

    f_low = Param(float, default=100.0, ge=0, unit="Hz", doc="lowest frequency used")
    f_high = Param(float, default=4000.0, gt=0, unit="Hz", doc="highest frequency used (clipped to Nyquist)")
    f_high_aperture = Param(float, default=None, nullable=True, gt=0, unit="Hz m",
                            doc="raise f_high to this over the array's aperture (its largest microphone distance), "
                                "up to Nyquist, so that a small array gets the lobe width a larger one has at "
                                "f_high; null: f_high for every array")

    def top(self, aperture: float) -> float:
        """The band's highest frequency for an array ``aperture`` metres across, Hz (before Nyquist's clip)."""
        if self.f_high_aperture is None or aperture <= 0:
            return self.f_high
        return max(self.f_high, self.f_high_aperture / aperture)

    def check(self) -> list[tuple[str, str]]:
        if self.f_low >= self.f_high:
            return [("f_low", f"must be below f_high ({self.f_high:g} Hz); got {self.f_low:g} Hz")]
        return []


class SearchGrid(Group):
    """The unit-sphere grid and its coarse-to-fine search (paper section 2.2; ODAS's hierarchical grid)."""

    level = Param(int, default=4, ge=0, le=6, doc="icosphere subdivisions of the grid (4: 2562 points)")
    coarse_level = Param(int, default=2, ge=0, le=6,
                         doc="subdivisions of the coarse grid of the first search stage (2: 162 points)")
    oversample = Param(float, default=6.0, ge=2, doc="correlation lags per period of f_high (at least)")
    candidates = Param(int, default=2, ge=1, doc="coarse cells examined at a time (best upper bounds first)")
    max_cells = Param(int, default=4, ge=1, doc="most coarse cells examined per search")
    refine = Param(bool, default=True, doc="refine each source off the grid")
    search = Param(str, default="hierarchical", choices=SEARCHES,
                   doc="coarse-to-fine search, or every grid point (slow; a reference)")

    @property
    def exhaustive(self) -> bool:
        return self.search == "exhaustive"


class Detection(Group):
    """How many potential sources a frame reports and how likely each is a source (eq 6)."""

    count = Param(int, default=4, ge=1, le=16, bind="Q", doc="potential sources searched per frame (Q)")
    e_t = Param(float, default=0.0015, gt=0, tunable=True,
                doc="energy threshold of eq 6 on the normalised scale (ManyEars' 600 is 0.068; see the docs)")
    probabilities = Param(list[float], default=list(DEFAULT_PROBABILITIES), ge=0, le=1, tunable=True,
                          doc="eq 6 probabilities of q = 1, 2, 3...; later ones 0.01")


class DiffuseField(Group):
    """What a localizer does about diffuse sound: late reverberation and babble, coherent between close
    microphones as a source at zero delay on every pair would be (``blocks/loc/diffuse.py``)."""

    diffuse = Param(bool, default=False,
                    doc="take the diffuse field's share out of the averaged pair statistics before the search "
                        "(a small planar board's talkers are otherwise pulled towards its normal)")

