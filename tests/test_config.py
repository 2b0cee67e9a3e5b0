import pytest

from dlo.config import load_config, to_toml
from dlo.errors import InputError
from dlo.params import PaperParams, full_run
from dlo.stages.capture import CaptureConfig
from dlo.stages.new_bin import NewBinConfig


def test_defaults_are_the_papers():
    p = PaperParams()
    assert (p.segment.n_prompts, p.segment.t_merge, p.segment.t_discard, p.segment.a_threshold) == (20, 0.4, 0.1, 15000)
    assert p.select_grasp.r == 0.5 and p.pick.eta_fz == 1.175
    assert (p.handover.l_g_min, p.handover.l_g_max, p.handover.gap_success, p.handover.max_regrasps) == (
        0.08, 0.15, 0.0093, 3)
    assert (p.reconstruct.dbscan_eps, p.reconstruct.dbscan_min_samples) == (0.02, 10)
    f = full_run()
    assert (f.segment.t_merge, f.segment.a_threshold, f.select_grasp.r) == (0.30, 4000, 0.9)
    b = NewBinConfig()
    assert b.cables == 31 and b.cable.diameter == 0.011 and b.cable.mass == 0.13


def test_toml_file_and_overrides(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("cables = 12\n[cable]\nlength = 0.6\ndiameter = 0.0095\n")
    c = load_config(NewBinConfig, f, ["cable.mass=0.10", "seed=4"])
    assert (c.cables, c.seed, c.cable.length, c.cable.diameter, c.cable.mass) == (12, 4, 0.6, 0.0095, 0.10)
    assert c.cable.bending_stiffness == NewBinConfig().cable.bending_stiffness


def test_shown_config_loads_back_unchanged(tmp_path):
    for cls in (NewBinConfig, CaptureConfig, PaperParams):
        f = tmp_path / "c.toml"
        f.write_text(to_toml(cls()))
        assert load_config(cls, f) == cls()


@pytest.mark.parametrize(
    "text, needle",
    [
        ("cabels = 3\n", "unknown config key 'cabels'"),
        ("[cable]\nlenght = 0.5\n", "unknown config key 'cable.lenght'"),
        ("cables = 'many'\n", "config key 'cables': expected an integer"),
        ("cables = \n", "invalid TOML"),
    ],
)
def test_bad_config_is_one_line_naming_the_key(tmp_path, text, needle):
    f = tmp_path / "c.toml"
    f.write_text(text)
    with pytest.raises(InputError) as e:
        load_config(NewBinConfig, f)
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_bad_override():
    with pytest.raises(InputError, match="unknown config key 'settle.nope'"):
        load_config(NewBinConfig, None, ["settle.nope=1"])
    with pytest.raises(InputError, match="expected key=value"):
        load_config(NewBinConfig, None, ["cables"])


def test_a_setting_with_fixed_values_refuses_any_other():
    from dlo.params import PickConfig, SegmentConfig

    with pytest.raises(InputError, match="'end': 'bogus' is not one of place, hold"):
        load_config(PickConfig, None, ['end="bogus"'])
    with pytest.raises(InputError, match="not one of embedded, sam2"):
        load_config(SegmentConfig, None, ["backend=torch"])
    assert load_config(PickConfig, None, ["end=hold"]).end == "hold"
