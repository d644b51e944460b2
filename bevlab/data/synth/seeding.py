"""Deterministic random streams and tokens: everything derives from the seed and a key, never from order."""

from __future__ import annotations

import hashlib
import uuid

import numpy as np


def _key_ints(seed: int, keys: tuple[object, ...]) -> list[int]:
    digest = hashlib.sha256(repr((int(seed), *keys)).encode()).digest()
    return [int.from_bytes(digest[i : i + 4], "little") for i in range(0, 32, 4)]


def rng(seed: int, *keys: object) -> np.random.Generator:
    """An independent ``np.random.Generator`` for ``(seed, *keys)`` (e.g. ``rng(0, "scene", 3)``)."""
    return np.random.default_rng(np.random.SeedSequence(_key_ints(seed, keys)))


def token(seed: int, *keys: object) -> str:
    """A nuScenes-style token (32 hex digits) for ``(seed, *keys)``."""
    return hashlib.md5(repr(("bevlab-synth", int(seed), *keys)).encode()).hexdigest()


def uuid_for(seed: int, *keys: object) -> str:
    """An Argoverse 2 style UUID string for ``(seed, *keys)``."""
    return str(uuid.UUID(token(seed, *keys)))
