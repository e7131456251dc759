"""stream/crowd.py and stream/views.py: transitions never jump, flows fade in, revisions order writes."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from asymface.core.asymmetry import compose
from asymface.core.flows import Flow, render
from asymface.stream import crowd as crowd_module
from asymface.stream import pose as pose_module
from asymface.stream.crowd import AvatarState, Crowd, TooManyAvatars, check_avatar_id
from asymface.stream.pose import Target, Targets, faces
from asymface.stream.views import View, evaluate

from .helpers import BETA, TTL, crowd, flow, target


def face(c: Crowd, avatar_id: str, t: float) -> np.ndarray:
    fpa: np.ndarray = evaluate([View(c, [avatar_id])], t)[1][0]
    return fpa


def rest(t_: Target) -> np.ndarray:
    fpa: np.ndarray = faces(t_.pose[None], BETA)[1][0]
    return fpa


def test_a_new_avatar_moves_from_the_neutral_face_to_its_target() -> None:
    c, w = crowd()
    happy = target("happy", transition_s=1.0, ease="linear")
    w.set("a", happy, now=10.0)
    np.testing.assert_array_equal(face(c, "a", 10.0), np.zeros((2, 12)))
    np.testing.assert_allclose(face(c, "a", 11.0), rest(happy), atol=1e-12)
    np.testing.assert_allclose(face(c, "a", 99.0), rest(happy), atol=1e-12)
    # Linear in the pose; the face is linear too here since nothing clips between neutral and happy.
    np.testing.assert_allclose(face(c, "a", 10.5), rest(happy) / 2, atol=1e-12)


@pytest.mark.parametrize("ease", ["linear", "smooth", "cubic"])
def test_a_put_mid_transition_starts_from_the_face_shown_then(ease: str) -> None:
    c, w = crowd()
    w.set("a", target("happy", transition_s=1.0, ease=ease), now=0.0)
    before = face(c, "a", 0.4)
    w.set("a", target("sad", "angry", transition_s=2.0, ease=ease, bias=0.5, symmetric_source="mean"), now=0.4)
    np.testing.assert_allclose(face(c, "a", 0.4), before, atol=1e-12)
    # Continuity over the whole new transition: small steps between neighbouring samples.
    times = np.linspace(0.4, 2.4, 2001)
    track = np.array([face(c, "a", t) for t in times])
    assert np.abs(np.diff(track, axis=0)).max() < 0.01
    np.testing.assert_allclose(track[-1], rest(target("sad", "angry", bias=0.5, symmetric_source="mean")), atol=1e-12)


def test_a_step_ease_holds_the_old_face_until_the_end() -> None:
    c, w = crowd()
    w.set("a", target("happy", transition_s=1.0, ease="step"), now=0.0)
    np.testing.assert_array_equal(face(c, "a", 0.999), np.zeros((2, 12)))
    np.testing.assert_allclose(face(c, "a", 1.0), rest(target("happy")), atol=1e-12)


def test_a_symmetric_source_change_cross_fades_over_the_transition() -> None:
    c, w = crowd()
    w.set("a", target("sad", "happy", transition_s=0.0), now=0.0)
    w.set("a", target("sad", "happy", transition_s=1.0, ease="linear", symmetric_source="right"), now=1.0)
    start, middle, end = (face(c, "a", t) for t in (1.0, 1.5, 2.0))
    np.testing.assert_allclose(start, rest(target("sad", "happy")), atol=1e-12)
    np.testing.assert_allclose(end, rest(target("sad", "happy", symmetric_source="right")), atol=1e-12)
    np.testing.assert_allclose(middle, (start + end) / 2, atol=1e-12)


def test_a_flow_fades_in_then_plays_as_core_flows_renders_it() -> None:
    c, w = crowd()
    f = flow({"left": [{"t": 0, "emotion": {"keyword": "happy"}}, {"t": 2, "emotion": {"keyword": "sad"}}]})
    w.set("a", target("angry", transition_s=0.0), now=0.0)
    state = w.play("a", f, now=5.0, transition_s=0.5)
    assert state.settle == 7.0 and state.flow_end == 7.0
    np.testing.assert_allclose(face(c, "a", 5.0), rest(target("angry")), atol=1e-12)
    for t in (5.5, 6.0, 6.75, 7.0):
        want = render(f.sample(np.array([t - 5.0])), BETA)[1][0]
        np.testing.assert_allclose(face(c, "a", t), want, atol=1e-12)
    np.testing.assert_allclose(face(c, "a", 100.0), render(f.sample(np.array([2.0])), BETA)[1][0], atol=1e-12)


def test_a_looping_flow_never_settles_and_repeats() -> None:
    c, w = crowd()
    keys = [{"t": 0, "emotion": {"keyword": "happy"}}, {"t": 1, "emotion": {"keyword": "sad"}}]
    f = flow({"left": keys, "loop": True})
    state = w.play("a", f, now=0.0)
    assert math.isinf(state.settle) and math.isinf(state.flow_end)
    np.testing.assert_allclose(face(c, "a", 0.25), face(c, "a", 10.25), atol=1e-9)
    assert View(c, ["a"]).moving(1e6).all()


def test_older_revisions_never_roll_an_avatar_back() -> None:
    c, w = crowd()
    first = w.set("a", target("happy"), now=0.0)
    second = w.set("a", target("sad"), now=1.0)
    assert c.upsert([first]) == []
    assert c.get("a") is second
    assert not c.remove("a", rev=first.rev)
    assert c.remove("a", rev=second.rev)
    assert "a" not in c


def test_expired_avatars_are_hidden_then_pruned() -> None:
    c, w = crowd()
    w.set("a", target("happy"), now=0.0)
    w.set("b", target("sad"), now=100.0)
    assert c.get("a", now=TTL) is None and c.get("a") is not None
    assert c.prune(TTL) == ["a"]
    assert list(c) == ["b"]


def test_absent_and_removed_ids_show_the_neutral_face_and_views_follow_ids() -> None:
    c, w = crowd()
    for i, word in enumerate(["happy", "sad", "angry", "afraid"]):
        w.set(word, target(word, transition_s=0.0), now=float(i))
    view = View(c, ["afraid", "ghost", "happy", "angry"])
    _, fpa = evaluate([view], 10.0)
    np.testing.assert_array_equal(fpa[1], np.zeros((2, 12)))
    c.remove("happy")  # the last row moves into happy's
    _, after = evaluate([view], 10.0)
    np.testing.assert_array_equal(after[2], np.zeros((2, 12)))
    np.testing.assert_array_equal(after[[0, 3]], fpa[[0, 3]])


def test_a_crowd_grows_and_replaces_its_contents() -> None:
    c, w = crowd()
    states = [w.set(f"a{i}", target("happy", transition_s=0.0), now=0.0) for i in range(300)]
    assert len(c) == 300
    c.replace(states[:10])
    assert sorted(c) == sorted(f"a{i}" for i in range(10))
    _, fpa = evaluate([View(c, ["a0", "a299"])], 1.0)
    np.testing.assert_allclose(fpa[0], rest(target("happy")), atol=1e-12)
    np.testing.assert_array_equal(fpa[1], np.zeros((2, 12)))


def test_max_avatars_refuses_new_ids_only() -> None:
    c = Crowd(BETA, max_avatars=1)
    c.check_room("a")
    c.upsert([dataclasses.replace(c.transition("a", target("happy"), 0.0, TTL), rev=1)])
    c.check_room("a")
    with pytest.raises(TooManyAvatars):
        c.check_room("b")


def test_settled_faces_from_the_cache_equal_computed_ones() -> None:
    c, w = crowd()
    t = target("sad", "happy", bias=0.4, symmetric_source="mean", transition_s=1.0)
    w.set("a", t, now=0.0)
    view = View(c, ["a"])
    cached = evaluate([view], 5.0)[1][0]
    computed = faces(view.poses(5.0), BETA)[1][0]
    np.testing.assert_array_equal(cached, computed)


def test_one_compose_call_per_evaluation_for_every_view(monkeypatch: pytest.MonkeyPatch) -> None:
    c, w = crowd()
    other, w2 = crowd()
    for i in range(50):
        w.set(f"a{i}", target("happy", transition_s=10.0), now=0.0)
        w2.set(f"b{i}", target("sad", transition_s=10.0), now=0.0)
    calls: list[tuple[int, ...]] = []
    real = compose  # what stream/pose.py imports and calls

    def counting(base: np.ndarray, *args: object, **kwargs: object) -> tuple[np.ndarray, np.ndarray]:
        calls.append(base.shape)
        return real(base, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(pose_module, "compose", counting)
    views = [View(c, [f"a{i}" for i in range(50)]), View(other, [f"b{i}" for i in range(50)])]
    vad, fpa = evaluate(views, 1.0)
    assert calls == [(100, 2, 3)]
    assert fpa.shape == (100, 2, 12) and vad.shape == (100, 2, 3)
    calls.clear()
    evaluate(views, 20.0)  # all settled: faces come from the caches
    assert calls == []


def test_a_view_samples_many_flows_with_one_bank() -> None:
    c, w = crowd()
    flows = [
        flow({"left": [{"t": 0, "emotion": {"vad": [x, 0, 0]}}, {"t": 1, "emotion": {"vad": [-x, 0.5, 0]}}]})
        for x in np.linspace(-1, 1, 7)
    ]
    for i, f in enumerate(flows):
        w.play(f"f{i}", f, now=0.0)
    w.set("still", target("happy", transition_s=0.0), now=0.0)
    ids = ["still", *[f"f{i}" for i in range(7)]]
    _, fpa = evaluate([View(c, ids)], 0.3)
    for i, f in enumerate(flows):
        np.testing.assert_allclose(fpa[i + 1], render(f.sample(np.array([0.3])), BETA)[1][0], atol=1e-12)


def test_a_view_after_flow_writes_shows_what_a_new_view_shows() -> None:
    c, w = crowd()

    def wave(x: float, end: float = 1.0, ease: str = "linear") -> Flow:
        return flow(
            {
                "left": [
                    {"t": 0, "emotion": {"vad": [x, 0, 0]}, "ease": ease},
                    {"t": end, "emotion": {"vad": [0, x, 0]}},
                ],
                "bias": [{"t": 0, "value": 0.0}, {"t": 2, "value": x / 2}],
                "loop": True,
            }
        )

    for i in range(6):
        w.play(f"f{i}", wave(i / 6), now=0.0)
    w.set("still", target("happy", transition_s=0.0), now=0.0)
    ids = ["still", *[f"f{i}" for i in range(6)], "later", "f2"]
    view = View(c, ids)
    evaluate([view], 0.4)
    w.play("f1", wave(-0.5, end=3.0, ease="cubic"), now=0.5)  # replaced: more keys' time, a cubic ease
    w.play("later", wave(0.9), now=0.5)  # added where the view had no flow
    w.set("f4", target("sad", transition_s=0.0), now=0.5)  # stopped
    c.remove("f0")  # dropped: the last row moves into its place
    w.set("other", target("sad", transition_s=0.0), now=0.5)  # a new row elsewhere
    for t in (0.7, 1.9, 4.25):
        got, fresh = evaluate([view], t), evaluate([View(c, ids)], t)
        np.testing.assert_array_equal(got[0], fresh[0])
        np.testing.assert_array_equal(got[1], fresh[1])
    f1 = c.get("f1")
    assert f1 is not None and view.bank is not None and f1.flow in view.bank.flows


@pytest.mark.parametrize("bad", ["", "a" * 65, "a/b", "a b", "é", 7, None])
def test_avatar_ids_follow_the_pattern(bad: object) -> None:
    with pytest.raises(Exception, match="must match"):
        check_avatar_id(bad)


def test_good_avatar_ids_pass() -> None:
    assert check_avatar_id("Bob_1.x-2") == "Bob_1.x-2"
    assert check_avatar_id("a" * 64) == "a" * 64


def test_consecutive_and_scattered_rows_give_the_same_faces() -> None:
    c, w = crowd()
    for i in range(20):
        w.set(f"a{i}", target("happy" if i % 2 else "sad", transition_s=5.0, bias=i / 40), now=float(i) / 10)
    ids = [f"a{i}" for i in range(20)]
    for t in (0.5, 3.0, 30.0):  # some moving, all moving, none moving
        forward = evaluate([View(c, ids)], t)[1]
        backward = evaluate([View(c, ids[::-1])], t)[1]
        np.testing.assert_array_equal(forward, backward[::-1])


def test_sorted_ids_follow_every_write_removal_and_replacement() -> None:
    c, w = crowd()
    for avatar_id in ("m", "b", "z"):
        w.set(avatar_id, target(), 0.0)
    assert c.sorted_ids() == ["b", "m", "z"]
    w.set("a", target(), 1.0)
    w.set("b", target("sad"), 1.0)  # a new state, the same ids
    assert c.sorted_ids() == ["a", "b", "m", "z"]
    c.remove("m")
    assert c.sorted_ids() == ["a", "b", "z"]
    c.replace([dataclasses.replace(c.transition("q", target(), 2.0, TTL), rev=99)])
    assert c.sorted_ids() == ["q"]


def test_a_bulk_upsert_stores_what_upserts_one_by_one_store() -> None:
    # More states than Crowd stores row by row, with flows, repeats of one id and a stale revision among them.
    scratch = Crowd(BETA)
    states = []
    for i in range(40):
        if i % 3 == 0:
            doc = {"left": [{"t": 0, "emotion": {"vad": [i / 40, 0, 0]}}, {"t": 1, "emotion": {"keyword": "sad"}}]}
            state = scratch.playback(
                f"a{i % 30}", flow(doc), 1.0, TTL, transition_s=0.5, ease=1, bias_valence_weight=0.5, symmetric_mix=1
            )
        else:
            layered = {"regions": {"mouth": i / 40}} if i % 4 == 1 else {}  # some of them layered, most not
            state = scratch.transition(
                f"a{i % 30}", target("happy", "angry", bias=i / 50, transition_s=i / 10, **layered), 1.0, TTL
            )
        states.append(state.with_rev(i + 1))
    states.append(states[5].with_rev(2))  # older than the state a5 holds by then: not applied
    one, bulk = Crowd(BETA), Crowd(BETA)
    applied = [s for state in states for s in one.upsert([state])]
    assert bulk.upsert(states) == applied and len(applied) == 40
    for name in crowd_module.ROW_ARRAYS:
        assert np.array_equal(getattr(one, name), getattr(bulk, name)), name
    ids = [f"a{i}" for i in range(30)]
    for t in (1.0, 1.3, 2.0, 9.0):
        assert np.array_equal(evaluate([View(one, ids)], t)[1], evaluate([View(bulk, ids)], t)[1])


def test_a_flow_write_goes_into_the_views_bank_in_place_unless_a_job_reads_that_bank() -> None:
    c, w = crowd()
    ids = [f"f{i}" for i in range(300)]  # more than IN_PLACE_FLOWS, so that rewriting all of them makes a job

    def two_keys(x: float) -> Flow:
        return flow({"left": [{"t": 0, "emotion": {"vad": [x, 0, 0]}}, {"t": 1, "emotion": {"vad": [-x, 0.5, 0]}}]})

    for i, avatar_id in enumerate(ids):
        w.play(avatar_id, two_keys(i / 300), now=0.0)
    view = View(c, ids)
    evaluate([view], 0.1)
    bank = view.bank
    w.play(ids[3], two_keys(0.9), now=0.2)
    assert view.bank_job(max_inline=0) is None  # written into the bank's column on the loop: no job
    assert view.bank is bank and bank is not None and bank.flows[3] is c.get(ids[3]).flow  # type: ignore[union-attr]
    fresh = View(c, ids)
    for t in (0.3, 0.9, 1.4):
        assert np.array_equal(evaluate([view], t)[1], evaluate([fresh], t)[1])
    # A bigger change (every flow) is a job for a worker thread; meanwhile the loop must not write into the bank
    # it reads, though a one-flow write in between would fit it.
    for i, avatar_id in enumerate(ids):
        w.play(avatar_id, two_keys(-i / 300), now=1.5)
    job = view.bank_job(max_inline=0)
    assert job is not None and job.bank is bank
    before = bank.flows
    w.play(ids[5], two_keys(0.1), now=1.6)
    assert np.array_equal(evaluate([view], 1.7)[1], evaluate([View(c, ids)], 1.7)[1])  # a new bank, made inline
    assert bank.flows == before  # the job's bank is untouched
    view.install(job, job.run())
    assert np.array_equal(evaluate([view], 1.8)[1], evaluate([View(c, ids)], 1.8)[1])


@pytest.mark.parametrize("ease", ["linear", "smooth", "cubic", "step"])
def test_pose_at_gives_the_views_pose_to_the_bit_settled_or_not(ease: str) -> None:
    """Crowd.pose_at skips the View for a settled avatar: the same bits as View.poses, a zero's sign included,
    at times on both sides of start + span, where t >= settle does not make (t - start) / span >= 1."""
    c, w = crowd()
    rng = np.random.default_rng(7)
    for i in range(300):
        span = float(rng.choice([0.0, 0.3, 1e-3, 7.1]))
        pose = rng.uniform(-1.0, 1.0, 10)
        pose[rng.random(10) < 0.3] = -0.0  # a target's -0.0 and a positive origin: the blend's +0.0
        start = 1.7e9 + float(rng.uniform(0, 100))
        w.set("a", Target(pose, span, pose_module.ease_code(ease), None, None), now=start)
        for t in (start, start + span, np.nextafter(start + span, -np.inf), np.nextafter(start + span, np.inf)):
            t = float(t)
            expected = View(c, ["a"]).poses(t)[0]
            got = c.pose_at("a", t)
            assert got.tobytes() == expected.tobytes(), (i, span, t)
    assert c.pose_at("nobody", 5.0).tobytes() == View(c, ["nobody"]).poses(5.0)[0].tobytes()


def test_a_state_is_stamped_in_place_before_it_is_written_and_copied_after() -> None:
    c, _ = crowd()
    fresh = c.transition("a", target("happy"), 1.0, TTL)
    written = fresh.with_rev(3)
    assert written is fresh and written.rev == 3  # rev 0: nobody but its writer has it
    again = written.with_rev(4)
    assert again is not written and (written.rev, again.rev) == (3, 4)
    assert again.__dict__ == {**written.__dict__, "rev": 4}


def test_prune_drops_exactly_the_expired_whatever_the_order_of_writes_and_drops() -> None:
    """prune skips its scan before the earliest expiry it knows of: against a plain model of who expires when."""
    rng = np.random.default_rng(11)
    c, w = crowd()
    alive: dict[str, float] = {}  # id -> expires
    now = 0.0
    for _ in range(600):
        action = rng.random()
        if action < 0.5:
            avatar_id = f"a{rng.integers(40)}"
            state = dataclasses.replace(
                c.transition(avatar_id, target("happy"), now, TTL), expires=now + rng.uniform(0, 5)
            )
            w.put(state)
            alive[avatar_id] = state.expires
        elif action < 0.6 and alive:
            avatar_id = sorted(alive)[rng.integers(len(alive))]
            assert c.remove(avatar_id)
            del alive[avatar_id]
        else:
            now += float(rng.uniform(0, 1))
            gone = sorted(c.prune(now))
            assert gone == sorted(i for i, e in alive.items() if e <= now)
            alive = {i: e for i, e in alive.items() if e > now}
        assert sorted(c) == sorted(alive)


def test_rest_faces_kept_by_pose_are_the_faces_computed(monkeypatch: pytest.MonkeyPatch) -> None:
    """Crowd._rest_faces keeps few rows' rest faces by pose bits: the same faces as a compose of each, hit or
    miss, and past its bound (made small here) too."""
    monkeypatch.setattr(crowd_module, "REST_FACES_KEPT", 5)
    c, w = crowd()
    rng = np.random.default_rng(5)
    poses = [target(word, bias=float(b)).pose for word in ("happy", "sad", "angry") for b in rng.uniform(-1, 1, 3)]
    for i in range(120):
        pose = poses[i % len(poses)] if i % 5 else np.concatenate((rng.uniform(-1, 1, 8), rng.uniform(0, 1, 2)))
        w.set(f"a{i % 7}", Target(pose, 0.0, 0, None, None), now=float(i))
        row = c.row(f"a{i % 7}")
        vad, fpa = faces(pose[None], BETA)
        assert c.rest_vad[row].tobytes() == vad[0].tobytes() and c.rest_fpa[row].tobytes() == fpa[0].tobytes()
        assert len(c._kept_faces) <= 5


def test_write_targets_makes_the_crowd_that_upserting_transitions_makes() -> None:
    """Crowd.write_targets (a bulk write's columns written at once) against upsert of transitions stamped with the
    same rev, over a crowd with avatars at rest, moving, layered and playing flows, new ids, and one held state
    newer than the write (kept by both)."""
    ids = [f"a{i}" for i in range(40)]
    crowds = []
    for _ in range(2):
        c, w = crowd()
        for i in range(30):
            if i % 5 == 0:
                w.play(
                    ids[i],
                    flow(
                        {"left": [{"t": 0, "emotion": {"keyword": "sad"}}, {"t": 2, "emotion": {"vad": [0.1, 0, 0]}}]}
                    ),
                    now=1.0,
                )
            else:
                layered = {"regions": {"mouth": i / 40}, "speaking": True} if i % 4 == 1 else {}
                w.set(ids[i], target("happy", "angry", bias=i / 40, transition_s=i / 10, **layered), now=1.0)
        w.rev = 49
        w.set("a22", target("calm"), now=1.5)  # rev 50: newer than the bulk write's 40
        crowds.append(c)
    written, upserted = crowds
    chosen = ids[15:40]  # held (some with flows, one newer) and new

    def layering(i: int) -> dict[str, Any]:
        return {**({"regions": {"eyes": 0.5}} if i % 6 == 0 else {}), **({"speaking": False} if i % 7 == 0 else {})}

    kinds = [
        target("sad", bias=i / 30, transition_s=[0.0, 0.7, 3.0][i % 3], ease=["linear", "step"][i % 2], **layering(i))
        for i in range(len(chosen))
    ]
    targets = Targets.of(chosen, kinds)
    before, generation = written.version, written.generation
    assert upserted.generation == generation
    written.write_targets(targets, 2.0, TTL, 40, 0, 10)
    written.write_targets(targets, 2.0, TTL, 40, 10)
    states = [state.with_rev(40) for state in upserted.transitions(targets, 2.0, TTL)]
    upserted.upsert(states[:10])  # in the same slices, as the hub applies them
    upserted.upsert(states[10:])
    assert written.version == upserted.version == before + 2 and sorted(written) == sorted(upserted)
    n = len(written._states)
    for name in crowd_module.ROW_ARRAYS:
        assert getattr(written, name)[:n].tobytes() == getattr(upserted, name)[:n].tobytes(), name
    assert (written.flow_count, written.flows_generation) == (upserted.flow_count, upserted.flows_generation)
    # New ids change the generation (views re-resolve their rows): once for a slice of them, once each for upsert.
    assert written.generation == generation + 1 and upserted.generation == generation + 10
    assert written._expiry_floor == upserted._expiry_floor
    for avatar_id in chosen:  # (the others hold each crowd's own Flow objects)
        mine, theirs = written.get(avatar_id), upserted.get(avatar_id)
        assert mine is not None and theirs is not None and mine.flow is None
        assert {k: v.tobytes() if isinstance(v, np.ndarray) else v for k, v in mine.__dict__.items()} == {
            k: v.tobytes() if isinstance(v, np.ndarray) else v for k, v in theirs.__dict__.items()
        }, avatar_id
    assert written.get("a22").rev == 50  # type: ignore[union-attr]
    for t in (2.0, 2.3, 5.0):
        assert evaluate([View(written, ids)], t)[1].tobytes() == evaluate([View(upserted, ids)], t)[1].tobytes()


def _fields(state: AvatarState | None) -> dict[str, Any]:
    assert state is not None
    return {k: v.tobytes() if isinstance(v, np.ndarray) else v for k, v in state.__dict__.items()}


def test_rows_filed_by_columns_read_as_the_states_written_through_drops_rewrites_and_expiry() -> None:
    """file_moves keeps no state object: each is built from its row when read (and kept), and every other reader
    (upsert's rev check, remove, drops that move rows, prune, flows) goes by the columns it wrote."""
    c, w = crowd()
    w.play("p", flow({"left": [{"t": 0, "emotion": {"keyword": "sad"}}]}), now=0.5)  # rev 1, a flow
    ids = [f"m{i}" for i in range(6)] + ["p"]
    kinds = [target("happy", bias=i / 10, transition_s=0.5 * (i % 2)) for i in range(len(ids))]
    moves = c.moves(Targets.of(ids, kinds), 1.0, TTL)
    c.file_moves(moves, 3)
    assert c.flow_count == 0 and len(c) == 7 and c._states[1:] == [None] * 7
    expected = {s.id: dataclasses.replace(s, rev=3) for s in moves.states()}
    for avatar_id in ids:
        assert _fields(c.get(avatar_id)) == _fields(expected[avatar_id])
        assert c.get(avatar_id) is c.get(avatar_id)  # built once, then kept
    assert c.get("m5", now=1.0 + TTL) is None
    c2, _ = crowd()
    c2.file_moves(c2.moves(Targets.of(ids, kinds), 1.0, TTL), 3)
    assert c.remove("m1") and not c.remove("m2", rev=2) and c.row("m5") == 3  # the last row moved into m1's
    assert _fields(c.get("m5")) == _fields(expected["m5"]) and _fields(c2.get("m4")) == _fields(expected["m4"])
    assert c2.remove("m0") and c2._states[2] is None and _fields(c2.get("m5")) == _fields(expected["m5"])  # unbuilt
    older = dataclasses.replace(c.transition("m3", target("sad"), 2.0, TTL), rev=2)
    newer = dataclasses.replace(older, rev=4)
    assert c.upsert([older]) == [] and c.upsert([newer]) == [newer] and c.get("m3") is newer
    assert c.rev[c.row("m3")] == 4 and c.remove("m2", rev=3)
    assert sorted(c.prune(1.0 + TTL)) == ["m0", "m4", "m5", "p"] and sorted(c) == ["m3"]
