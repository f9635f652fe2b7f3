"""Separation of the tracked sources: geometric source separation, MVDR/LCMV, delay-and-sum, and the post-filter."""

from flowears.blocks.sep.delay_and_sum import DelayAndSum
from flowears.blocks.sep.gss import Gss
from flowears.blocks.sep.mvdr import Mvdr
from flowears.blocks.sep.postfilter import PostFilter

__all__ = ["Gss", "Mvdr", "DelayAndSum", "PostFilter"]
