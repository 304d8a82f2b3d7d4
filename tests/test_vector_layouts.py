"""One declaration per constant and array layout: the control period, and the plant-state,
privileged-state and observation layouts (:class:`quad_mj.tasks.layout.Layout`), each with the
size of what its writer produces and readers that follow it by name."""

from __future__ import annotations

import copy
import dataclasses
import pickle

import numpy as np
import pytest

from quad_mj.deploy.export import layout_lines
from quad_mj.envs import conditions as conditions_module
from quad_mj.envs.conditions import PLANT_STATE_DIM, FlightConditions, plant_draw_of
from quad_mj.envs.core import PRIVILEGED_DIM, PRIVILEGED_STATE, QuadTaskCore, privileged_dim, privileged_layout
from quad_mj.eval.control import CascadedController
from quad_mj.eval.evaluation import perturbation
from quad_mj.rl.checkpoint import shared_columns, spans
from quad_mj.sim.model import CONTROL_PERIOD
from quad_mj.sim.physics import Periods
from quad_mj.tasks import task as task_module
from quad_mj.tasks.layout import Layout
from quad_mj.tasks.sim2real import PLANT_PARAMETERS, PLANT_STATE, SIM2REAL, SIM2REAL_PLANT, PlantRandomization
from quad_mj.tasks.task import OBSERVATION_LAYOUT, get_task, observation, observation_layout_for


def test_the_control_period_is_declared_once_and_is_the_papers():
    assert CONTROL_PERIOD == 0.005                               # Ts of Sec. VI-A: the one place tests name it
    assert get_task("pitch").control_period is CONTROL_PERIOD
    assert {f.name: f.default for f in dataclasses.fields(Periods)}["period"] is CONTROL_PERIOD
    recording = pytest.importorskip("quad_mj.eval.recording")
    assert recording.TS is CONTROL_PERIOD


# ---- the Layout helper ---------------------------------------------------------------------------

def test_a_layout_names_its_fields_and_derives_every_size():
    layout = Layout(("a", ()), ("b", 3), ("c", (2, 4)))
    assert layout.names == ("a", "b", "c") and layout.size == 1 + 3 + 8
    assert layout.slice("a") == slice(0, 1) and layout.slice("b") == slice(1, 4) and layout.slice("c") == slice(4, 12)
    assert layout.shape("a") == () and layout.shape("b") == (3,) and layout.shape("c") == (2, 4)
    assert list(layout) == [("a", 1), ("b", 3), ("c", 8)]          # (name, size) pairs, as the tuples were
    assert "b" in layout and "z" not in layout
    assert list(layout.slices) == ["a", "b", "c"]
    assert layout.select("c", "a") == Layout(("a", ()), ("c", (2, 4)))
    assert Layout(("a", ())) + Layout(("b", 3), ("c", (2, 4))) == layout
    assert hash(layout) == hash(Layout(("a", ()), ("b", (3,)), ("c", (2, 4))))
    assert pickle.loads(pickle.dumps(layout)) == layout == copy.deepcopy(layout)
    with pytest.raises(KeyError, match="no field 'z'"):
        layout.slice("z")
    with pytest.raises(AttributeError):
        layout.size = 3


@pytest.mark.parametrize("fields, message", [((("a", 3), ("a", 1)), "twice"), ((("a", 0),), ">= 1"),
                                             ((("a-b", 1),), "identifier"), ((("a",),), r"\(name, shape\)")])
def test_a_bad_layout_is_refused(fields, message):
    with pytest.raises(ValueError, match=message):
        Layout(*fields)


def test_pack_and_split_are_inverse_by_name_with_leading_axes():
    layout = Layout(("a", ()), ("b", 3), ("c", (2, 4)))
    rng = np.random.default_rng(0)
    parts = {"a": rng.normal(size=(5,)), "b": rng.normal(size=(5, 3)), "c": rng.normal(size=(5, 2, 4))}
    vector = layout.pack(parts)
    assert vector.shape == (5, layout.size) and vector.dtype == np.float64
    np.testing.assert_array_equal(vector[:, layout.slice("b")], parts["b"])
    back = layout.split(vector)
    assert list(back) == list(layout.names)
    for name in parts:
        np.testing.assert_array_equal(back[name], parts[name])
    flat = dict(parts, c=parts["c"].reshape(5, 8))                 # a field of two axes may come flat
    np.testing.assert_array_equal(layout.pack(flat), vector)
    out = np.empty((5, layout.size), np.float32)
    assert layout.pack(parts, out=out) is out
    np.testing.assert_array_equal(out, vector.astype(np.float32))
    np.testing.assert_array_equal(layout.pack(dtype=np.float32, **parts), out)
    with pytest.raises(ValueError, match=r"missing \['c'\]"):
        layout.pack(a=1.0, b=np.zeros(3))
    with pytest.raises(ValueError, match=r"not in the layout \['d'\]"):
        layout.pack(dict(parts, d=0.0))
    with pytest.raises(ValueError, match="field 'b' has shape"):
        layout.pack(dict(parts, b=np.zeros((5, 4))))
    with pytest.raises(ValueError, match="last axis of 12"):
        layout.split(np.zeros(11))


