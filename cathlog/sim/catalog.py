"""Every phantom a ``--phantom`` argument can name, loaded by one function.

``load_phantom(name)`` takes a built-in name (``renal``), the path of a ``cathlog.phantom/1``
file (both :func:`cathlog.sim.phantom.load_phantom`) or one generated anatomy
(``family:renal?pool=1&seed=5``, :mod:`cathlog.sim.families`). It sits above both, so that
the file format (:mod:`cathlog.sim.phantom`) does not import the generators that write it.
"""

from __future__ import annotations

from pathlib import Path

from cathlog.errors import PhantomError
from cathlog.sim import families
from cathlog.sim import phantom as phantom_file
from cathlog.sim.phantom import Phantom, builtin_names

__all__ = ["builtin_names", "load_phantom"]


def load_phantom(name_or_path: str | Path) -> Phantom:
    """A built-in phantom by name, a phantom file by path, or one generated anatomy."""
    text_path = str(name_or_path)
    if text_path.startswith(families.PREFIX):
        spec = families.parse_family(text_path)
        if spec.pool != 1:
            raise PhantomError(
                f"phantom {text_path!r} is a family of anatomies, not one phantom; name one "
                f"with {families.PREFIX}{spec.family}?pool=1&seed=S (the anatomy of seed S)"
            )
        return families.generate(spec.family, spec.pool_seed).phantom
    return phantom_file.load_phantom(name_or_path)
