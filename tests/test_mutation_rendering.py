"""The offscreen frame, read back from MuJoCo's own scene (written against the mutants
mutation testing left alive in ``rehab_gym/envs/rendering.py``, see docs/mutation.md).

The markers a frame adds are checked as geoms of the scene MuJoCo renders: where they
are (on the commanded circle, evenly spaced), how many, their size and colour, and that
the scene is the named camera's view, compared with a second renderer MuJoCo builds
itself."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from rehab_gym.envs import rendering
from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env
from rehab_gym.envs.rendering import CIRCLE_MARKERS, SceneRenderer, render_frame


@pytest.fixture(scope="module")
def env():  # type: ignore[no-untyped-def]
    env = RehabCircleV1Env(patients="default", session_s=1.0, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(3, np.float32))
    yield env
    env.close()


def _added(renderer: SceneRenderer, before: int) -> list:  # type: ignore[type-arg]
    scene = renderer._renderer.scene
    return [scene.geoms[i] for i in range(before, scene.ngeom)]


def _scene_geoms_without_markers(env) -> int:  # type: ignore[no-untyped-def]
    renderer = SceneRenderer(env.session.model)
    try:
        render_frame(renderer, env.session, None, 0.0)
        return int(renderer._renderer.scene.ngeom)
    finally:
        renderer.close()


def test_the_ring_is_the_commanded_circle_evenly_spaced_with_its_centre_marked(env) -> None:  # type: ignore[no-untyped-def]
    base = _scene_geoms_without_markers(env)
    renderer = SceneRenderer(env.session.model)
    try:
        frame = render_frame(renderer, env.session, env.command, 0.0)
        geoms = _added(renderer, base)
    finally:
        renderer.close()
    assert frame.shape == (480, 640, 3)
    assert len(geoms) == CIRCLE_MARKERS + 1 == 49
    center, radius = np.asarray(env.command.center), float(env.command.radius)
    ring = np.array([g.pos for g in geoms[:-1]])
    offsets = ring - center
    np.testing.assert_allclose(offsets[:, 1], 0.0, atol=1e-6)  # x-z plane (geoms are float32)
    np.testing.assert_allclose(np.hypot(offsets[:, 0], offsets[:, 2]), radius, atol=1e-6)
    # angles from +z toward +x: 0, 7.5, 15, ... degrees, the first at the top, none twice
    angles = np.degrees(np.arctan2(offsets[:, 0], offsets[:, 2]))
    wrapped = (angles - 7.5 * np.arange(48) + 180.0) % 360.0 - 180.0
    np.testing.assert_allclose(wrapped, 0.0, atol=1e-3)
    for g in geoms[:-1]:
        assert g.type == mujoco.mjtGeom.mjGEOM_SPHERE
        assert g.size[0] == pytest.approx(0.003)
    centre = geoms[-1]
    np.testing.assert_allclose(centre.pos, center, atol=1e-6)
    assert centre.size[0] == pytest.approx(0.005)
    np.testing.assert_allclose(centre.rgba, (0.2, 0.4, 1.0, 0.9), atol=1e-6)


@pytest.mark.parametrize(
    ("n_emg_mvc", "rgba"),
    [
        (0.0, (0.0, 1.0, 0.1, 0.9)),  # no effort: green
        (0.25, (0.5, 0.5, 0.1, 0.9)),  # half of the scale's 0.5 MVC
        (0.5, (1.0, 0.0, 0.1, 0.9)),  # the scale's top: red
        (2.0, (1.0, 0.0, 0.1, 0.9)),  # beyond it: still red
        (-1.0, (0.0, 1.0, 0.1, 0.9)),  # below zero: still green
    ],
)
def test_the_ring_is_coloured_by_the_effort(env, n_emg_mvc: float, rgba) -> None:  # type: ignore[no-untyped-def]
    base = _scene_geoms_without_markers(env)
    renderer = SceneRenderer(env.session.model)
    try:
        render_frame(renderer, env.session, env.command, n_emg_mvc)
        geoms = _added(renderer, base)
    finally:
        renderer.close()
    for g in geoms[:-1]:
        np.testing.assert_allclose(g.rgba, rgba, atol=1e-6)


def test_the_frame_is_the_named_cameras_view(env) -> None:  # type: ignore[no-untyped-def]
    reference = mujoco.Renderer(env.session.model, 48, 64)
    try:
        reference.update_scene(env.session.data, camera="oblique")
        expected = [np.array(c.pos) for c in reference.scene.camera]
    finally:
        reference.close()
    renderer = SceneRenderer(env.session.model)
    try:
        render_frame(renderer, env.session, env.command, 0.0)
        got = [np.array(c.pos) for c in renderer._renderer.scene.camera]
    finally:
        renderer.close()
    for e, g in zip(expected, got, strict=True):
        np.testing.assert_allclose(g, e, atol=1e-6)


def test_a_full_scene_takes_no_more_markers() -> None:
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    scene = mujoco.MjvScene(model, maxgeom=2)
    rendering._add_sphere(scene, np.zeros(3), 0.01, (1, 0, 0, 1))
    assert scene.ngeom == 1
    rendering._add_sphere(scene, np.ones(3), 0.01, (0, 1, 0, 1))
    assert scene.ngeom == 2
    rendering._add_sphere(scene, np.full(3, 2.0), 0.01, (0, 0, 1, 1))  # full: ignored
    assert scene.ngeom == 2
    np.testing.assert_allclose(scene.geoms[1].pos, 1.0)
    np.testing.assert_allclose(scene.geoms[1].rgba, (0, 1, 0, 1))


def test_the_env_keeps_one_renderer_for_its_scene(env) -> None:  # type: ignore[no-untyped-def]
    env.render()
    first = env._renderer
    assert first.model is env.session.model and first.camera == "oblique"
    env.render()
    assert env._renderer is first
    # the env's frame carries the commanded circle: the ring and its centre
    assert first._renderer.scene.ngeom == _scene_geoms_without_markers(env) + CIRCLE_MARKERS + 1


@pytest.mark.parametrize(
    ("backend", "hint"),
    [
        (None, "set MUJOCO_GL=egl (offscreen) before Python starts"),
        ("glfw", "set MUJOCO_GL=egl (offscreen) before Python starts"),
        ("egl", "install the EGL and OpenGL libraries (Debian: libegl1 libopengl0)"),
    ],
)
def test_a_context_that_cannot_be_made_names_what_to_do(monkeypatch, backend, hint) -> None:  # type: ignore[no-untyped-def]
    def refuse(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise mujoco.FatalError("gladLoadGL error")

    monkeypatch.setattr(rendering.mujoco, "Renderer", refuse)
    if backend is None:
        monkeypatch.delenv("MUJOCO_GL", raising=False)
    else:
        monkeypatch.setenv("MUJOCO_GL", backend)
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    with pytest.raises(RuntimeError) as info:
        SceneRenderer(model)
    assert str(info.value) == (
        f"cannot create an OpenGL context for rendering (MUJOCO_GL={backend or 'unset'}): "
        f"{hint}; MuJoCo said: gladLoadGL error"
    )
    assert isinstance(info.value.__cause__, mujoco.FatalError)


def test_close_may_be_called_twice_and_a_closed_env_renders_again() -> None:
    env = RehabCircleV1Env(patients="default", session_s=1.0, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    env.close()
    env.close()  # Gymnasium allows it
    np.testing.assert_array_equal(env.render(), first)  # a new context, the same frame
    env.close()
