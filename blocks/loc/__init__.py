"""Sound source localization (paper section 2.2): ``loc.SrpPhat`` and ``loc.Music`` on icosphere grids."""

from flowears.lazy import lazy_attributes

# a block's module is imported when a graph names the block: a run imports only what its graph uses
_WHERE = {
    "SrpPhat": "srp_phat",
    "Music": "music",
}
__getattr__ = lazy_attributes("flowears.blocks.loc", _WHERE)

__all__ = list(_WHERE)
