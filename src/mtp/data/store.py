"""Shard files and the manifest of a precomputed dataset.

A shard is one file written once and renamed into place (never seen half-written)::

    b"MTPSHRD1" | raster 0 | raster 1 | ... | metadata (.npz bytes) | footer

footer = metadata offset (u64) | metadata length (u64) | metadata CRC32 (u32) | b"MTPSHRD1".
Each raster is a C x S x S uint8 array, encoded losslessly by the shard's codec; its byte
range and CRC32 are in the metadata, next to the per-sample fields of
:func:`mtp.data.samples.sample_fields` plus ``scene_id`` and ``track_id`` strings, and an
``info`` JSON string (split, scenes) about the shard as a whole.

Codecs: ``raw`` (bytes as they are), ``zlib`` (level 1 on the raw bytes), ``png``.
``benchmarks/store_codecs.py`` measures them; ``zlib`` is the default.
"""
from __future__ import annotations

import io
import json
import os
import re
import struct
import zlib
from pathlib import Path

import cv2
import numpy as np

MAGIC = b"MTPSHRD1"
FOOTER = struct.Struct("<QQI8s")
SCHEMA_VERSION = 4  # 2: maneuver_probs refer to the horizon (mtp.data.samples); 3: splits by scene-id hash,
                    # skipped scenes and dropped samples counted (mtp.data.precompute)
CODECS = ("raw", "zlib", "png")


class ShardError(IOError):
    """A shard that is missing, truncated or corrupt; the message names the file."""


def encode_raster(raster: np.ndarray, codec: str) -> bytes:
    """(C, S, S) uint8 -> bytes."""
    raster = np.ascontiguousarray(raster, dtype=np.uint8)
    if codec == "raw":
        return raster.tobytes()
    if codec == "zlib":
        return zlib.compress(raster.tobytes(), 1)
    if codec == "png":
        c = raster.shape[0]
        if c not in (1, 3, 4):
            raise ValueError(f"png codec stores 1, 3 or 4 channels, got {c}")
        ok, buf = cv2.imencode(".png", raster.transpose(1, 2, 0), [cv2.IMWRITE_PNG_COMPRESSION, 1])
        if not ok:
            raise ValueError("png encoding failed")
        return buf.tobytes()
    raise ValueError(f"data.store.codec must be one of {CODECS}, got '{codec}'")


def decode_raster(blob: bytes, codec: str, shape: tuple) -> np.ndarray:
    if codec == "raw":
        return np.frombuffer(blob, np.uint8).reshape(shape)
    if codec == "zlib":
        return np.frombuffer(zlib.decompress(blob), np.uint8).reshape(shape)
    img = cv2.imdecode(np.frombuffer(blob, np.uint8), cv2.IMREAD_UNCHANGED)
    return (img[None] if img.ndim == 2 else img.transpose(2, 0, 1)).reshape(shape)


