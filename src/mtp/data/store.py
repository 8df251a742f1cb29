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


def read_manifest(shard_dir: Path) -> dict | None:
    path = Path(shard_dir) / "manifest.json"
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ShardError(f"{path}: corrupt manifest ({e}); repair the dataset with `python src/precompute.py "
                         f"verify=true` and the data/raster settings that made it (it rebuilds the manifest from "
                         f"the shards and re-renders only what is bad)") from e
