import numpy as np
import pytest

from mtp.data.store import CODECS, Shard, ShardError, encode_raster, write_shard


def _write(path, codec="zlib", k=5, size=16):
    rng = np.random.default_rng(0)
    rasters = [(rng.random((3, size, size)) < 0.2).astype(np.uint8) * rng.integers(0, 255, (3, size, size),
                                                                                     dtype=np.uint8) for _ in range(k)]
    fields = {"t": np.arange(k, dtype=np.int32), "future": rng.normal(size=(k, 4, 2)).astype(np.float32)}
    write_shard(path, [encode_raster(r, codec) for r in rasters], fields, codec, (3, size, size))
    return rasters, fields


@pytest.mark.parametrize("codec", CODECS)
def test_roundtrip_is_lossless(tmp_path, codec):
    rasters, fields = _write(tmp_path / "a.shard", codec)
    shard = Shard(tmp_path / "a.shard")
    assert len(shard) == 5 and shard.codec == codec
    for i, r in enumerate(rasters):
        np.testing.assert_array_equal(shard.raster(i), r)
    np.testing.assert_array_equal(shard.fields["future"], fields["future"])
    assert not list(tmp_path.glob(".*tmp*")), "temp file left behind"


def test_truncated_and_corrupt_shards_name_the_file(tmp_path):
    path = tmp_path / "b.shard"
    _write(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ShardError, match="b.shard.*truncated"):
        Shard(path)
    # A flipped byte inside a raster is caught on read.
    corrupt = bytearray(data)
    corrupt[20] ^= 0xFF
    path.write_bytes(bytes(corrupt))
    shard = Shard(path)
    with pytest.raises(ShardError, match="b.shard: corrupt raster 0"):
        shard.raster(0)
    with pytest.raises(ShardError, match="missing"):
        Shard(tmp_path / "nope.shard")


def test_unknown_codec_rejected():
    with pytest.raises(ValueError, match="codec must be one of"):
        encode_raster(np.zeros((3, 4, 4), np.uint8), "jpeg")
