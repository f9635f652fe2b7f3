"""Separation of the tracked sources: geometric source separation, MVDR/LCMV, delay-and-sum, the post-filter, and
the pre-roll that starts each source's audio before its track."""

from flowears.lazy import lazy_attributes

# a block's module is imported when a graph names the block: a run imports only what its graph uses
_WHERE = {
    "Gss": "gss",
    "Mvdr": "mvdr",
    "DelayAndSum": "delay_and_sum",
    "PostFilter": "postfilter",
    "Preroll": "preroll",
}
__getattr__ = lazy_attributes("flowears.blocks.sep", _WHERE)

__all__ = list(_WHERE)
