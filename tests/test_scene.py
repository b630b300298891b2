"""Scene: validation, JSON round trip, sampling."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from dual_retrieval_env import tgraph
from dual_retrieval_env.sampling import sample_scene_with_attempts
from dual_retrieval_env.world.scene import DEFAULT_ROBOTS, Scene, SceneObject, Shelf, check_scene, valid_scenes

GOOD = {
    "shelf": {"width": 1.1, "depth": 0.5, "height": 0.85},
    "robots": [{"x": -0.3, "y": -0.3}, {"x": 0.3, "y": -0.3}],
    "objects": [
        {"x": 0.0, "y": 0.1, "radius": 0.03, "height": 0.15},
        {"x": 0.0, "y": 0.3, "radius": 0.03, "height": 0.15},
    ],
    "target": 1,
}


def test_round_trip(tmp_path):
    s = Scene.sample(12, np.random.default_rng(3)).without(0).with_failed(1, 2)
    path = tmp_path / "s.json"
    s.save(path)
    assert Scene.load(path) == s
    assert Scene.from_dict(json.loads(json.dumps(s.to_dict()))) == s


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda d: d["objects"][0].update(radius=-0.01), "objects[0].radius"),
        (lambda d: d["objects"][0].update(radius=0.0), "objects[0].radius"),
        (lambda d: d["objects"][1].update(height=0), "objects[1].height"),
        (lambda d: d["objects"][0].update(x=float("nan")), "objects[0].x"),
        (lambda d: d["objects"][0].update(y="a"), "objects[0].y"),
        (lambda d: d["objects"][0].update(x=0.6), "objects[0]"),
        (lambda d: d["objects"][1].update(y=0.12), "overlap"),
        (lambda d: d.update(target=5), "target"),
        (lambda d: d.update(target=1.5), "target"),
        (lambda d: d.pop("robots"), "robots"),
        (lambda d: d["objects"][0].pop("height"), "height"),
        (lambda d: d.update(objects=[]), "objects"),
        (lambda d: d["shelf"].update(depth=-1), "shelf.depth"),
        (lambda d: d.update(robots=[{"x": 0.0, "y": 0.2}]), "robots[0]"),
        (lambda d: d.update(robots=[{"x": 0.1, "y": -0.3}, {"x": 0.1, "y": -0.3}]), "robots[1]"),
        (lambda d: d.update(robots=[{"x": -0.1, "y": -0.3}, {"x": 0.1, "y": -0.3}]), "robots[1]"),
    ],
)
def test_validation_names_the_field(mutate, field):
    d = copy.deepcopy(GOOD)
    mutate(d)
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        Scene.from_dict(d)


def test_load_corrupt_file(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        Scene.load(p)


def test_without_and_failed():
    s = Scene.from_dict(GOOD)
    s1 = s.without(0)
    assert s1.present == {1} and s.present == {0, 1}
    with pytest.raises(ValueError, match="already"):
        s1.without(0)
    assert s.with_failed(1, 0).failed == {(1, 0)}


def test_sample_is_seeded_and_valid():
    a = Scene.sample(16, np.random.default_rng(7))
    b = Scene.sample(16, np.random.default_rng(7))
    assert a == b and a.n_objects == 16
    access = [tgraph.accessible(a, r) for r in range(2)]
    assert all(a.target not in acc for acc in access), "trivial instances are rejected"
    assert any(access), "infeasible instances are rejected"
    d = np.linalg.norm(a.positions[:, None] - a.positions[None], axis=-1) + np.eye(16)
    assert (d >= a.radii[:, None] + a.radii[None] + 0.03 - 1e-9).all(), "minimum gap"


def test_sample_rejects_impossible_configuration():
    with pytest.raises(ValueError, match="cannot place 200 objects"):
        Scene.sample(200, np.random.default_rng(0))
    with pytest.raises(ValueError, match="n_objects"):
        Scene.sample(1, np.random.default_rng(0))


def test_sample_reports_attempts():
    """The count is exactly the draws needed: one fewer allowed and the same seed fails."""

    def sample(seed: int, max_attempts: int):
        return sample_scene_with_attempts(
            12,
            np.random.default_rng(seed),
            shelf=Shelf(),
            robots=DEFAULT_ROBOTS,
            radius_range=(0.025, 0.04),
            height_range=(0.18, 0.25),
            min_gap=0.02,
            max_attempts=max_attempts,
        )

    scene, attempts = sample(8, 200)
    assert attempts == 5  # seed 8 rejects its first four draws
    assert sample(8, 200) == (scene, attempts)  # reproducible for the seed
    assert sample(8, attempts) == (scene, attempts)
    with pytest.raises(ValueError, match="in 4 attempts"):
        sample(8, attempts - 1)
    assert sample(0, 200)[1] == 2 and sample(1, 200)[1] == 1


@pytest.mark.parametrize(
    "path, key",
    [((), "objets"), (("shelf",), "widht"), (("robots", 0), "z"), (("objects", 1), "mas")],
)
def test_from_dict_rejects_unknown_keys(path, key):
    d = Scene.sample(6, np.random.default_rng(0)).to_dict()
    where = d
    for p in path:
        where = where[p]
    where[key] = 1.0
    with pytest.raises(ValueError, match=rf"unknown key '{key}'; known keys: ") as e:
        Scene.from_dict(d)
    assert ("scene" if not path else str(path[0])) in str(e.value)


@pytest.mark.parametrize("n", [2, 5, 12, 30])
def test_sampled_scenes_pass_every_check(n):
    """The sampler builds its draws unchecked (``Scene.drawn``): they must be valid by construction."""
    for seed in range(40):
        scene = Scene.sample(n, np.random.default_rng(seed))
        check_scene(scene)
        assert Scene.from_dict(scene.to_dict()) == scene


def test_sampling_checks_the_robot_layout():
    with pytest.raises(ValueError, match=r"robots\[1\] stands 0.100 m from robots\[0\]"):
        Scene.sample(8, np.random.default_rng(0), robots=((-0.35, -0.2), (-0.25, -0.2)))
    with pytest.raises(ValueError, match="shelf must be a Shelf"):
        Scene.sample(8, np.random.default_rng(0), shelf={"width": 1.0})


def test_pickle_keeps_the_fields_and_drops_the_caches():
    """A scene pickles as its fields (it crosses a pipe with every vector step's info)."""
    import pickle

    scene = Scene.sample(12, np.random.default_rng(3)).without(2).with_failed(1, 4)
    scene.positions, scene.base  # noqa: B018 - fill the caches
    back = pickle.loads(pickle.dumps(scene))
    assert back == scene and hash(back) == hash(scene) and type(back) is Scene
    assert (back.removed, back.failed, back.objects) == (scene.removed, scene.failed, scene.objects)
    assert "base" not in back.__dict__ and (back.positions == scene.positions).all()
    assert len(pickle.dumps(scene)) < 1200


def test_scenes_checked_at_once_are_those_scene_accepts():
    rng = np.random.default_rng(0)
    shelf = Shelf()
    rows, targets = [], []
    for k in range(60):
        scene = Scene.sample(8, rng)
        a = np.array([(o.x, o.y, o.radius, o.height) for o in scene.objects])
        t = scene.target
        # One fault a row at most (every fifth row stays valid), each a rule of check_scene.
        fault = k % 10
        if fault == 1:
            a[1, :2] = a[0, :2] + [a[0, 2], 0.0]  # overlaps object 0
        elif fault == 2:
            a[2, 0] = shelf.width / 2  # sticks out of the side
        elif fault == 3:
            a[3, 1] = -0.001 + a[3, 2]  # out of the front
        elif fault == 4:
            a[0, 2] = -a[0, 2]
        elif fault == 5:
            a[4, 3] = shelf.height + 0.01
        elif fault == 6:
            a[5, 0] = np.nan
        elif fault == 7:
            t = 8
        elif fault == 8:
            a[6, 3] = 0.0
        rows.append(a)
        targets.append(t)
    objects, target = np.array(rows), np.array(targets)
    expected = []
    for a, t in zip(objects, target):
        try:
            Scene(shelf, DEFAULT_ROBOTS, tuple(SceneObject(*row) for row in a.tolist()), int(t))
            expected.append(True)
        except ValueError:
            expected.append(False)
    assert expected.count(True) >= 12 and expected.count(False) >= 40  # both kinds are exercised
    assert valid_scenes(shelf, DEFAULT_ROBOTS, objects, target).tolist() == expected
    assert not valid_scenes(shelf, ((0.0, 0.1),), objects, target).any()  # a base inside the shelf


def test_a_states_hash_is_the_hash_of_its_fields():
    """States share their objects' hash (computed once per geometry); the hash is still the
    dataclass's: that of the field tuple."""
    rng = np.random.default_rng(4)
    for k in range(40):
        scene = Scene.sample(12, np.random.default_rng(k))
        states = [scene]
        for _ in range(4):
            s = states[-1]
            states.append(s.after_relocation(int(rng.choice(sorted(set(range(12)) - s.removed)))))
        states += [states[2].with_failed(1, min(set(range(12)) - states[2].removed)), states[3].base]
        for s in states:
            assert hash(s) == hash((s.shelf, s.robots, s.objects, s.target, s.removed, s.failed))


def test_a_drawn_scene_object_is_the_constructed_one():
    for values in ((0.1, 0.2, 0.03, 0.1), (0.0, 0.5, 0.04, 0.2, 0.3, 0.6)):
        made, drawn = SceneObject(*values), SceneObject.drawn(*values)
        assert made == drawn and hash(made) == hash(drawn) and vars(made) == vars(drawn)
