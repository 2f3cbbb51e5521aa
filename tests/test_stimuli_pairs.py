"""A/B pairs composed into one video (stimuli.rendering.pairs) from two real renderings of one clip (the
tiny real build): side by side, each half is its rendering frame for frame, with a's audio;
one after the other, b follows a after the gap. Decoded and compared as a player shows them."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="module")
def two_versions(tiny_build):
    from stimuli.bundle.key import read_key

    key = read_key(tiny_build / "key")
    by_item: dict = {}
    for sid, e in key.entries.items():
        if not e.practice:
            by_item.setdefault(e.item, []).append(sid)
    item, (a, b, *_) = next((i, s) for i, s in by_item.items() if len(s) >= 2)
    clips = tiny_build / "bundle" / "clips"
    return clips / f"{a}.mp4", clips / f"{b}.mp4"


def _close(x, y) -> float:
    return float(np.abs(x.astype(int) - y.astype(int)).mean())


def test_side_by_side_shows_each_rendering_in_its_half_with_its_audio(two_versions, tmp_path):
    from PIL import Image

    from stimuli.rendering.encode import decode_frames, probe_mp4
    from stimuli.rendering.pairs import compose_pair

    a, b = two_versions
    ia = probe_mp4(a)
    out = compose_pair(a, b, tmp_path / "pair.mp4", gap_px=16)
    info = probe_mp4(out)
    assert (info.width, info.height, info.frames) == (2 * ia.width + 16, ia.height, ia.frames)
    assert info.video_codec == "h264" and info.pix_fmt == "yuv420p" and info.audio_codec == "aac"
    assert info.audio_duration == pytest.approx(ia.frames / ia.fps, abs=0.03)
    all_a, all_b = decode_frames(a), decode_frames(b)
    differ = max(all_a, key=lambda i: _close(all_a[i], all_b[i]))  # where the versions differ most
    k = [0, differ, ia.frames - 1]
    pair, fa, fb = decode_frames(out, k), all_a, all_b
    for i in k:
        left, gap, right = pair[i][:, :ia.width], pair[i][:, ia.width:ia.width + 16], pair[i][:, ia.width + 16:]
        assert _close(left, fa[i]) < 3 and _close(right, fb[i]) < 3, i  # one re-encode's loss
        assert gap.max() < 20  # the black gap (chroma bleeds a little at its edges)
    Image.fromarray(pair[differ]).save(tmp_path / "pair.png")  # looked at when this test was written
    # the halves are not interchangeable: where the versions differ, each half is its own
    left, right = pair[differ][:, :ia.width], pair[differ][:, ia.width + 16:]
    assert _close(fa[differ], fb[differ]) > 2 * _close(left, fa[differ])
    assert _close(left, fa[differ]) < _close(left, fb[differ]) and _close(right, fb[differ]) < _close(right, fa[differ])


def test_one_after_the_other_plays_b_after_the_gap(two_versions, tmp_path):
    from stimuli.rendering.encode import decode_frames, probe_mp4
    from stimuli.rendering.pairs import compose_pair

    a, b = two_versions
    ia, ib = probe_mp4(a), probe_mp4(b)
    out = compose_pair(a, b, tmp_path / "seq.mp4", layout="sequential", gap_s=1.0)
    info = probe_mp4(out)
    gap = int(round(ia.fps))
    assert info.frames == ia.frames + gap + ib.frames and info.width == ia.width
    assert info.audio_duration == pytest.approx(info.frames / info.fps, abs=0.03)
    seq = decode_frames(out, [3, ia.frames + gap // 2, ia.frames + gap + 3])
    assert _close(seq[3], decode_frames(a, [3])[3]) < 3
    assert seq[ia.frames + gap // 2].max() < 10  # the blank between them
    assert _close(seq[ia.frames + gap + 3], decode_frames(b, [3])[3]) < 3


def test_renderings_that_do_not_match_are_refused_naming_both(two_versions, tmp_path):
    from stimuli.rendering.encode import decode_frames, probe_mp4, write_mp4
    from stimuli.rendering.pairs import PairError, compose_pair

    a, _ = two_versions
    ia = probe_mp4(a)
    short = tmp_path / "short.mp4"
    frames = decode_frames(a, range(10))
    write_mp4(short, (frames[i] for i in range(10)), 10, ia.fps, np.zeros(4800, np.float32), 48000)
    with pytest.raises(PairError, match=r"short\.mp4: side by side needs the same length"):
        compose_pair(a, short, tmp_path / "x.mp4")
    assert not (tmp_path / "x.mp4").exists()
    small = tmp_path / "small.mp4"
    write_mp4(small, (frames[i][:64, :64] for i in range(10)), 10, ia.fps, np.zeros(4800, np.float32), 48000)
    with pytest.raises(PairError, match="one size and frame rate"):
        compose_pair(a, small, tmp_path / "y.mp4", layout="sequential")
    with pytest.raises(ValueError, match="gap_px must be even"):
        compose_pair(a, a, tmp_path / "z.mp4", gap_px=3)
