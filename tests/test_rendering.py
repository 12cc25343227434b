import sys

import numpy as np
import pytest
from gymnasium.error import DependencyNotInstalled

pygame = pytest.importorskip("pygame")

from astsmc_gym.rendering import ArmRenderer  # noqa: E402

THETA = np.array([30.0, 45.0, -60.0])
THETA_OTHER = np.array([-20.0, 80.0, 10.0])


@pytest.fixture
def renderer():
    r = ArmRenderer("rgb_array")
    yield r
    r.close()


def test_rgb_array_shape_and_dtype(renderer):
    img = renderer.render(THETA, THETA, 0.0)
    assert isinstance(img, np.ndarray)
    assert img.dtype == np.uint8
    assert img.shape == (500, 500, 3)
    # something besides the background was drawn
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 2


def test_rgb_array_returns_fresh_arrays(renderer):
    a = renderer.render(THETA, THETA, 0.0)
    a_copy = a.copy()
    b = renderer.render(THETA_OTHER, THETA_OTHER, 0.0)
    assert not np.shares_memory(a, b)
    np.testing.assert_array_equal(a, a_copy)


def test_different_configurations_differ(renderer):
    a = renderer.render(THETA, THETA, 0.5)
    b = renderer.render(THETA_OTHER, THETA_OTHER, 0.5)
    assert not np.array_equal(a, b)


def test_same_configuration_is_deterministic(renderer):
    a = renderer.render(THETA, THETA_OTHER, 1.234)
    b = renderer.render(THETA, THETA_OTHER, 1.234)
    np.testing.assert_array_equal(a, b)
    c = ArmRenderer("rgb_array").render(THETA, THETA_OTHER, 1.234)
    np.testing.assert_array_equal(a, c)


def test_ghost_is_visible(renderer):
    without_ghost = renderer.render(THETA, THETA, 0.0)
    with_ghost = renderer.render(THETA, THETA_OTHER, 0.0)
    assert not np.array_equal(without_ghost, with_ghost)
    # the ghost is light: the pixels it adds are brighter than the dark links
    changed = np.any(without_ghost != with_ghost, axis=-1)
    assert with_ghost[changed].mean() > 100


def test_accepts_float32_and_lists(renderer):
    a = renderer.render(THETA.astype(np.float32), list(THETA_OTHER), np.float64(0.1))
    b = renderer.render(THETA, THETA_OTHER, 0.1)
    np.testing.assert_array_equal(a, b)


def test_time_label_when_font_available(renderer):
    try:
        pygame.font.init()
    except Exception:
        pytest.skip("pygame.font unavailable")
    a = renderer.render(THETA, THETA, 1.0)
    b = renderer.render(THETA, THETA, 2.0)
    assert not np.array_equal(a, b)


@pytest.mark.parametrize(("width", "height"), [(320, 240), (200, 400), (64, 64)])
def test_custom_size(width, height):
    r = ArmRenderer("rgb_array", width=width, height=height)
    img = r.render(THETA, THETA_OTHER, 0.0)
    assert img.shape == (height, width, 3)
    assert img.dtype == np.uint8
    r.close()


@pytest.mark.parametrize(
    ("theta", "theta_ref", "time"),
    [
        ([np.nan, 10.0, 20.0], [0.0, 0.0, 0.0], 0.0),
        ([np.inf, -np.inf, np.nan], [np.nan, np.nan, np.nan], float("nan")),
        ([1e300, -1e300, 0.0], [np.inf, 0.0, 0.0], float("inf")),
    ],
)
def test_non_finite_angles_do_not_raise(renderer, theta, theta_ref, time):
    img = renderer.render(np.array(theta), np.array(theta_ref), time)
    assert img.shape == (500, 500, 3)


def test_non_finite_angles_drawn_as_zero(renderer):
    a = renderer.render(np.array([np.nan, 10.0, np.inf]), np.zeros(3), 0.0)
    b = renderer.render(np.array([0.0, 10.0, 0.0]), np.zeros(3), 0.0)
    np.testing.assert_array_equal(a, b)


def test_wrong_shape_raises(renderer):
    with pytest.raises(ValueError, match="theta"):
        renderer.render(np.zeros(2), np.zeros(3), 0.0)


def test_human_mode_dummy_driver(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    r = ArmRenderer("human", fps=1000)
    try:
        assert r.render(THETA, THETA_OTHER, 0.0) is None
        assert r.render(THETA_OTHER, THETA, 0.02) is None
        assert pygame.display.get_init()
    finally:
        r.close()
    assert not pygame.display.get_init()
    r.close()  # idempotent


def test_rgb_array_after_human_close(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    rgb = ArmRenderer("rgb_array")
    before = rgb.render(THETA, THETA_OTHER, 1.0)
    human = ArmRenderer("human")
    human.render(THETA, THETA, 0.0)
    human.close()  # quits pygame, including the font module
    after = rgb.render(THETA, THETA_OTHER, 1.0)
    np.testing.assert_array_equal(before, after)
    rgb.close()


@pytest.mark.parametrize("mode", ["rgb", "ansi", None, ""])
def test_bad_render_mode(mode):
    with pytest.raises(ValueError, match=repr(mode).replace("(", r"\(")):
        ArmRenderer(mode)


@pytest.mark.parametrize("kwargs", [{"fps": 0}, {"width": 0}, {"height": -5}, {"width": 10.5}])
def test_bad_sizes(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        ArmRenderer("rgb_array", **kwargs)


def test_missing_pygame_message(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)
    with pytest.raises(DependencyNotInstalled, match=r"astsmc-gym\[render\]"):
        ArmRenderer("rgb_array")


def test_rgb_array_works_under_gymnasiums_video_recorder(tmp_path):
    pytest.importorskip("moviepy")
    import gymnasium as gym

    import astsmc_gym

    env = gym.make(astsmc_gym.ENV_ID, scenario={"base": "paper-nominal", "duration": 0.2}, render_mode="rgb_array")
    env = gym.wrappers.RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda e: True, disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(np.full(3, 2.0, dtype=np.float32))
        done = term or trunc
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000
