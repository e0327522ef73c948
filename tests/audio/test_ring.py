import numpy as np

from livedance.audio.ring import RingBuffer


def test_write_read_across_the_wrap():
    ring = RingBuffer(10, 2)
    out = np.zeros((4, 2), dtype=np.float32)
    data = np.arange(40, dtype=np.float32).reshape(20, 2)
    got = []
    for k in range(0, 20, 3):
        ring.write(data[k : k + 3])
        while ring.read_into(out):
            got.append(out.copy())
    got = np.concatenate(got)
    assert np.array_equal(got, data[: len(got)]) and len(got) == 20 - 20 % 4
    assert ring.overruns == 0


def test_overrun_skips_to_newest_and_counts():
    ring = RingBuffer(8)
    ring.write(np.arange(20, dtype=np.float32)[:, None])  # more than the capacity
    out = np.zeros((4, 1), dtype=np.float32)
    assert ring.read_into(out)
    assert ring.overruns == 1 and ring.overrun_frames == 16
    assert np.array_equal(out[:, 0], [16, 17, 18, 19])
    assert not ring.read_into(out)


def test_shared_buffers_are_used_in_place():
    buf = np.zeros((16, 1), dtype=np.float32)
    counter = np.zeros(1, dtype=np.int64)
    writer = RingBuffer(16, 1, buffer=buf, counter=counter)
    reader = RingBuffer(16, 1, buffer=buf, counter=counter)
    writer.write(np.ones((5, 1), dtype=np.float32))
    assert counter[0] == 5 and reader.available() == 5
    out = np.zeros((5, 1), dtype=np.float32)
    assert reader.read_into(out) and out.sum() == 5