# ---- plant state ---------------------------------------------------------------------------------

def test_the_plant_layout_is_the_draw_and_the_row_its_writer_fills():
    assert PLANT_PARAMETERS == PLANT_STATE.names == tuple(f.name for f in dataclasses.fields(PlantRandomization))
    draw = SIM2REAL_PLANT.sample(np.random.default_rng(3))
    assert list(draw) == list(PLANT_STATE.names)
    assert {name: np.shape(v) for name, v in draw.items()} == dict(PLANT_STATE.fields)
    row = FlightConditions._plant_vector(draw)
    assert row.shape == (PLANT_STATE.size,) == (PLANT_STATE_DIM,)
    core = QuadTaskCore(get_task("goal3d").with_options(sim2real=SIM2REAL), 3, seed=1)
    core.reset()
    assert core.conditions.plant_state.shape == (3, PLANT_STATE.size)
    for name, value in draw.items():
        np.testing.assert_array_equal(row[PLANT_STATE.slice(name)], np.ravel(value))


def test_a_plant_row_reads_back_into_its_draw_by_name():
    draw = SIM2REAL_PLANT.sample(np.random.default_rng(7))
    back = plant_draw_of(PLANT_STATE.pack(draw))
    assert list(back) == list(draw)
    for name in draw:
        assert np.shape(back[name]) == np.shape(draw[name])
        np.testing.assert_array_equal(back[name], draw[name])


def test_perturbation_reads_the_rotor_mismatch_by_name(monkeypatch):
    draw = dict(SIM2REAL_PLANT.sample(np.random.default_rng(11)), rotor_mismatch=np.array([1.0, 0.97, 1.02, 1.01]))
    row = PLANT_STATE.pack(draw)
    wind = {"wind": np.array([0.1, 0.0, 0.0]), "pushed": True}
    named = perturbation({"plant": row, **wind})
    assert named["rotor_mismatch_max"] == pytest.approx(0.03)
    assert named["rotor_mismatch_max"] == float(np.abs(row[PLANT_STATE.slice("rotor_mismatch")] - 1.0).max())
    assert named["mass"] == float(row[PLANT_STATE.slice("mass")][0])
    # a test-local layout with the fields in another order: the reader follows the declaration
    shuffled = Layout(*reversed(PLANT_STATE.fields))
    monkeypatch.setattr(conditions_module, "PLANT_STATE", shuffled)
    moved = shuffled.pack(draw)
    assert not np.array_equal(moved, row)
    assert perturbation({"plant": moved, **wind}) == named


# ---- privileged state ----------------------------------------------------------------------------

@pytest.mark.parametrize("options", [{}, {"action_history": 2}, {"error_integral": 0.5},
                                     {"action_history": 3, "error_integral": 0.5, "rotor_speed_observation": True}])
@pytest.mark.parametrize("memory", [False, True])
def test_the_privileged_layout_is_what_its_writer_produces(options, memory):
    task = get_task("goal3d").with_options(sim2real=SIM2REAL, **options)
    layout = privileged_layout(task, memory)
    assert PRIVILEGED_STATE.size == PRIVILEGED_DIM
    assert layout.names[:len(PRIVILEGED_STATE.names)] == PRIVILEGED_STATE.names
    assert PRIVILEGED_STATE.size == sum(size for _, size in PRIVILEGED_STATE)
    assert PRIVILEGED_STATE.shape("plant") == (PLANT_STATE.size,)
    core = QuadTaskCore(task, 3, seed=2)
    core.reset()
    rng = np.random.default_rng(0)
    for _ in range(4):
        core.step(rng.uniform(-1, 1, (3, task.action_dim)))
    state = core.privileged_state(memory)
    assert state.shape == (3, layout.size) == (3, privileged_dim(task, memory)) and state.dtype == np.float32
    parts = layout.split(state)
    np.testing.assert_array_equal(parts["kinematics"], core.kinematics().astype(np.float32))
    np.testing.assert_array_equal(parts["plant"], core.conditions.plant_state.astype(np.float32))
    np.testing.assert_array_equal(parts["wind_force"], core.conditions.wind_force.astype(np.float32))
    np.testing.assert_array_equal(parts["previous_action"], core.previous_action.astype(np.float32))
    expected_memory = [name for name in ("action_history", "error_integral")
                       if memory and name in task.observation_layout]
    assert [name for name in layout.names if name not in PRIVILEGED_STATE] == expected_memory
    if "action_history" in expected_memory:
        np.testing.assert_array_equal(parts["action_history"], core.action_history.astype(np.float32))
    if "error_integral" in expected_memory:
        np.testing.assert_array_equal(parts["error_integral"], core.error_integral.astype(np.float32))


