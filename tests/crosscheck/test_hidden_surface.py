"""`scripts/hidden-surface` (docs/validation.md, "Findings") on analytic cases, and its robot
and obstacle geometry (Pinocchio, the robot description's capsules, the scenario's solids)
against Tandem's own ground truth in a replay.
"""
import csv
import os
import re
import pathlib
import runpy
import subprocess
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = os.environ.get("TANDEM_BIN", str(ROOT / "target" / "debug" / "tandem"))
HS = runpy.run_path(str(ROOT / "scripts" / "hidden-surface"), run_name="hidden_surface")
ORIGIN = np.zeros(3)


def test_a_rays_interval_in_a_ball_is_the_closed_form():
    # a capsule whose ends coincide is a ball: rays from the origin at angle θ to its centre's
    # direction enter and leave it at L cos θ ∓ sqrt(ρ² − L² sin² θ)
    centre, rho = np.array([0.0, 0.0, 2.0]), 0.3
    theta = np.linspace(0.0, 0.149, 25)  # up to just inside asin(ρ / L) = 0.1506
    units = np.stack([np.sin(theta), np.zeros_like(theta), np.cos(theta)], 1)
    inside, t_in, t_out = HS["ray_interval"](ORIGIN, units, np.full(len(units), 5.0), centre, centre, rho)
    half = np.sqrt(rho**2 - (2.0 * np.sin(theta)) ** 2)
    assert inside.all()
    np.testing.assert_allclose(t_in, 2.0 * np.cos(theta) - half, atol=1e-7)
    np.testing.assert_allclose(t_out, 2.0 * np.cos(theta) + half, atol=1e-7)
    # rays that pass beside it, and a ray that ends before reaching it
    beside = np.stack([np.sin(theta + 0.16), np.zeros_like(theta), np.cos(theta + 0.16)], 1)
    assert not HS["ray_interval"](ORIGIN, beside, np.full(len(units), 5.0), centre, centre, rho)[0].any()
    short = HS["ray_interval"](ORIGIN, units[:1], np.array([1.6]), centre, centre, rho)
    assert not short[0].any()


def test_the_part_of_a_sphere_a_camera_faces():
    # from a point at distance L a sphere of radius R shows the cap (1 − R / L) / 2 of its area
    points, normals = HS["surface"]({"sphere": {"center": [0.0, 0.0, 2.0], "radius": 0.5}})
    facing, seen = HS["visibility"]([ORIGIN], [], points, normals)
    assert abs(facing.mean() - (1 - 0.5 / 2.0) / 2) < 0.01
    assert (seen == facing).all()  # nothing in the way


def test_a_link_in_front_hides_and_one_beside_does_not():
    points, normals = HS["surface"]({"sphere": {"center": [0.0, 0.0, 2.0], "radius": 0.1}})
    ball = np.array([0.0, 0.0, 1.0])
    # at 1 m its 0.1 m radius subtends more than the sphere's 0.1 m at 2 m
    facing, seen = HS["visibility"]([ORIGIN], [(ball, ball, 0.1)], points, normals)
    assert facing.sum() > 100 and not seen.any()
    aside = np.array([0.5, 0.0, 1.0])
    facing, seen = HS["visibility"]([ORIGIN], [(aside, aside, 0.1)], points, normals)
    assert (seen == facing).all()
    # a second camera that sees past the link sees what the first does not
    facing, seen = HS["visibility"]([ORIGIN, np.array([1.5, 0.0, 2.0])], [(ball, ball, 0.1)], points, normals)
    assert seen.any() and not seen[((ORIGIN - points) * normals).sum(1) > 0].all()


def test_the_self_removals_rule():
    # a ball of radius 0.05 m at 1 m: padded to 0.08 m; rays at 0.07 rad pass 7 cm from its
    # centre, through the padding only
    ball = np.array([0.0, 0.0, 1.0])
    ray = np.array([np.sin(0.07), 0.0, np.cos(0.07)])
    t_out = np.cos(0.07) + np.sqrt(0.08**2 - np.sin(0.07) ** 2)  # where the ray leaves the padding
    depths = np.array([
        np.cos(0.07) - 0.03,  # in front of the padded link by less than the margin: erased
        t_out + 0.04,  # behind it by less than shadow_m: erased
        t_out + 0.2,  # far behind it, not occluded by the link itself: seen
        np.cos(0.07) - 0.2,  # far in front of it: seen
    ])
    points = depths[:, None] * ray
    facing, seen = HS["visibility"]([ORIGIN], [(ball, ball, 0.05)], points, -np.tile(ray, (4, 1)))
    assert facing.all()
    assert seen.tolist() == [False, False, True, True]
    # through the link itself (at 0.03 rad, 3 cm from its centre): hidden however far behind
    through = np.array([np.sin(0.03), 0.0, np.cos(0.03)])
    facing, seen = HS["visibility"]([ORIGIN], [(ball, ball, 0.05)], [2.0 * through], [-through])
    assert facing.all() and not seen.any()


