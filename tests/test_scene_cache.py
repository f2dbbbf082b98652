"""The on-disk cache of the compiled scene (handprior.sim.scene_cache): what its key covers, and that a hit is the
same scene as a compile — the same physics step for step and the same pixels."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from handprior.sim import scene_cache
from handprior.sim.scene import SceneConfig, build_spec


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty scene cache in ``tmp_path`` that shares the real decimated meshes (they take seconds to make)."""
    from handprior.sim.meshes import cache_dir

    meshes = cache_dir() / "meshes"
    monkeypatch.setenv("HANDPRIOR_CACHE", str(tmp_path))
    monkeypatch.delenv(scene_cache.SCENE_CACHE_ENV, raising=False)
    if meshes.is_dir():
        (tmp_path / "meshes").symlink_to(meshes)
    return tmp_path


def _compile(config):
    calls = []

    def compile_scene():
        calls.append(1)
        return build_spec(config).compile()

    return compile_scene, calls


def _never():
    raise AssertionError("a cache hit must not compile")


def test_key_changes_with_every_option():
    base = SceneConfig()
    keys = {scene_cache.scene_key(c) for c in (
        base, SceneConfig(image_size=(64, 64)), SceneConfig(visual_mesh_ratio=0.1), SceneConfig(timestep=0.001),
        SceneConfig(task="PickOrangeBowl"),
    )}
    assert len(keys) == 5
    assert scene_cache.scene_key(SceneConfig()) == scene_cache.scene_key(base)
    assert scene_cache.scene_key(base, ("sim/expert.py",)) not in keys  # a variant has its own entry


def test_a_changed_asset_file_misses(tmp_path, monkeypatch):
    """A copy of Menagerie's G1 with one mesh file's bytes changed has another key; the unchanged copy the same."""
    from handprior.menagerie import robot_xml

    source = robot_xml().parent.resolve()  # the README's MENAGERIE_ROOT is relative: the links need absolute targets
    copy = tmp_path / "menagerie" / source.name
    for path in source.rglob("*"):
        if path.is_file():
            target = copy / path.relative_to(source)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.symlink_to(path)
    before = scene_cache.scene_key(SceneConfig())
    monkeypatch.setenv("MENAGERIE_ROOT", str(tmp_path / "menagerie"))
    assert robot_xml().parent == copy
    assert scene_cache.scene_key(SceneConfig()) == before
    mesh = copy / "assets" / "left_wrist_yaw_link.STL"
    data = mesh.read_bytes()
    mesh.unlink()
    mesh.write_bytes(data[:-1] + bytes([data[-1] ^ 1]))
    assert scene_cache.scene_key(SceneConfig()) != before


def _physics_and_pixels(model):
    """qpos after each of 60 control steps of a fixed control sequence from the default pose, and every camera's
    image at the end."""
    import mujoco

    from handprior.embodiment import DEFAULT_POSE
    from handprior.sim.camera_render import CameraRenderer
    from handprior.sim.scene import scene_index
    from handprior.vocabulary import CAMERAS

    rng = np.random.default_rng(3)
    controls = DEFAULT_POSE + rng.normal(0.0, 0.3, size=(60, len(DEFAULT_POSE)))
    index = scene_index(model)
    data = mujoco.MjData(model)
    data.qpos[index.qpos] = DEFAULT_POSE
    mujoco.mj_forward(model, data)
    qpos = []
    for ctrl in controls:
        data.ctrl[:] = ctrl
        mujoco.mj_step(model, data, nstep=25)
        qpos.append(data.qpos.copy())
    renderer = CameraRenderer(model, 64, 64)
    images = renderer.render(data, CAMERAS)
    renderer.close()
    return np.array(qpos), images


def _assert_same(a, b):
    (qpos_a, images_a), (qpos_b, images_b) = a, b
    assert np.array_equal(qpos_a, qpos_b)
    assert np.abs(qpos_a[-1] - qpos_a[0]).max() > 0.1  # the arms moved
    assert images_a.keys() == images_b.keys()
    for camera in images_a:
        assert np.array_equal(images_a[camera], images_b[camera]), camera
        assert images_a[camera].std() > 0


def test_a_hit_is_the_same_scene(cache):
    """Physics (qpos after a fixed control sequence, exactly: one binary, one process) and pixels of a loaded
    entry equal those of the compiled model."""
    config = SceneConfig(image_size=(64, 64))
    compile_scene, calls = _compile(config)
    compiled = scene_cache.load_or_compile(config, compile_scene)
    assert calls == [1]
    assert scene_cache.entry_path(scene_cache.scene_key(config)).is_file()
    loaded = scene_cache.load_or_compile(config, _never)
    _assert_same(_physics_and_pixels(compiled), _physics_and_pixels(loaded))