def test_the_critic_input_mapping_reads_the_privileged_layout_by_name():
    small = privileged_layout(get_task("goal3d"), True)
    big = privileged_layout(get_task("goal3d").with_options(action_history=2, error_integral=0.5), True)
    src, dst = shared_columns(small, big)
    assert src == dst == list(range(PRIVILEGED_DIM))
    assert spans(big)["error_integral"] == range(big.slice("error_integral").start, big.size)


# ---- observation ---------------------------------------------------------------------------------

@pytest.mark.parametrize("options", [{}, {"rotor_speed_observation": True}, {"action_history": 3},
                                     {"error_integral": 0.5, "rotor_speed_observation": True, "action_history": 1}])
def test_the_observation_layout_is_what_its_writer_produces(options):
    task = get_task("goal3d").with_options(**options)
    layout = task.observation_layout
    assert layout == observation_layout_for(task.rotor_speed_observation, task.action_history,
                                            bool(task.error_integral))
    assert layout.names[:len(OBSERVATION_LAYOUT.names)] == OBSERVATION_LAYOUT.names
    assert task.observation_dim == layout.size == sum(size for _, size in layout)
    core = QuadTaskCore(task, 4, seed=5)
    obs = core.reset()
    assert obs.shape == (4, layout.size)
    obs, *_ = core.step(np.random.default_rng(1).uniform(-1, 1, (4, task.action_dim)))
    assert obs.shape == (4, layout.size)
    parts = layout.split(obs)
    np.testing.assert_array_equal(parts["previous_action"], core.previous_action.astype(np.float32))
    if task.rotor_speed_observation:
        np.testing.assert_array_equal(parts["rotor_speed"],
                                      (core.sim.rotor_rpm / core.airframe.hover_rpm - 1.0).astype(np.float32))
    if task.action_history:
        np.testing.assert_array_equal(parts["action_history"], core.action_history.astype(np.float32))
    if task.error_integral:
        np.testing.assert_array_equal(parts["error_integral"], core.error_integral.astype(np.float32))


def test_the_observation_function_writes_every_field_where_the_layout_puts_it():
    n, rng = 3, np.random.default_rng(4)
    given = {"position_error": rng.normal(size=(n, 3)), "euler": rng.normal(size=(n, 3)),
             "body_velocity": rng.normal(size=(n, 3)), "body_rates": rng.normal(size=(n, 3)),
             "previous_action": rng.uniform(-1, 1, (n, 4))}
    rotor, history, integral = rng.uniform(4000, 9000, (n, 4)), rng.uniform(-1, 1, (n, 2, 4)), rng.normal(size=(n, 3))
    obs = observation(*given.values(), rotor, 6000.0, np.inf, history, integral)
    layout = observation_layout_for(True, 2, True)
    assert obs.shape == (n, layout.size)
    parts = layout.split(obs)
    for name, value in given.items():
        np.testing.assert_array_equal(parts[name], value.astype(np.float32))
    np.testing.assert_array_equal(parts["rotor_speed"], (rotor / 6000.0 - 1.0).astype(np.float32))
    np.testing.assert_array_equal(parts["action_history"], history.astype(np.float32))
    np.testing.assert_array_equal(parts["error_integral"], integral.astype(np.float32))
    assert observation(*given.values()).shape == (n, OBSERVATION_LAYOUT.size)


def test_the_export_header_and_the_controller_read_the_observation_by_name(monkeypatch):
    task = get_task("goal3d").with_options(rotor_speed_observation=True, action_history=2, error_integral=0.5)

    def heads(lines):
        return [line.split(": ", 1)[0] for line in lines]
    assert heads(layout_lines(task)) == [f"obs[{part.start}:{part.stop}]  {name}"
                                         for name, part in task.observation_layout.slices.items()]
    assert heads(layout_lines(task))[-1] == "obs[28:31]  error_integral"          # 16 + 4 + 2 x 4
    declared = task_module.observation_layout_for      # a test-local order: the header follows it
    monkeypatch.setattr(task_module, "observation_layout_for", lambda *a: Layout(*reversed(declared(*a).fields)))
    assert heads(layout_lines(task))[0] == "obs[0:3]  error_integral"
    monkeypatch.undo()
    controller = CascadedController(task)
    obs = QuadTaskCore(task, 2, seed=0).reset()
    np.testing.assert_array_equal(controller(obs), controller(obs[:, :OBSERVATION_LAYOUT.size]))
