import pytest

from dlo.config import PRESETS, load_config, to_toml
from dlo.control.vitac_grasp import HANDOVER_GAP, VitacGraspConfig
from dlo.errors import InputError
from dlo.perception.correct import CorrectConfig
from dlo.perception.grasp import SelectGraspConfig
from dlo.perception.held import ReconstructConfig
from dlo.perception.segmenter import SegmentConfig
from dlo.planning.cograsp import L_G_RANGE, PlanHandoverConfig
from dlo.stages.capture import CaptureConfig
from dlo.stages.new_bin import NewBinConfig
from dlo.stages.pick import PickConfig

FULL_RUN = PRESETS / "fullrun"


def test_defaults_are_the_papers():
    s, g, p, r = SegmentConfig(), SelectGraspConfig(), PickConfig(), ReconstructConfig()
    assert (s.n_prompts, s.t_merge, s.t_discard, s.a_threshold) == (20, 0.4, 0.1, 15000)
    assert g.r == 0.5 and p.eta_fz == 1.175
    assert (r.dbscan_eps, r.dbscan_min_samples) == (0.02, 10)
    assert L_G_RANGE == (0.08, 0.15) and L_G_RANGE[0] <= PlanHandoverConfig().l_g <= L_G_RANGE[1]
    assert HANDOVER_GAP == 0.0093 and VitacGraspConfig().max_regrasps == 3
    b = NewBinConfig()
    assert b.cables == 31 and b.cable.diameter == 0.011 and b.cable.mass == 0.13


def test_the_full_run_preset_is_the_papers():
    # Fig. 5's caption and Sec. IV-C: T_merge 30 %, A_threshold 4000 px, R = 0.9
    s = load_config(SegmentConfig, FULL_RUN / "segment.toml")
    g = load_config(SelectGraspConfig, FULL_RUN / "select-grasp.toml")
    assert (s.t_merge, s.a_threshold, g.r) == (0.30, 4000, 0.9)


def test_toml_file_and_overrides(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("cables = 12\n[cable]\nlength = 0.6\ndiameter = 0.0095\n")
    c = load_config(NewBinConfig, f, ["cable.mass=0.10", "seed=4"])
    assert (c.cables, c.seed, c.cable.length, c.cable.diameter, c.cable.mass) == (12, 4, 0.6, 0.0095, 0.10)
    assert c.cable.bending_stiffness == NewBinConfig().cable.bending_stiffness


def test_shown_config_loads_back_unchanged(tmp_path):
    for cls in (NewBinConfig, CaptureConfig, SegmentConfig, SelectGraspConfig, PickConfig, ReconstructConfig,
                CorrectConfig):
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
    with pytest.raises(InputError, match="'end': 'bogus' is not one of place, hold"):
        load_config(PickConfig, None, ['end="bogus"'])
    with pytest.raises(InputError, match="not one of embedded, sam2"):
        load_config(SegmentConfig, None, ["backend=torch"])
    assert load_config(PickConfig, None, ["end=hold"]).end == "hold"