def recorded(episode, duration):
    """A regression file of the 1000-episode run and the joint positions and ground truth
    (`t`, `q_*`, `gt_*` of `timeseries.csv`) of its first `duration` seconds, recorded by
    `tandem run` on the code before C5's braking latch (2026-12-25): the path the findings of
    docs/validation.md describe. The latch changed both paths (`e000509` no longer strikes its
    box), and the script is checked here on the recorded ones, not on the controller of the
    day."""
    name = f"default-2026-{episode}"
    scenario = ROOT / f"crates/campaign/tests/regressions/{name}.toml"
    return scenario, ROOT / f"tests/crosscheck/data/{name}-{duration}s.csv"


@pytest.fixture(scope="module")
def replay_e000509():
    # the regression file of a box struck by the LWR4's upper arm at 6.28 s (docs/validation.md)
    scenario, timeseries = recorded("e000509", 6.4)
    return HS["Replay"](scenario, timeseries, "box1")


def test_the_replays_geometry_is_tandems_ground_truth(replay_e000509):
    # wherever the box is within 5 cm of the arm, its sampled surface's clearance to the
    # Pinocchio-posed capsules is Tandem's ground-truth clearance (gt_box1) to within the
    # surface sampling (about 1 cm between points)
    r = replay_e000509
    near = [k for k in range(len(r.times)) if r.ground_truth[k] < 0.05]
    assert len(near) > 50
    for k in near[:: max(1, len(near) // 60)]:
        _, clearance = r.struck(k)
        assert abs(clearance - r.ground_truth[k]) < 0.002, (r.times[k], clearance, r.ground_truth[k])
    assert [round(t, 3) for t in r.onsets()] == [6.275]


def test_the_struck_part_was_hidden(replay_e000509):
    # the finding the docs draw from this replay: the part struck was hidden for seconds
    r = replay_e000509
    k0 = r.cycle(6.275)
    struck, _ = r.struck(k0)
    hidden_since = [r.visibility(r.cycle(6.275 - back))[1][struck] for back in (0.0, 0.5, 1.0, 2.0, 3.0)]
    assert hidden_since == [False] * 5
    # and its 2 cm neighbourhood: last seen 1.2 s before, at 5.075 s ("5.1 s", docs/validation.md)
    near = HS["neighbourhood"](r.points(k0), struck)
    assert struck in near and len(near) > 1
    assert [r.visibility(r.cycle(t))[1][near].any() for t in (5.075, 5.175, 5.575)] == [True, False, False]


def test_a_path_is_linear_between_waypoints_and_held_outside():
    # as tandem_sim's Obstacle::offset (docs/scenarios.md, `path`)
    path = [{"t": 1.0, "offset": [1.0, 0.0, 0.0]}, {"t": 3.0, "offset": [0.0, 0.0, 2.0]}]
    for t, want in [(0.5, [1, 0, 0]), (1.0, [1, 0, 0]), (2.5, [0.25, 0, 1.5]), (3.0, [0, 0, 2]), (9.0, [0, 0, 2])]:
        np.testing.assert_allclose(HS["path_offset"](path, t), want, atol=1e-12)
    np.testing.assert_allclose(HS["path_offset"]([], 2.0), [0, 0, 0])


@pytest.mark.parametrize(
    "solid",
    [
        {"sphere": {"center": [0.1, 0.2, 0.3], "radius": 0.1}},
        {"capsule": {"a": [0.0, 0.0, 0.0], "b": [0.1, 0.0, 0.4], "radius": 0.1}},
        {"box": {"center": [0.0, 0.1, 0.5], "half_extents": [0.08, 0.06, 0.1], "yaw_deg": 30.0}},
    ],
)
def test_the_surface_samples_lie_on_the_solid_all_round(solid):
    points, normals = HS["surface"](solid)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)
    rng = np.random.default_rng(5)
    if "box" in solid:
        box = solid["box"]
        yaw = np.radians(box["yaw_deg"])
        rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        h = np.array(box["half_extents"])
        local = (points - box["center"]) @ rot
        np.testing.assert_allclose(np.abs(local / h).max(1), 1.0, atol=1e-12)
        u = rng.normal(size=(300, 3))
        probe = box["center"] + (u / np.abs(u / h).max(1)[:, None]) @ rot.T
    else:
        a = np.array(solid.get("capsule", {}).get("a", solid.get("sphere", {}).get("center")))
        b = np.array(solid.get("capsule", {}).get("b", a))
        r = (solid.get("capsule") or solid.get("sphere"))["radius"]
        np.testing.assert_allclose(HS["point_segment_distance"](points, a, b), r, atol=1e-12)
        # random points of the surface: each has a sample within 2.5 cm
        raw = a + rng.uniform(0, 1, (300, 1)) * (b - a) + rng.normal(size=(300, 3))
        t = np.clip(((raw - a) @ (b - a)) / max((b - a) @ (b - a), 1e-12), 0, 1)
        axis = a + t[:, None] * (b - a)
        probe = axis + r * (raw - axis) / np.linalg.norm(raw - axis, axis=1)[:, None]
    gaps = np.linalg.norm(probe[:, None, :] - points[None, :, :], axis=2).min(1)
    assert gaps.max() < 0.025


def test_the_self_removal_parameters_are_the_shipped_defaults():
    # the script restates SelfRemovalParams::default (crates/depth/src/process.rs): a change
    # there must be made here too
    source = (ROOT / "crates/depth/src/process.rs").read_text()
    body = source[source.index("impl Default for SelfRemovalParams") :]
    body = body[: body.index("\n}\n")]
    for field, value in [("padding_m", HS["PADDING_M"]), ("margin_m", HS["MARGIN_M"]),
                         ("noise_per_m2", HS["NOISE_PER_M2"]), ("shadow_m", HS["SHADOW_M"])]:
        assert re.search(rf"\b{field}: {re.escape(repr(value))},", body), field


def test_the_smallest_rotation_between_two_directions():
    rng = np.random.default_rng(8)
    for u, v in list(rng.normal(size=(20, 2, 3))) + [(np.array([0.0, 0, 1]), np.array([0.0, 0, -1]))]:
        u, v = u / np.linalg.norm(u), v / np.linalg.norm(v)
        rot = HS["rotation_between"](u, v)
        np.testing.assert_allclose(rot @ u, v, atol=1e-12)
        np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-12)
        assert abs(np.linalg.det(rot) - 1) < 1e-12
        # the smallest: it turns about u × v, which it leaves where it is
        w = np.cross(u, v)
        if np.linalg.norm(w) > 1e-9:
            np.testing.assert_allclose(rot @ w, w, atol=1e-12)