def atomic_write_bytes(path: Path, chunks) -> int:
    """Write ``chunks`` to ``path`` through a temp file in the same folder, fsync, rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    size = 0
    with open(tmp, "wb") as f:
        for c in chunks:
            f.write(c)
            size += len(c)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return size


def refuse_to_replace(paths, overwrite: bool, key: str) -> None:
    """Before any work: a FileExistsError naming every one of ``paths`` (the files a command is about
    to write) that exists, unless ``overwrite``; a folder or link in their place is refused even then."""
    paths = [Path(p) for p in paths]
    odd = [p for p in paths if p.is_symlink() or p.exists() and not p.is_file()]
    if odd:
        raise FileExistsError(f"{key}: {odd[0]} is {'a link' if odd[0].is_symlink() else 'not a file'}; mtp writes "
                              f"only plain files there: choose another {key}")
    there = [str(p) for p in paths if p.exists()]
    if there and not overwrite:
        raise FileExistsError(f"{key}: {', '.join(there)} exist{'s' if len(there) == 1 else ''}; choose another {key} "
                              f"or pass overwrite=true to replace {'it' if len(there) == 1 else 'them'}")


SQLITE_MAGIC = b"SQLite format 3\x00"


def sqlite_problem(path: Path) -> str | None:
    """Why ``path`` cannot be used as an SQLite database file (None: it can): a folder or link in
    its place, or a file that is not empty and not an SQLite database (SQLite would overwrite a
    small one or refuse a large one, after the work)."""
    path = Path(path)
    if path.is_symlink() or path.exists() and not path.is_file():
        return f"{path} is {'a link' if path.is_symlink() else 'a folder'}, not an SQLite database file"
    if path.is_file() and path.stat().st_size:
        with open(path, "rb") as f:
            if f.read(len(SQLITE_MAGIC)) != SQLITE_MAGIC:
                return f"{path} exists and is not an SQLite database (mtp will not overwrite it)"
    return None


def atomic_write_json(path: Path, obj) -> None:
    atomic_write_bytes(path, [json.dumps(obj, indent=1, sort_keys=True).encode()])


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, [text.encode()])


def write_shard(path: Path, rasters: list[bytes], fields: dict[str, np.ndarray], codec: str,
                raster_shape: tuple) -> int:
    """Write one shard; returns its size in bytes."""
    offsets = np.zeros(len(rasters) + 1, np.int64)
    offsets[0] = len(MAGIC)
    offsets[1:] = len(MAGIC) + np.cumsum([len(b) for b in rasters])
    meta = dict(fields)
    meta.update(raster_offset=offsets, raster_crc=np.array([zlib.crc32(b) for b in rasters], np.uint32),
                codec=np.array(codec), raster_shape=np.array(raster_shape, np.int64),
                schema_version=np.array(SCHEMA_VERSION))
    buf = io.BytesIO()
    np.savez(buf, **meta)
    meta_bytes = buf.getvalue()
    footer = FOOTER.pack(int(offsets[-1]), len(meta_bytes), zlib.crc32(meta_bytes), MAGIC)
    return atomic_write_bytes(path, [MAGIC, *rasters, meta_bytes, footer])


def read_footer(path: Path) -> tuple[int, int, int, int]:
    """(metadata offset, metadata length, metadata CRC, file size) of a shard, from its header and
    footer alone (two small reads); ShardError when it is missing, not a shard, or cut short."""
    path = Path(path)
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            if size < len(MAGIC) + FOOTER.size or f.read(len(MAGIC)) != MAGIC:
                raise ShardError(f"{path}: not an mtp shard (bad header or truncated)")
            f.seek(size - FOOTER.size)
            meta_off, meta_len, meta_crc, magic = FOOTER.unpack(f.read(FOOTER.size))
    except FileNotFoundError as e:
        raise ShardError(f"{path}: shard file is missing") from e
    if magic != MAGIC or meta_off + meta_len + FOOTER.size != size:
        raise ShardError(f"{path}: truncated or corrupt shard (footer does not match file size)")
    return meta_off, meta_len, meta_crc, size


class Shard:
    """Read access to one shard. Opens its file lazily, so it can cross process forks."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._fd = None
        self._pid = None
        meta_off, meta_len, meta_crc, _ = read_footer(self.path)
        try:
            with open(self.path, "rb") as f:
                f.seek(meta_off)
                meta_bytes = f.read(meta_len)
        except FileNotFoundError as e:
            raise ShardError(f"{self.path}: shard file is missing") from e
        if zlib.crc32(meta_bytes) != meta_crc:
            raise ShardError(f"{self.path}: corrupt shard (metadata checksum mismatch)")
        with np.load(io.BytesIO(meta_bytes), allow_pickle=False) as z:
            meta = {k: z[k] for k in z.files}
        if int(meta.pop("schema_version")) != SCHEMA_VERSION:
            raise ShardError(f"{self.path}: shard schema version differs from {SCHEMA_VERSION}; precompute again")
        self.codec = str(meta.pop("codec"))
        self.raster_shape = tuple(int(x) for x in meta.pop("raster_shape"))
        self.offsets = meta.pop("raster_offset")
        self.crc = meta.pop("raster_crc")
        if self.offsets[-1] != meta_off:
            raise ShardError(f"{self.path}: corrupt shard (raster index does not match the data region)")
        self.info = json.loads(str(meta.pop("info"))) if "info" in meta else {}
        self.fields = meta

    def __len__(self) -> int:
        return len(self.crc)

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_fd"] = None
        return state

    def _handle(self) -> int:
        if self._fd is None or self._pid != os.getpid():
            self._fd, self._pid = os.open(self.path, os.O_RDONLY), os.getpid()
        return self._fd

    def raster(self, i: int) -> np.ndarray:
        """(C, S, S) uint8 raster of sample i, checksum-verified."""
        start, end = int(self.offsets[i]), int(self.offsets[i + 1])
        blob = os.pread(self._handle(), end - start, start)
        if len(blob) != end - start or zlib.crc32(blob) != int(self.crc[i]):
            raise ShardError(f"{self.path}: corrupt raster {i} (checksum mismatch)")
        try:
            return decode_raster(blob, self.codec, self.raster_shape)
        except (zlib.error, ValueError, cv2.error) as e:
            raise ShardError(f"{self.path}: cannot decode raster {i} ({e})") from e

    def verify(self) -> None:
        """Check every raster's bytes against its CRC (no decoding); ShardError names the first bad one."""
        start, end = int(self.offsets[0]), int(self.offsets[-1])
        fd = self._handle()
        data = os.pread(fd, end - start, start)
        if len(data) != end - start:
            raise ShardError(f"{self.path}: truncated raster data")
        view = memoryview(data)
        for i in range(len(self)):
            a, b = int(self.offsets[i]) - start, int(self.offsets[i + 1]) - start
            if zlib.crc32(view[a:b]) != int(self.crc[i]):
                raise ShardError(f"{self.path}: corrupt raster {i} (checksum mismatch)")

    def close(self):
        if self._fd is not None and self._pid == os.getpid():
            os.close(self._fd)
        self._fd = None


