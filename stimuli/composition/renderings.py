"""Stimuli of the judged tests (:data:`conventions.paradigms.JUDGED`): whole-clip renderings and
the paired types' pairs.

- **Whole-clip rendering**: one per item (a clip of the study) and system. For a condition, the
  model-driven shapes follow that condition's track over the whole clip (no switched intervals, no
  crossfades); for ``captured``, the captured motion. Every other shape, the idle layer (blinks)
  and the head motion are the item's own, drawn from the same seed as its detection versions, so
  the renderings of one item differ only in what the systems drive. Same build, rig, framing and
  encoding as the detection clips; rendered and cached like them (:mod:`stimuli.cache`).
- **Pair** (a ``PAIRED`` type's video, :mod:`stimuli.paradigms`): two renderings of one item composed
  into one video (:mod:`stimuli.rendering.pairs`), side by side or one after the other as the type's
  ``layout`` says; both orders of every pair are made, so each participant's orientation
  (``conventions.paradigms._pairs``) has its video. Cached under a digest of the two renderings
  and the layout.

Which systems a test compares: its ``conditions`` where the type has that parameter (A/B; default
every condition), plus captured motion where the type's plugin says so (:mod:`stimuli.paradigms`:
``with_captured``); which videos it needs: the renderings, or for a ``PAIRED`` type the pairs. The bundle names
them by slots ``v1, v2, ...`` assigned in an order drawn from the build's id secret; the key
holds the slots' conditions (:mod:`stimuli.bundle.manifest`).
"""

from __future__ import annotations

import hashlib
import hmac
import itertools
import random
from dataclasses import dataclass
from pathlib import Path

from stimuli.bundle.manifest import CAPTURED

VERSION_OF_PAIRS = 1  # bump when a pair's composition changes


@dataclass(frozen=True, eq=False)
class WholeClip:
    """One whole-clip rendering to build: ``item`` by ``condition`` (``captured`` or a condition's name);
    ``planned``: the item's first detection version (its material and seed)."""

    id: str
    item: str
    condition: str
    planned: object  # stimuli.build_plan.Planned

    @property
    def material(self):
        return self.planned.material


@dataclass(frozen=True, eq=False)
class PairVideo:
    id: str
    item: str
    a: WholeClip  # left / first
    b: WholeClip
    layout: str


@dataclass(frozen=True, eq=False)
class JudgedTest:
    """A judged test of the study as built: its place in ``[[tests]]``, type, parameters and slots."""

    index: int
    type: str
    params: object
    slots: dict[str, str]  # slot -> condition
    videos: tuple  # WholeClip, or PairVideo for a PAIRED type (stimuli.paradigms), in item then slot order


@dataclass(frozen=True, eq=False)
class TestsPlan:
    tests: tuple[JudgedTest, ...]
    renderings: tuple[WholeClip, ...]  # every rendering a test needs (pairs' included), once
    pairs: tuple[PairVideo, ...]

    def bundled(self) -> list:
        """The videos that go into the bundle (renderings a test shows, and pairs), once each."""
        seen, out = set(), []
        for t in self.tests:
            for v in t.videos:
                if v.id not in seen:
                    seen.add(v.id)
                    out.append(v)
        return out


def derived_id(id_secret: str, *parts: str) -> str:
    """An opaque stimulus id of a judged test's video: ``"s"`` + 12 hex digits of
    HMAC-SHA256(secret, parts joined by "|") (like :func:`stimuli.build_plan.stimulus_id`)."""
    msg = "|".join(parts).encode()
    return "s" + hmac.new(bytes.fromhex(id_secret), msg, hashlib.sha256).hexdigest()[:12]


def plan_tests(plan_) -> TestsPlan:
    """The judged tests of a plan (:class:`stimuli.build_plan.Plan`) with their renderings and pairs."""
    st = plan_.study
    names = plan_.condition_names
    first = {}
    for p in plan_.stimuli:
        if not p.practice:
            first.setdefault(p.item, p)
    items = sorted(first)
    renderings: dict[tuple[str, str], WholeClip] = {}

    def rendering(item: str, cond: str) -> WholeClip:
        if (item, cond) not in renderings:
            renderings[(item, cond)] = WholeClip(derived_id(plan_.id_secret, item, "whole", cond), item, cond,
                                                 first[item])
        return renderings[(item, cond)]

    from stimuli.paradigms import PLUGINS, compared

    tests, pairs = [], {}  # pairs by id: two paired tests of one layout share their videos
    for k, (test_type, params) in enumerate(st.tests):
        if test_type not in PLUGINS:  # the detection test
            continue
        plugin = PLUGINS[test_type]
        systems = compared(test_type, params, names)
        order = list(systems)
        random.Random(derived_id(plan_.id_secret, "slots", str(k))).shuffle(order)
        slots = {f"v{j + 1}": cond for j, cond in enumerate(order)}
        by_cond = {c: s for s, c in slots.items()}
        videos = []
        for item in items:
            if plugin.PAIRED:
                layout = plugin.layout(params)
                for x, y in itertools.permutations(sorted(slots), 2):
                    a, b = rendering(item, slots[x]), rendering(item, slots[y])
                    pid = derived_id(plan_.id_secret, item, "pair", layout, a.condition, b.condition)
                    videos.append(pairs.setdefault(pid, PairVideo(pid, item, a, b, layout)))
            else:
                videos += [rendering(item, slots[s]) for s in sorted(by_cond.values())]
        tests.append(JudgedTest(k, test_type, params, slots, tuple(videos)))
    return TestsPlan(tuple(tests), tuple(renderings.values()), tuple(pairs.values()))


def compose_whole(plan_, r: WholeClip, predicted):
    """The :class:`stimuli.composition.compose.Composed` of a whole-clip rendering; ``predicted``: the item's
    track from each condition in the study's order (or the one track)."""
    from model.tracks.track import WeightTrack
    from stimuli.composition.compose import compose, with_idle

    m = r.material
    if r.condition == CAPTURED:
        shown = track = m.captured
    else:
        tracks = [predicted] if isinstance(predicted, WeightTrack) else list(predicted)
        track = tracks[list(plan_.condition_names).index(r.condition)] if len(tracks) > 1 else tracks[0]
        shown = compose(m.captured, track, plan_.driven, [(0.0, m.duration + 1.0)], 0.0)
    return with_idle(plan_, r.planned, shown, track, stimulus=r)


def pair_digest(a_digest: str, b_digest: str, layout: str, encode) -> str:
    from dataclasses import asdict

    from stimuli.cache import digest

    return digest("pair", VERSION_OF_PAIRS, a_digest, b_digest, layout, asdict(encode))


def pair_path(cache: Path, digest_: str) -> Path:
    return cache / "pairs" / f"{digest_}.mp4"


def make_pair(pair: PairVideo, renders: dict[str, Path], path: Path, encode) -> None:
    """Compose ``pair`` from its renderings' files into ``path`` (written under a temporary name)."""
    from conventions.files import atomic_path
    from stimuli.rendering.pairs import compose_pair

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        compose_pair(renders[pair.a.id], renders[pair.b.id], tmp, layout=pair.layout, settings=encode)
