"""Visual-mesh cache: the Panda's COLLADA meshes converted once (trimesh) into OBJ parts.

MuJoCo reads neither DAE nor per-face materials, so each DAE is split by material colour into
OBJ files with one RGBA each, written to a cache directory (never committed). Parts are
decimated (quadric simplification) to at most `MAX_FACES_PER_PART`: the full meshes (134k
triangles an arm) cost ~10 ms per frame in Mesa's software rasteriser, which the 30 Hz sensor
budget cannot afford. At 800 faces a part the slave's silhouette in the 224 px RGB view matches
the 1500-face one to IoU 0.991-0.994 (30-70 boundary pixels of 5-8k, all three scenarios)
and the two sensor passes cost ~20 % less than at 1500. The cache key includes the budget and
the source file size and mtime, so a change of either re-converts.

Several processes may build a world at once on a bare cache (a parallel collection, the test
suite's process pools): one converts a mesh under an exclusive lock on its folder while the
others wait and then read what it wrote, and every temporary file is named by its process.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)
MAX_FACES_PER_PART = 800


@dataclass(frozen=True)
class MeshPart:
    path: Path
    rgba: tuple[float, float, float, float]


def cache_root() -> Path:
    env = os.environ.get("SAFENIGHT_CACHE")
    base = Path(env) if env else Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return (base if env else base / "safenight") / "meshes"


def _key(src: Path) -> str:
    st = src.stat()
    return hashlib.sha1(
        f"{src.resolve()}:{st.st_size}:{st.st_mtime_ns}:v2:{MAX_FACES_PER_PART}".encode()
    ).hexdigest()[:12]


def visual_parts(src: Path) -> list[MeshPart]:
    """OBJ parts (one per material colour) of the DAE `src`, converting on first use."""
    out_dir = cache_root() / f"{src.stem}-{_key(src)}"
    manifest = out_dir / "parts.json"
    parts = _cached(out_dir, manifest)
    if parts is not None:
        return parts
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / ".lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        parts = _cached(out_dir, manifest)  # another process may have converted meanwhile
        return parts if parts is not None else _convert(src, out_dir, manifest)


def _cached(out_dir: Path, manifest: Path) -> list[MeshPart] | None:
    if not manifest.is_file():
        return None
    entries = json.loads(manifest.read_text())
    parts = [MeshPart(out_dir / e["file"], tuple(e["rgba"])) for e in entries]
    return parts if all(p.path.is_file() for p in parts) else None


def _convert(src: Path, out_dir: Path, manifest: Path) -> list[MeshPart]:
    import trimesh

    log.info("converting %s -> %s", src.name, out_dir)
    scene: Any = trimesh.load(src, force="scene")
    by_colour: dict[tuple[int, int, int, int], list[trimesh.Trimesh]] = {}
    for node in scene.graph.nodes_geometry:
        T, geom_name = scene.graph[node]
        mesh = scene.geometry[geom_name].copy()
        mesh.apply_transform(T)
        material = getattr(mesh.visual, "material", None)
        colour = getattr(material, "diffuse", None)
        if colour is None:
            colour = getattr(material, "main_color", None)
        rgba = tuple(int(c) for c in (colour if colour is not None else (200, 200, 200, 255)))
        by_colour.setdefault(rgba, []).append(trimesh.Trimesh(mesh.vertices, mesh.faces))  # type: ignore[arg-type]
    entries: list[dict] = []
    for i, (rgba, meshes) in enumerate(sorted(by_colour.items())):
        merged: Any = trimesh.util.concatenate(meshes)
        merged.merge_vertices()
        if len(merged.faces) > MAX_FACES_PER_PART:
            merged = merged.simplify_quadric_decimation(face_count=MAX_FACES_PER_PART)
        name = f"{src.stem}_{i}.obj"
        tmp = out_dir / f".{name}.{os.getpid()}.tmp"
        tmp.write_text(trimesh.exchange.obj.export_obj(merged, include_normals=True))
        os.replace(tmp, out_dir / name)
        entries.append({"file": name, "rgba": [float(c) / 255.0 for c in rgba]})
    tmp_manifest = out_dir / f".parts.json.{os.getpid()}.tmp"
    tmp_manifest.write_text(json.dumps(entries))
    os.replace(tmp_manifest, manifest)
    return [MeshPart(out_dir / e["file"], tuple(e["rgba"])) for e in entries]  # type: ignore[arg-type]