def test_a_body_parts_samples_stay_on_it_and_in_place_as_it_moves():
    a, b, r = np.array([0.1, 0.0, 1.0]), np.array([0.1, 0.3, 1.1]), 0.04
    part = HS["Part"](a, b, r)
    points, normals = part.at(a, b)
    reference, reference_normals = HS["surface"]({"capsule": {"a": a.tolist(), "b": b.tolist(), "radius": r}}, part.n)
    np.testing.assert_allclose(points, reference, atol=1e-12)
    np.testing.assert_allclose(normals, reference_normals, atol=1e-12)
    # a rigid motion that turns the axis about a line across it, and a shift: every sample
    # moves with it (a roll about the axis itself is not followed: a capsule does not show it)
    w = np.cross(b - a, [1.0, 0.0, 0.0])
    w /= np.linalg.norm(w)
    k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    turn = np.eye(3) + np.sin(0.7) * k + (1 - np.cos(0.7)) * k @ k
    shift = np.array([0.5, -0.2, 0.1])
    moved, moved_normals = part.at(turn @ a + shift, turn @ b + shift)
    np.testing.assert_allclose(moved, points @ turn.T + shift, atol=1e-12)
    np.testing.assert_allclose(moved_normals, normals @ turn.T, atol=1e-12)
    # a stretch: the samples keep to the surface, the ends' half-spheres keep their size
    longer = b + 0.1 * (b - a)
    stretched, _ = part.at(a, longer)
    np.testing.assert_allclose(HS["point_segment_distance"](stretched, a, longer), r, atol=1e-12)
    # about 1 cm apart: a random point of the surface has a sample within 1.5 cm
    rng = np.random.default_rng(2)
    raw = a + rng.uniform(0, 1, (300, 1)) * (b - a) + rng.normal(size=(300, 3))
    t = np.clip(((raw - a) @ (b - a)) / ((b - a) @ (b - a)), 0, 1)
    axis = a + t[:, None] * (b - a)
    probe = axis + r * (raw - axis) / np.linalg.norm(raw - axis, axis=1)[:, None]
    assert np.linalg.norm(probe[:, None, :] - points[None, :, :], axis=2).min(1).max() < 0.015