DATASET_FORMAT = "mtp-dataset"  # manifest.json's "format": the folder is a dataset mtp made
OWN_NAME = re.compile(r"(manifest\.json|(train|val|test)-\d{5}\.shard)")
OWN_TEMP = re.compile(r"\.(manifest\.json|(train|val|test)-\d{5}\.shard)\.tmp-\d+")
_HASH = re.compile(r"[0-9a-f]{12}")


class ForeignFolder(ShardError):
    """A dataset folder (or a file in it) that mtp did not make: mtp reads, replaces and deletes
    nothing there."""


def is_mtp_manifest(manifest) -> bool:
    """Whether a parsed ``manifest.json`` is one mtp wrote: ``format: mtp-dataset`` (or, before the
    field, the schema of earlier versions: an int ``schema_version``, a 12-hex ``config_hash``, the
    ``config`` and the planned ``shard_files`` of our names)."""
    if not isinstance(manifest, dict):
        return False
    if manifest.get("format") == DATASET_FORMAT:
        return True
    files = manifest.get("shard_files")
    return (isinstance(manifest.get("schema_version"), int) and isinstance(manifest.get("config"), dict)
            and isinstance(manifest.get("config_hash"), str) and bool(_HASH.fullmatch(manifest["config_hash"]))
            and isinstance(files, list) and all(isinstance(f, str) and OWN_NAME.fullmatch(f) and f != "manifest.json"
                                                for f in files))


def is_mtp_shard(path: Path) -> bool:
    """A regular file named as our shards are, that starts with our magic bytes."""
    path = Path(path)
    if not (OWN_NAME.fullmatch(path.name) and path.name != "manifest.json") or path.is_symlink() or not path.is_file():
        return False
    try:
        with open(path, "rb") as f:
            return f.read(len(MAGIC)) == MAGIC
    except OSError:
        return False


def foreign_entries(folder: Path) -> list[str]:
    """The entries of ``folder`` that are not mtp's dataset files (shards with our header, our temp
    files; ``manifest.json`` is judged by its content, elsewhere), sorted, folders with a ``/``."""
    out = []
    for p in sorted(Path(folder).iterdir()):
        if p.name == "manifest.json" or is_mtp_shard(p) or (OWN_TEMP.fullmatch(p.name) and p.is_file()
                                                             and not p.is_symlink()):
            continue
        out.append(p.name + ("/" if p.is_dir() else ""))
    return out


def listing(names: list[str], limit: int = 4) -> str:
    """``a, b, c, d and 3 more``."""
    head = ", ".join(names[:limit])
    return head + (f" and {len(names) - limit} more" if len(names) > limit else "")


def read_manifest(shard_dir: Path) -> dict | None:
    """The manifest of the mtp dataset in ``shard_dir``, None where there is none. A ``manifest.json``
    that is not one of ours (not JSON, not our schema) is a :class:`ForeignFolder` in one line that
    lists what the folder holds and suggests nothing destructive; only where every other entry is an
    mtp shard does it name ``verify=true`` (which then rebuilds the manifest from them)."""
    folder = Path(shard_dir)
    path = folder / "manifest.json"
    if not path.exists():
        return None
    try:
        manifest = json.loads(path.read_text())
        reason = None if is_mtp_manifest(manifest) else "not an mtp dataset manifest"
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as e:
        manifest, reason = None, f"corrupt manifest ({str(e).splitlines()[0][:80]})"
    except OSError as e:
        raise ShardError(f"{path}: cannot read the manifest ({e.strerror or e})") from None
    if reason is None:
        return manifest
    others = foreign_entries(folder)
    shards = [p.name for p in folder.iterdir() if is_mtp_shard(p)]
    if reason.startswith("corrupt") and shards and not others:
        raise ShardError(f"{path}: {reason}; the folder's other files are {len(shards)} mtp shards: rebuild the "
                         f"manifest from them with `python src/precompute.py verify=true` and the data/raster settings "
                         f"that made it (it re-renders only what is bad)")
    held = listing(["manifest.json", *sorted(shards)[:1], *others]) if (shards or others) else "manifest.json only"
    raise ForeignFolder(f"{path}: {reason}, so {folder} is not a dataset mtp made (it holds {held}); mtp changes "
                        f"nothing there: choose another data.store.dir")
