"""``[run] extends``: a scene that starts from another one (the `consistency` scene is the multiscale scene)."""
import pytest

from workflows.schema import SceneError
from workflows.scenes import load_scene, resolve_scene


def test_consistency_is_the_multiscale_scene_with_its_own_name():
    base = resolve_scene(load_scene("multiscale")[0])
    cons = resolve_scene(load_scene("consistency")[0])
    assert cons["run"]["name"] == "consistency" and cons["run"]["job"] == "multiscale"
    for sec in base:
        if sec != "run":
            assert cons[sec] == base[sec]


def test_user_scene_overrides_key_by_key_and_cycles_are_refused(tmp_path):
    (tmp_path / "mine.toml").write_text('[run]\nextends = "terzaghi"\nname = "mine"\n[continuum]\nny = 12\n')
    raw, _ = load_scene(tmp_path / "mine.toml")
    base = load_scene("terzaghi")[0]
    assert raw["continuum"]["ny"] == 12
    assert {k: v for k, v in raw["continuum"].items() if k != "ny"} == \
        {k: v for k, v in base["continuum"].items() if k != "ny"}
    (tmp_path / "a.toml").write_text('[run]\nextends = "b.toml"\n')
    (tmp_path / "b.toml").write_text('[run]\nextends = "a.toml"\n')
    with pytest.raises(SceneError, match="extends"):
        load_scene(tmp_path / "a.toml")


def test_builtin_name_wins_over_a_folder_of_that_name(tmp_path, monkeypatch):
    # `grain2biot run` from a folder that holds an earlier run folder ``blind/`` must still mean the built-in
    # default scene; a folder that is no scene name is a clear error naming it
    monkeypatch.chdir(tmp_path)
    (tmp_path / "blind").mkdir()
    raw, origin = load_scene("blind")
    assert origin == "builtin:blind"
    (tmp_path / "notascene").mkdir()
    with pytest.raises(SceneError, match="is a folder"):
        load_scene("notascene")
