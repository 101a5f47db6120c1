"""The planner's contact model encloses the pushes MuJoCo measured on the paddles of a
recorded run (`bags/contacts`, a `rally`: both robots, every hit's `/sim/<robot>/paddle_wrench`,
the hit requests and the joint states): every sample inside the shipped [F_ext] box of eq. 27
at that sample's paddle angle, every contact inside the window around its requested t_hit."""

from pathlib import Path

import pytest

from volley_bringup.contact_wrench import CONTACT_MODEL_KEYS as KEYS
from volley_bringup.contact_wrench import contact_model, model_excess, read_contacts
from volley_description.cell import load_cell_params
from volley_planner.online.config import PLANNER_PARAMETERS, OnlineConfig

ROOT = Path(__file__).resolve().parents[1]
BAG = ROOT / "bags" / "contacts"
YAML = ROOT / "ros_ws/src/volley_bringup/config/deformation_planner.yaml"


@pytest.fixture(scope="module")
def contacts():
    """The planned hits of the bag: in a rally every contact answers a request."""
    cs = read_contacts(BAG)
    assert len(cs) >= 8 and {c.robot for c in cs} == {"left", "right"}
    assert all(c.t_hit is not None for c in cs), [(c.robot, float(c.t[0])) for c in cs if c.t_hit is None]
    return cs


def shipped(**change) -> OnlineConfig:
    cfg = contact_model(YAML)
    assert {k: getattr(cfg, k) for k in KEYS} == {k: PLANNER_PARAMETERS.default(k) for k in KEYS}  # YAML = node
    return contact_model(YAML, **change)


def test_every_push_lies_in_the_shipped_box(contacts):
    e = model_excess(contacts, shipped())
    assert e.size >= 100 and e.max() == 0.0


@pytest.mark.parametrize("change", [{"contact_force": 8.0}, {"contact_offset": 0.0005}])
def test_a_smaller_model_misses_pushes(contacts, change):
    """The check can fail: a peak force or a lever arm below the measured ones leaves samples
    out. (Friction cannot be told apart this way: the box bounds the friction cone by its
    axis-aligned hull, which holds tangential pushes at any paddle angle but 0 and 90 deg.)"""
    assert model_excess(contacts, shipped(**change)).max() > 0.0


def test_every_contact_lies_in_the_window_around_its_hit(contacts):
    cfg = shipped()
    for c in contacts:
        assert c.t[0] >= c.t_hit - cfg.contact_before - 1e-9
        assert c.t[-1] + 1e-3 <= c.t_hit + cfg.contact_after + 1e-9


def test_the_friction_bound_is_the_cells_paddle_friction():
    """MuJoCo's friction cone of the puck-paddle pairs (cell.yaml friction.paddle) bounds the
    tangential push: the model's contact_friction is that coefficient, one source for both."""
    assert PLANNER_PARAMETERS.default("contact_friction") == load_cell_params()["friction"]["paddle"]