def test_a_cameras_field_of_view_and_range():
    # a camera at the origin looking along world +x: camera z = world x, camera x (image
    # right) = world −y, camera y (image down) = world −z; 525 px focal length, 640 × 480
    view = HS["camera_view"](ORIGIN, [1.0, 0.0, 0.0])
    edge_u, edge_v = 320.0 / 525.0, 240.0 / 525.0  # half-widths in tan(angle)
    z = 2.0
    inside = [[z, 0, 0], [z, -0.999 * edge_u * z, 0], [z, 0.999 * edge_u * z, 0.999 * edge_v * z], [0.41, 0, 0], [3.99, 0, 0]]
    outside = [[z, -1.001 * edge_u * z, 0], [z, 0, 1.001 * edge_v * z], [0.39, 0, 0], [4.01, 0, 0], [-z, 0, 0]]
    assert view(np.array(inside, float)).all()
    assert not view(np.array(outside, float)).any()


def test_another_part_of_the_body_in_front_hides():
    points, normals = HS["surface"]({"sphere": {"center": [0.0, 0.0, 2.0], "radius": 0.05}})
    hand = np.array([0.0, 0.0, 1.5])
    facing, seen = HS["visibility"]([ORIGIN], [], points, normals, others=[(hand, hand, 0.06)])
    assert facing.sum() > 100 and not seen.any()
    facing, seen = HS["visibility"]([ORIGIN], [], points, normals, others=[(hand + [0.3, 0, 0], hand + [0.3, 0, 0], 0.06)])
    assert (seen == facing).all()
    # out of the camera's field of view: not seen, though nothing is in the way
    view = HS["camera_view"](ORIGIN, [1.0, 0.0, 0.0])  # looking away from the sphere
    facing, seen = HS["visibility"]([ORIGIN], [], points, normals, views=[view])
    assert not facing.any() and not seen.any()


@pytest.fixture(scope="module")
def body_run_e000559(tmp_path_factory):
    # the regression file whose LWR4 began a contact with the person at 6.515 s (link 2); the
    # person's solids from the scenario by Tandem's own code (`examples/body_solids`)
    scenario, timeseries = recorded("e000559", 6.6)
    out = tmp_path_factory.mktemp("e000559")
    examples = pathlib.Path(BIN).parent / "examples" / "body_solids"
    subprocess.run([str(examples), str(scenario), str(out / "body.csv")], check=True, capture_output=True)
    return scenario, timeseries, out / "body.csv"


@pytest.fixture(scope="module")
def body_replay_e000559(body_run_e000559):
    return HS["BodyReplay"](*body_run_e000559)


