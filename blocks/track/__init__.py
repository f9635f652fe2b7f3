"""Tracking: potential sources in, tracked sources with persistent ids out (paper section 2.3)."""

from flowears.lazy import lazy_attributes

# a block's module is imported when a graph names the block: a run imports only what its graph uses
_WHERE = {
    "ParticleFilter": "particle_filter",
    "Kalman": "kalman",
}
__getattr__ = lazy_attributes("flowears.blocks.track", _WHERE)

__all__ = list(_WHERE)