def test_leaving_out_unused_meshes_changes_neither_physics_nor_pixels(monkeypatch):
    from handprior.sim import scene

    config = SceneConfig(image_size=(64, 64))
    pruned = build_spec(config).compile()
    monkeypatch.setattr(scene, "_drop_unused_meshes", lambda spec: None)
    full = build_spec(config).compile()
    assert full.nmesh > pruned.nmesh
    _assert_same(_physics_and_pixels(full), _physics_and_pixels(pruned))


def test_the_expert_plans_the_same_with_its_planner_model_from_the_cache(cache):
    """The scripted expert's planner model (a variant of the scene) compiled, then loaded from its entry: the
    same action chunks, exactly, over the first queries of an episode."""
    from handprior.sim import expert
    from handprior.sim.env import PickAppleEnv

    experts = []
    for _ in range(2):  # the first compiles and stores the entry, the second loads it
        expert._planner_model.cache_clear()
        experts.append(expert.ScriptedExpert(chunk=8))
    expert._planner_model.cache_clear()
    assert len(list((cache / "scenes").iterdir())) == 1
    env = PickAppleEnv(render_every=0)
    observation, _ = env.reset(seed=0, options={"apple_location": "left"})
    for e in experts:
        e.reset(seed=0)
    for _ in range(6):
        compiled, loaded = (e.act(observation) for e in experts)
        assert np.array_equal(compiled, loaded)
        for action in compiled:
            observation, *_ = env.step(action)
    assert np.abs(env.joint_positions - env.pose).max() > 0.05  # the arm set off
    env.close()


def test_off_compiles_and_writes_nothing(cache, monkeypatch):
    monkeypatch.setenv(scene_cache.SCENE_CACHE_ENV, "off")
    config = SceneConfig(image_size=(32, 32))
    compile_scene, calls = _compile(config)
    scene_cache.load_or_compile(config, compile_scene)
    assert calls == [1]
    assert not (cache / "scenes").exists()


def test_a_damaged_entry_is_compiled_again(cache, monkeypatch):
    if os.environ.get("MENAGERIE_ROOT"):  # the README's is relative to the checkout: keep it valid after the chdir
        monkeypatch.setenv("MENAGERIE_ROOT", str(Path(os.environ["MENAGERIE_ROOT"]).resolve()))
    monkeypatch.chdir(cache)  # MuJoCo's warning about the bad file goes to ./MUJOCO_LOG.TXT
    config = SceneConfig(image_size=(32, 32))
    path = scene_cache.entry_path(scene_cache.scene_key(config))
    path.parent.mkdir(parents=True)
    path.write_bytes(b"not an MJB file")
    compile_scene, calls = _compile(config)
    model = scene_cache.load_or_compile(config, compile_scene)
    assert calls == [1] and model.nu == 28
    assert scene_cache.load_or_compile(config, _never).nq == model.nq


def test_workers_that_miss_together_leave_one_good_entry(cache):
    """Two processes that start with an empty cache both compile and write the same entry: both get the scene, the
    entry is complete, and no temporary file is left."""
    script = (
        "from handprior.sim.scene import SceneConfig, build_model\n"
        "print(build_model(SceneConfig(image_size=(24, 24))).nu)\n"
    )
    workers = [subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, env=os.environ)
               for _ in range(2)]
    assert [w.communicate(timeout=300)[0].strip() for w in workers] == ["28", "28"]
    config = SceneConfig(image_size=(24, 24))
    assert [p.name for p in (cache / "scenes").iterdir()] == [f"{scene_cache.scene_key(config)}.mjb"]
    assert scene_cache.load_or_compile(config, _never).nu == 28


def test_least_recently_used_entries_are_pruned(cache, monkeypatch):
    monkeypatch.setattr(scene_cache, "MAX_ENTRIES", 2)
    directory = cache / "scenes"
    directory.mkdir()
    for age, name in enumerate(("newest", "older", "oldest")):
        path = directory / f"{name}.mjb"
        path.write_bytes(b"")
        os.utime(path, (1e9 - age * 100, 1e9 - age * 100))
    scene_cache._prune(directory)
    assert sorted(p.stem for p in directory.iterdir()) == ["newest", "older"]


def test_the_key_covers_every_module_the_scene_build_loads():
    """A module the construction runs but the key does not hash would let a code change hit a stale entry."""
    script = (
        "import json, sys\n"
        "from handprior.sim.scene import SceneConfig, build_spec\n"
        "from handprior.sim.tasks import TASKS, TARGET_TASK\n"
        "for name in TASKS:\n"
        "    build_spec(SceneConfig(task=None if name == TARGET_TASK else name))\n"
        "print(json.dumps(sorted(m.__file__ for n, m in sys.modules.items() if n.startswith('handprior'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True, env=os.environ)
    package = Path(scene_cache.__file__).resolve().parents[1]
    loaded = {str(Path(f).resolve().relative_to(package)) for f in json.loads(out.stdout)}
    assert loaded <= set(scene_cache.SCENE_SOURCES), sorted(loaded - set(scene_cache.SCENE_SOURCES))
