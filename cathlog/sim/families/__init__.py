"""Anatomy families: procedurally generated ``cathlog.phantom/1`` phantoms.

A family (``renal``, ``arch``, ``bifurcation``) is a generator of anatomies drawn from
documented parameter ranges (:mod:`cathlog.sim.families.ranges`). ``generate(family, seed)`` is
pure and deterministic: the same family and seed give the same file, byte for byte. A seed
draws candidates ``attempt = 0, 1, ...`` (each from its own random stream) until one passes the
geometric checks (:mod:`cathlog.sim.families.checks`); the rejected attempts are reported.
The phantom's ``generator`` field holds the family, seed, attempt, generator version and the
drawn parameters, so a recorded episode names what regenerates its anatomy.

The env takes a family as its phantom (``EnvConfig.phantom``), spelled::

    family:renal                 each reset draws the anatomy of the episode's seed
    family:renal?pool=50         a fixed pool: the anatomies of seeds 0..49, seed s -> s mod 50
    family:renal?pool=50&seed=7  the pool of seeds 7..56

This package knows nothing of policies: the expert's solvability check, which needs the
demonstrator, lives in :mod:`cathlog.control.solvable`.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from urllib.parse import parse_qsl

import numpy as np

from cathlog.errors import PhantomError
from cathlog.sim.families import arch, bifurcation, renal
from cathlog.sim.families.checks import check_phantom
from cathlog.sim.families.geometry import PhantomSpec, phantom_text
from cathlog.sim.families.ranges import CAMERA
from cathlog.sim.phantom import Phantom, parse_phantom

# Bump when a change of ranges or construction changes what a seed draws: recordings name it.
GENERATOR_VERSION = "cathlog.families/1"
PREFIX = "family:"
MAX_ATTEMPTS = 64  # candidates per seed before giving up (none has needed more than ~10)

FAMILIES: dict[str, Callable[[np.random.Generator], PhantomSpec]] = {
    "renal": renal.draw,
    "arch": arch.draw,
    "bifurcation": bifurcation.draw,
}


@dataclass(frozen=True, eq=False)
class Generated:
    """One generated phantom: the kept candidate and the attempts rejected before it."""

    family: str
    seed: int
    attempt: int  # the kept candidate's attempt number (= rejections before it)
    text: str  # the cathlog.phantom/1 file, verbatim
    phantom: Phantom
    params: dict
    rejected: tuple[tuple[int, str], ...] = field(default_factory=tuple)  # (attempt, reason)

    @property
    def file_name(self) -> str:
        return f"{self.family}-{self.seed:06d}.json"

    def provenance(self) -> dict:
        """What regenerates it (recorded with each episode)."""
        return {
            "family": self.family,
            "seed": self.seed,
            "attempt": self.attempt,
            "version": GENERATOR_VERSION,
        }


def family_names() -> list[str]:
    return list(FAMILIES)


def _check_family(family: str) -> None:
    if family not in FAMILIES:
        raise PhantomError(
            f"unknown anatomy family {family!r}; families: {', '.join(FAMILIES)} "
            f"(e.g. --phantom {PREFIX}renal)"
        )


def candidate(family: str, seed: int, attempt: int) -> tuple[str, PhantomSpec]:
    """The JSON text of candidate ``attempt`` of ``seed`` (unchecked) and its spec."""
    _check_family(family)
    if seed < 0 or attempt < 0:
        raise PhantomError(f"family seed and attempt must be >= 0, got {seed} and {attempt}")
    key = zlib.crc32(family.encode())  # a stable number per family: its own random streams
    rng = np.random.default_rng(np.random.SeedSequence([key, int(seed), int(attempt)]))
    spec = FAMILIES[family](rng)
    spec.name = f"{family}-{seed}"
    spec.generator = {
        "family": family,
        "seed": int(seed),
        "attempt": int(attempt),
        "version": GENERATOR_VERSION,
        **spec.generator,
    }
    return phantom_text(spec, CAMERA), spec


def generate(family: str, seed: int) -> Generated:
    """The phantom of ``family`` and ``seed``: the first candidate that passes the checks."""
    rejected: list[tuple[int, str]] = []
    for attempt in range(MAX_ATTEMPTS):
        text, spec = candidate(family, seed, attempt)
        try:
            phantom = parse_phantom(text, origin_of(family, seed))
        except PhantomError as err:  # a generator bug the checks should have caught
            reason = f"loader (attempt {attempt}): {err}"
        else:
            reason = check_phantom(phantom)
            if not reason:
                params = spec.generator.get("params", {})
                return Generated(family, seed, attempt, text, phantom, params, tuple(rejected))
        rejected.append((attempt, reason))
    raise PhantomError(
        f"{PREFIX}{family} seed {seed}: no candidate of {MAX_ATTEMPTS} passed the checks "
        f"(last: {rejected[-1][1]}); try another seed"
    )


def origin_of(family: str, seed: int) -> str:
    """The ``path`` of a generated phantom: the one-anatomy pool that reproduces it, so an env
    given the loaded phantom saves a config that names it."""
    return str(FamilySpec(family, 1, seed))


@dataclass(frozen=True)
class FamilySpec:
    """A parsed ``family:NAME[?pool=N[&seed=K]]`` phantom argument."""

    family: str
    pool: int = 0  # 0: a new anatomy every seed; N: the anatomies of seeds K..K+N-1
    pool_seed: int = 0  # K

    def phantom_seed(self, episode_seed: int) -> int:
        """The family seed of the anatomy an episode reset with ``episode_seed`` runs in."""
        if self.pool:
            return self.pool_seed + int(episode_seed) % self.pool
        return int(episode_seed)

    def __str__(self) -> str:
        if not self.pool:
            return f"{PREFIX}{self.family}"
        tail = f"&seed={self.pool_seed}" if self.pool_seed else ""
        return f"{PREFIX}{self.family}?pool={self.pool}{tail}"


def is_family(phantom: str) -> bool:
    return isinstance(phantom, str) and phantom.startswith(PREFIX)


def parse_family(text: str) -> FamilySpec:
    """``family:renal?pool=50&seed=7`` -> FamilySpec; one PhantomError naming what is wrong."""
    if not is_family(text):
        raise PhantomError(f"{text!r} is not a family phantom (expected {PREFIX}NAME)")
    name, _, query = text[len(PREFIX) :].partition("?")
    _check_family(name)
    options: dict[str, int] = {}
    for key, value in parse_qsl(query, keep_blank_values=True, strict_parsing=False):
        if key not in ("pool", "seed"):
            raise PhantomError(
                f"--phantom {text!r}: unknown option {key!r}; expected pool=N and/or seed=K "
                f"(e.g. {PREFIX}{name}?pool=50)"
            )
        try:
            options[key] = int(value)
        except ValueError:
            raise PhantomError(
                f"--phantom {text!r}: {key}={value!r} is not a whole number"
            ) from None
    if query and not options:
        raise PhantomError(f"--phantom {text!r}: expected ?pool=N[&seed=K] after the family")
    pool, seed = options.get("pool", 0), options.get("seed", 0)
    if "pool" in options and pool < 1:
        raise PhantomError(f"--phantom {text!r}: pool must be >= 1, got {pool}")
    if seed < 0:
        raise PhantomError(f"--phantom {text!r}: seed must be >= 0, got {seed}")
    if "seed" in options and not pool:
        raise PhantomError(f"--phantom {text!r}: seed=K sets a pool's first seed; add pool=N")
    return FamilySpec(name, pool, seed)


def phantom_label(phantom: str) -> str:
    """A file-name-safe label of a ``--phantom`` argument, for default output folders:
    ``renal`` -> ``renal``, ``path/my.json`` -> ``my``, ``family:renal?pool=50`` ->
    ``family-renal-pool50``."""
    if not is_family(phantom):
        from pathlib import Path

        return Path(phantom).stem
    spec = parse_family(phantom)
    label = f"family-{spec.family}"
    if spec.pool:
        label += f"-pool{spec.pool}" + (f"-from{spec.pool_seed}" if spec.pool_seed else "")
    return label


def provenance_of(phantom: Phantom) -> dict | None:
    """The ``generator`` record of a generated phantom's file (family, seed, attempt,
    version, params), or None for a hand-made one."""
    import json

    try:
        doc = json.loads(phantom.source)
    except (ValueError, TypeError):
        return None
    gen = doc.get("generator") if isinstance(doc, dict) else None
    return gen if isinstance(gen, dict) else None


__all__ = [
    "FAMILIES",
    "GENERATOR_VERSION",
    "PREFIX",
    "FamilySpec",
    "Generated",
    "candidate",
    "check_phantom",
    "family_names",
    "generate",
    "is_family",
    "parse_family",
    "phantom_label",
    "provenance_of",
]