def test_the_bodys_geometry_is_tandems_ground_truth(body_replay_e000559):
    # wherever the person is within 5 cm of the arm, the sampled body's clearance to the
    # Pinocchio-posed capsules is Tandem's ground-truth clearance (gt_human) to within the
    # sampling; the body file's parts are the world's (body_solids) at the time series' times
    r = body_replay_e000559
    # (the body file covers the whole scenario, the run only its first 6.6 s)
    assert len(r.parts) == 13 and len(r.body_times) >= len(r.times)
    np.testing.assert_allclose(r.body_times[: len(r.times)], r.times, atol=1e-9)
    near = [k for k in range(len(r.times)) if r.ground_truth[k] < 0.05]
    assert len(near) > 20
    for k in near[:: max(1, len(near) // 20)]:
        _, _, _, clearance, _ = r.struck(k)
        assert abs(clearance - r.ground_truth[k]) < 0.002, (r.times[k], clearance, r.ground_truth[k])
    assert 6.515 in [round(t, 3) for t in r.onsets()]


def test_a_person_onsets_struck_part_and_when_it_was_seen(body_replay_e000559):
    r = body_replay_e000559
    (o,) = HS["person_onsets"](r, [6.515])
    # docs/validation.md ("The contacts the robot began with the person"): the left hand,
    # closing at 0.44 m/s, last seen 0.14 s before the onset
    assert o["part"] == "left_hand"
    assert abs(o["part_approach_mps"] - 0.441) < 0.005
    assert abs(o["point_last_seen_s"] - 0.14) < 0.006
    # the person's share of the closing over the onset's cycle and the robot's (the arm moved
    # from k − 1 to k, the part where it was) add up to the ground truth's change
    k = r.cycle(6.515)
    j, part, i, _, _ = r.struck(k)
    point = part.at(*r.body(k - 1)[j][:2])[0][i : i + 1]
    gap = lambda c: min(HS["point_segment_distance"](point, a, b)[0] - rr for a, b, rr in r.capsules(c))
    robot_share = gap(k - 1) - gap(k)
    period = r.times[k] - r.times[k - 1]
    closing = r.ground_truth[k - 1] - r.ground_truth[k]
    assert abs(o["part_approach_mps"] * period + robot_share - closing) < 5e-4, (o, robot_share, closing)
    assert abs(o["sample_clearance_m"] - o["ground_truth_m"]) < 0.002
    assert o["neighbourhood"] > 1
    # the neighbourhood holds the struck sample, so it is seen no later than the sample
    if o["point_last_seen_s"] is not None:
        assert o["neighbourhood_last_seen_s"] is not None
        assert o["neighbourhood_last_seen_s"] <= o["point_last_seen_s"] + 1e-9


def test_person_onsets_examines_each_onset_the_robot_began(body_run_e000559, body_replay_e000559, tmp_path):
    # scripts/person-onsets over a campaign directory of one episode whose replay and body file
    # are already there (so no binary runs): of its events only the robot-caused onset with the
    # person is examined, as hidden-surface's person mode finds it
    scenario, timeseries, body = body_run_e000559
    campaign, out = tmp_path / "campaign", tmp_path / "out"
    (campaign / "episodes").mkdir(parents=True)
    (campaign / "episodes" / "e000559.toml").write_text(scenario.read_text())
    (out / "runs" / "e000559").mkdir(parents=True)
    for name, source in (("timeseries.csv", timeseries), ("body.csv", body)):
        (out / "runs" / "e000559" / name).write_bytes(source.read_bytes())
    head = "episode,index,t,body,clearance_m,contact,onset,cause,robot_approach_mps,perceived_m,link,point,point_gap_m,point_perceived_m"
    events = [
        '"e000559",559,6.51,"human",0.0004,false,false,"robot",0.0007,0.003,"lwr4_link_2","upper_arm_1",0.05,0.049',
        '"e000559",559,6.515,"human",-0.0015,true,true,"robot",0.0007,0.003,"lwr4_link_2","upper_arm_1",0.05,0.049',
        '"e000559",559,6.52,"human",-0.002,true,true,"person",0.0,0.003,"lwr4_link_2","upper_arm_1",0.05,0.049',
        '"e000559",559,6.525,"box1",-0.002,true,true,"robot",0.001,0.003,"lwr4_link_2","upper_arm_1",0.05,0.049',
    ]
    (campaign / "events.csv").write_text("\n".join([head] + events) + "\n")
    env = {**os.environ, "TANDEM_BIN": "/nonexistent", "BODY_SOLIDS_BIN": "/nonexistent"}
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "person-onsets"), str(campaign), str(out), "--jobs", "1"],
                          check=True, capture_output=True, text=True, env=env)
    assert "1 onsets in 1 episodes" in done.stdout
    rows = list(csv.DictReader(open(out / "person_onsets.csv")))
    (expected,) = HS["person_onsets"](body_replay_e000559, [6.515])
    assert len(rows) == 1 and rows[0]["t"] == "6.515" and rows[0]["part"] == expected["part"]
    assert float(rows[0]["part_approach_mps"]) == expected["part_approach_mps"]
    assert float(rows[0]["point_last_seen_s"]) == expected["point_last_seen_s"]
    svg = (out / "person_onsets.svg").read_text()
    assert svg.count("<circle") == 1 + 4  # the onset and the legend's four


def test_a_body_file_that_does_not_fit_the_run_is_refused(body_run_e000559, tmp_path):
    # cut short (the run's later cycles have no body), a part missing from a cycle, a NaN
    scenario, timeseries, body = body_run_e000559
    lines = body.read_text().splitlines()
    short = lines[: 1 + 13 * 100]
    missing = lines[:5] + lines[6:]
    nan = lines[:20] + [",".join(lines[20].split(",")[:2] + ["nan"] + lines[20].split(",")[3:])] + lines[21:]
    for name, body in [("short", short), ("missing", missing), ("nan", nan)]:
        path = tmp_path / f"{name}.csv"
        path.write_text("\n".join(body) + "\n")
        with pytest.raises(ValueError):
            HS["BodyReplay"](scenario, timeseries, path)
