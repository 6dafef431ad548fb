"""The on-disk cache of grasp labels: one .npz per (object model, annotation parameters).

The key hashes everything that determines the labels, so a changed model or parameter set
misses the cache instead of reading stale labels. Files are written atomically
(craft_ros.atomic); an unreadable one is reported and re-annotated, never trusted.

The labels of every seen object ship with the package (SHIPPED_LABELS, made by
`craft annotate all --cache craft_ros/grasp_labels`): a cache given them copies a shipped file on
a miss instead of annotating, which would take a fresh clone's first collection ~100 s.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import zipfile
from collections.abc import Callable, Mapping
from enum import StrEnum
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from craft_ros.atomic import write_atomic
from craft_ros.catalog import CatalogObject, get_object
from craft_ros.errors import ConfigError
from craft_ros.geometry import Pose
from craft_ros.grasps import AnnotationParams, AnnotationResult, Grasp, GraspError, _vec

CACHE_VERSION = 1

SHIPPED_LABELS = Path(__file__).resolve().parent / "grasp_labels"

# Per-object changes to the default AnnotationParams, by catalog name. They enter the object's
# label key like any parameter, so only the objects named here get new labels (and cache files).
ANNOTATION_OVERRIDES: Mapping[str, Mapping[str, Any]] = {
    # The curved duck has force-closure contacts reachable from above only around its head
    # (27 mm wide, TCP 32-39 mm above the table); its body is widest 12 mm above the table,
    # where the fingertips would meet it. 128 random seeds gave 98 labels and no feasible
    # grasp in 20 train scenes; every surface point (~1460) as a seed gives ~1270 labels,
    # feasible in 20 of 20 (bags/results/canonical_grasps.md).
    "yellow_duck": {"seeds": 2048},
}


class CorruptCacheError(GraspError):
    """A grasp cache file exists but cannot be read back."""


def annotation_params(obj: CatalogObject | str) -> AnnotationParams:
    """The annotation parameters of a catalog object: the defaults with its
    ANNOTATION_OVERRIDES; ConfigError for an unknown object."""
    obj = get_object(obj) if isinstance(obj, str) else obj
    return dataclasses.replace(AnnotationParams(), **ANNOTATION_OVERRIDES.get(obj.name, {}))


def label_key(obj: CatalogObject, params: AnnotationParams) -> str:
    """Hex SHA-256 of everything that determines the labels: the model and the parameters."""
    blob = json.dumps({"version": CACHE_VERSION, "model": obj.model_key,
                       "params": params.to_dict()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def label_seed(obj: CatalogObject, params: AnnotationParams) -> int:
    """A deterministic RNG seed for annotating obj with params (same key, same labels)."""
    return int(label_key(obj, params)[:16], 16)


class CacheStatus(StrEnum):
    """How a cache lookup went."""

    HIT = "cache hit"
    SHIPPED = "copied from the shipped labels"
    MISS = "annotated"
    FORCED = "re-annotated (forced)"
    CORRUPT = "re-annotated (cache file unreadable)"


class CacheOutcome(NamedTuple):
    """Result of GraspCache.get_or_annotate."""

    result: AnnotationResult
    status: CacheStatus
    problem: str  # why the cache file was unreadable, "" otherwise
    path: Path


_ARRAYS = ("position", "orientation", "width", "bite_depth", "min_friction", "quality",
           "contacts")


class GraspCache:
    """Grasp labels on disk, one .npz per (model, parameters) key; writes are atomic.

    With `shipped` (a read-only directory of the same layout, e.g. SHIPPED_LABELS), a miss
    copies the shipped file of the same key, if it reads back, before annotating.
    """

    def __init__(self, directory: str | os.PathLike[str],
                 shipped: str | os.PathLike[str] | None = None) -> None:
        self.directory = Path(directory)
        self.shipped = None if shipped is None else Path(shipped)
        self._labels: dict[str, tuple[Grasp, ...]] = {}

    def labels_of(self, target: str) -> tuple[Grasp, ...]:
        """A catalog object's labels for its annotation_params, read once; ConfigError saying
        how to make them if there are none."""
        if target not in self._labels:
            obj = get_object(target)
            result = self.load(obj, annotation_params(obj))
            if result is None:
                raise ConfigError(f"no grasp labels for {target} in {self.directory} "
                                  f"(run `craft annotate {target}`)")
            self._labels[target] = result.grasps
        return self._labels[target]

    def path(self, obj: CatalogObject, params: AnnotationParams) -> Path:
        """The file holding obj's labels for params."""
        return self.directory / f"{label_key(obj, params)[:32]}.npz"

    def load(self, obj: CatalogObject, params: AnnotationParams) -> AnnotationResult | None:
        """Cached labels, None if there are none; CorruptCacheError if the file is unreadable."""
        path = self.path(obj, params)
        if not path.exists():
            return None
        try:
            with np.load(path, allow_pickle=False) as f:
                meta = json.loads(str(f["meta"]))
                arrays = {k: np.asarray(f[k], dtype=np.float64) for k in _ARRAYS}
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile,
                json.JSONDecodeError) as e:
            raise CorruptCacheError(f"{path}: {type(e).__name__}: {e}") from None
        if not isinstance(meta, dict) or meta.get("key") != label_key(obj, params):
            raise CorruptCacheError(f"{path}: stored key does not match {obj.model_key}")
        n = arrays["width"].shape[0]
        shapes = {"position": (n, 3), "orientation": (n, 4), "width": (n,), "bite_depth": (n,),
                  "min_friction": (n,), "quality": (n,), "contacts": (n, 2, 3)}
        bad = [k for k, s in shapes.items() if arrays[k].shape != s]
        if bad or not all(np.isfinite(v).all() for v in arrays.values()):
            raise CorruptCacheError(f"{path}: malformed arrays {bad or 'with NaN/inf'}")
        try:
            grasps = tuple(
                Grasp(Pose(_vec(arrays["position"][k]),
                           tuple(float(v) for v in arrays["orientation"][k])),  # type: ignore[arg-type]
                      float(arrays["width"][k]), float(arrays["bite_depth"][k]),
                      float(arrays["min_friction"][k]), float(arrays["quality"][k]),
                      (_vec(arrays["contacts"][k, 0]), _vec(arrays["contacts"][k, 1])))
                for k in range(n))
            return AnnotationResult(grasps, int(meta["candidates"]), int(meta["points"]),
                                    float(meta["seconds"]))
        except (KeyError, TypeError, ValueError) as e:
            raise CorruptCacheError(f"{path}: bad metadata: {e}") from None

    def store(self, obj: CatalogObject, params: AnnotationParams,
              result: AnnotationResult) -> Path:
        """Write result atomically; returns the path."""
        path = self.path(obj, params)
        gs = result.grasps
        meta = {"key": label_key(obj, params), "model": obj.model_key, "object": obj.name,
                "params": params.to_dict(), "candidates": result.candidates,
                "points": result.points, "seconds": result.seconds, "version": CACHE_VERSION}
        arrays = {
            "position": np.array([g.pose.position for g in gs], np.float64).reshape(-1, 3),
            "orientation": np.array([g.pose.orientation for g in gs], np.float64).reshape(-1, 4),
            "width": np.array([g.width for g in gs], np.float64),
            "bite_depth": np.array([g.bite_depth for g in gs], np.float64),
            "min_friction": np.array([g.min_friction for g in gs], np.float64),
            "quality": np.array([g.quality for g in gs], np.float64),
            "contacts": np.array([g.contacts for g in gs], np.float64).reshape(-1, 2, 3),
        }
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise GraspError(f"cannot write the grasp cache in {self.directory}: {e}") from None
        try:
            write_atomic(path, lambda f: np.savez_compressed(
                f, meta=np.array(json.dumps(meta)), **arrays))  # type: ignore[arg-type]
        except OSError as e:
            raise GraspError(f"cannot write {path}: {e}") from None
        return path

    def _shipped(self, obj: CatalogObject, params: AnnotationParams) -> AnnotationResult | None:
        """The shipped labels of (obj, params); None if there are none or they do not read back
        (then they are annotated like any miss)."""
        if self.shipped is None or self.shipped.resolve() == self.directory.resolve():
            return None
        try:
            return GraspCache(self.shipped).load(obj, params)
        except CorruptCacheError:
            return None

    def get_or_annotate(self, obj: CatalogObject, params: AnnotationParams,
                        compute: Callable[[], AnnotationResult],
                        force: bool = False) -> CacheOutcome:
        """Cached labels, else the shipped ones copied, else compute() stored (always when
        force)."""
        path = self.path(obj, params)
        problem = ""
        if not force:
            try:
                cached = self.load(obj, params)
            except CorruptCacheError as e:
                problem = str(e)
            else:
                if cached is not None:
                    return CacheOutcome(cached, CacheStatus.HIT, "", path)
            shipped = self._shipped(obj, params)
            if shipped is not None:
                self.store(obj, params, shipped)
                return CacheOutcome(shipped, CacheStatus.SHIPPED, problem, path)
        result = compute()
        self.store(obj, params, result)
        status = (CacheStatus.FORCED if force else
                  CacheStatus.CORRUPT if problem else CacheStatus.MISS)
        return CacheOutcome(result, status, problem, path)


