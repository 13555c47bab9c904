"""The safety shield (herdctl.world.shield): its QP solvers, its barriers and filter on random geometries,
and the rush controller, which breaks the drones without it and not with it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from herdctl.config.defaults import preset_config
from herdctl.config.hydra import compose
from herdctl.config.schema import ShieldConfig, WorldConfig, legacy_shield, world_config
from herdctl.control import RushConfig, RushController
from herdctl.errors import ConfigError
from herdctl.world import HerdingWorld, polytope_kernel
from herdctl.world.qp import project_planar, solve_batch
from herdctl.world.shield import BarrierRows, Shield, ShieldReport

FULL = world_config(compose(["shield=full"]))
OFF = preset_config(ShieldConfig, "shield", "shield/off")  # the paper's world: no barrier
DRONE = FULL.env.drone
TOL = 1e-7  # m/s, what "satisfies" allows for rounding

finite = {"allow_nan": False, "allow_infinity": False}
PROPERTY = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# -- the planar projection --------------------------------------------------------------------------------
@st.composite
def planar_problems(draw, discs=None):
    """One projection problem: a point, up to 6 half-planes (unit normals) and up to 2 discs (or `discs`)."""
    m = draw(st.integers(0, 6))
    q = draw(st.integers(0, 2)) if discs is None else discs
    point = draw(arrays(float, 2, elements=st.floats(-3, 3, **finite)))
    angles = draw(arrays(float, m, elements=st.floats(0, 2 * np.pi, **finite)))
    offsets = draw(arrays(float, m, elements=st.floats(-2, 2, **finite)))
    centres = draw(arrays(float, (q, 2), elements=st.floats(-1, 1, **finite)))
    radii = draw(arrays(float, q, elements=st.floats(0.3, 3, **finite)))
    normals = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    return point, normals, offsets, centres, radii


def _meets(u, normals, offsets, centres, radii, tol=TOL):
    """``(N,)`` bool: the points ``u (N, 2)`` meet every half-plane and disc within ``tol``."""
    ok = ((u @ normals.T) <= offsets + tol).all(-1) if len(offsets) else np.ones(len(u), bool)
    for c, r in zip(centres, radii, strict=True):
        ok &= np.linalg.norm(u - c, axis=-1) <= r + tol
    return ok


def _project(point, normals, offsets, centres, radii):
    m, q = len(offsets), len(radii)
    return project_planar(
        point[None],
        normals.reshape(1, m, 2),
        offsets.reshape(1, m),
        np.ones((1, m), bool),
        centres.reshape(1, q, 2),
        radii.reshape(1, q),
    )


@PROPERTY
@given(planar_problems())
def test_projection_is_feasible_and_no_farther_than_any_feasible_point(problem):
    point, normals, offsets, centres, radii = problem
    (u,), (ok,) = _project(point, normals, offsets, centres, radii)
    samples = np.random.default_rng(0).uniform(-4, 4, (4000, 2))
    feasible = samples[_meets(samples, normals, offsets, centres, radii, tol=0.0)]
    if ok:
        assert _meets(u[None], normals, offsets, centres, radii)[0]
        if len(feasible):
            assert np.linalg.norm(u - point) <= np.linalg.norm(feasible - point, axis=-1).min() + 1e-9
    else:
        assert len(feasible) == 0  # infeasible: no sampled point is feasible either
    if _meets(point[None], normals, offsets, centres, radii, tol=0.0)[0]:
        assert ok and np.array_equal(u, point)  # nothing active: returned as given


@PROPERTY
@given(planar_problems(), st.integers(4, 12))
def test_projection_agrees_with_daqp_on_polygons(problem, sides):
    """Discs as inscribed polygons make the same problem for both solvers: same answer."""
    point, normals, offsets, centres, radii = problem
    angle = 2 * np.pi * np.arange(sides) / sides
    poly = np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    rows = [normals] + [poly for _ in radii]
    rhs = [offsets] + [r * np.cos(np.pi / sides) + poly @ c for c, r in zip(centres, radii, strict=True)]
    A, b = np.concatenate(rows), np.concatenate(rhs)
    (u,), (ok,) = project_planar(
        point[None], A[None], b[None], np.ones((1, len(b)), bool), np.zeros((1, 0, 2)), np.zeros((1, 0))
    )
    x, found = solve_batch(2.0 * np.eye(2), -2.0 * point[None], A[None], b[None])
    if ok and found[0]:
        np.testing.assert_allclose(u, x[0], atol=1e-5)  # DAQP meets its rows to about 1e-6 only
    elif ok != found[0]:
        # Only a problem whose feasible set is (nearly) a single point may be judged differently.
        slack = b - A @ (u if ok else x[0])
        assert slack.min() > -1e-6 and np.sort(slack)[:3].max() < 1e-6


@st.composite
def planar_batches(draw):
    """2-5 projection problems with the same number of discs, and a number of padding rows."""
    q = draw(st.integers(0, 2))
    return draw(st.lists(planar_problems(discs=q), min_size=2, max_size=5)), draw(st.integers(0, 3))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(planar_batches())
def test_projection_of_each_problem_is_the_same_alone_and_in_any_batch(batch):
    """Bit for bit: the candidates a batch computes depend on its widest problem (rows to pair, line-disc
    crossings of the broken-first rows), but which ones a problem may use never does; invalid padding rows
    change nothing either."""
    problems, padding = batch
    m = max(len(p[2]) for p in problems) + padding
    P = len(problems)
    point = np.stack([p[0] for p in problems])
    normals = np.tile([1.0, 0.0], (P, m, 1))
    offsets = np.full((P, m), -50.0)  # invalid rows: these would make every problem infeasible
    valid = np.zeros((P, m), bool)
    for k, (_, n, c, _, _) in enumerate(problems):
        normals[k, : len(c)], offsets[k, : len(c)], valid[k, : len(c)] = n, c, True
    centres = np.stack([p[3] for p in problems])
    radii = np.stack([p[4] for p in problems])
    together, ok = project_planar(point, normals, offsets, valid, centres, radii)
    for k, problem in enumerate(problems):
        (alone,), (alone_ok,) = _project(*problem)
        assert ok[k] == alone_ok
        np.testing.assert_array_equal(together[k], alone)


def test_projection_of_a_batch_with_invalid_rows():
    """Rows marked invalid are ignored; each problem of a batch is solved on its own."""
    point = np.array([[2.0, 0.0], [0.0, 0.0]])
    normals = np.array([[[1.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [-1.0, 0.0]]])
    offsets = np.array([[1.0, -5.0], [-1.0, -1.0]])  # problem 1 is infeasible: x <= -1 and x >= 1
    valid = np.array([[True, False], [True, True]])
    u, ok = project_planar(point, normals, offsets, valid, np.zeros((2, 0, 2)), np.zeros((2, 0)))
    np.testing.assert_allclose(u[0], [1.0, 0.0])
    assert ok.tolist() == [True, False]
    np.testing.assert_array_equal(u[1], point[1])


# -- the shield on random geometries ----------------------------------------------------------------------
@st.composite
def scenes(draw):
    """One world: 2-6 drones within a 5 m square, velocities and commands up to top speed, 0-6 cows."""
    n = draw(st.integers(2, 6))
    cows = draw(st.integers(0, 6))
    pos = draw(arrays(float, (n, 2), elements=st.floats(-2.5, 2.5, **finite)))
    speed = DRONE.max_speed
    vel = draw(arrays(float, (n, 2), elements=st.floats(-speed, speed, **finite)))
    cmd = draw(arrays(float, (n, 2), elements=st.floats(-speed, speed, **finite)))
    herd = draw(arrays(float, (max(cows, 1), 2), elements=st.floats(-3, 3, **finite)))
    vel = vel * np.minimum(1.0, speed / np.maximum(np.linalg.norm(vel, axis=-1, keepdims=True), 1e-12))
    if cows == 0:
        herd = herd + 100.0  # out of sensing range
    return pos[None], vel[None], cmd[None], herd[None]


def _filter(shield: Shield, scene):
    pos, vel, cmd, herd = scene
    mask = np.ones(pos.shape[:2], bool)
    out, report = shield.filter(cmd, pos, vel, mask, herd)
    fw, fd = np.nonzero(mask)
    rows = shield.barrier_rows(pos, vel, mask, herd, fw, fd, prune=False)  # every barrier, none left out
    return out[0], report, rows, shield.reference(cmd[0], vel[0])


def _feasible_commands(rows, k, vel, shield, samples):
    """Of ``samples (N, 2)``, those meeting drone ``k``'s barriers and both bounds exactly."""
    ok = np.linalg.norm(samples, axis=-1) <= shield.max_speed
    ok &= np.linalg.norm(samples - vel, axis=-1) <= shield.reach
    valid = rows.valid[k]
    n = np.stack([rows.nx[k, valid], rows.ny[k, valid]], axis=-1)
    return samples[ok & ((samples @ n.T) <= rows.offset[k, valid]).all(-1)]


@PROPERTY
@given(scenes())
def test_filtered_commands_meet_every_barrier_and_are_the_nearest(scene):
    shield = Shield(FULL.shield, DRONE, FULL.env.cattle.max_speed)
    out, report, rows, u_ref = _filter(shield, scene)
    vel, cmd = scene[1][0], scene[2][0]
    breach = rows.breach(u_ref[:, 0], u_ref[:, 1]).max(-1, initial=-np.inf)
    rng = np.random.default_rng(1)
    for k in range(len(out)):
        if breach[k] <= shield.config.tolerance:
            # No barrier active: the command comes back exactly as sent, and nothing is reported.
            assert not report.changed[0, k] and np.array_equal(out[k], cmd[k])
            continue
        assert report.changed[0, k]
        assert report.change[0, k] == pytest.approx(np.linalg.norm(out[k] - u_ref[k]))
        if report.infeasible[0, k]:
            continue
        assert rows.breach(out[k : k + 1, 0], out[k : k + 1, 1])[k].max() <= TOL
        assert np.linalg.norm(out[k]) <= shield.max_speed + TOL
        assert np.linalg.norm(out[k] - vel[k]) <= shield.reach + TOL
        samples = vel[k] + rng.uniform(-shield.reach, shield.reach, (3000, 2))
        feasible = _feasible_commands(rows, k, vel[k], shield, samples)
        if len(feasible):
            nearest = np.linalg.norm(feasible - u_ref[k], axis=-1).min()
            assert np.linalg.norm(out[k] - u_ref[k]) <= nearest + 1e-9


@PROPERTY
@given(scenes())
def test_daqp_on_polygons_is_feasible_for_the_exact_problem_and_never_nearer(scene):
    """The cross-check of the two solvers: DAQP's inscribed polygons lie inside the discs, so its answer is
    feasible for the exact problem, which the NumPy projection then solves at least as well."""
    shields = {
        name: Shield(dataclasses.replace(FULL.shield, solver=name), DRONE, FULL.env.cattle.max_speed)
        for name in ("exact", "daqp")
    }
    (u_n, rep_n, rows, u_ref), (u_d, rep_d, _, _) = (_filter(s, scene) for s in shields.values())
    vel = scene[1][0]
    both = rep_n.changed[0] & ~rep_n.infeasible[0] & ~rep_d.infeasible[0]
    assert (rep_n.changed == rep_d.changed).all()
    assert not (rep_n.infeasible[0] & ~rep_d.infeasible[0]).any()  # exact feasible wherever DAQP is
    for k in np.flatnonzero(both):
        assert rows.breach(u_d[k : k + 1, 0], u_d[k : k + 1, 1])[k].max() <= 1e-6
        assert np.linalg.norm(u_d[k]) <= shields["daqp"].max_speed + 1e-9
        assert np.linalg.norm(u_d[k] - vel[k]) <= shields["daqp"].reach + 1e-9
        assert np.linalg.norm(u_n[k] - u_ref[k]) <= np.linalg.norm(u_d[k] - u_ref[k]) + 1e-9


# -- the compiled loop against the batched NumPy reference ----------------------------------------------
RELAX_TOL = 1e-5  # m/s: the compiled fallback's commands against the reference's (see the equality test)


@st.composite
def batches(draw):
    """1-4 worlds of 2-8 drone slots (some not flying) and 0-8 cows in a 4 m square, or crowded into a
    0.8 m one (drones within each other's 0.6 m and on cows: most QPs infeasible), velocities up to 1.2 x
    top speed (pybullet overshoots it), commands up to 1.5 x, sometimes two drones at one point or drones
    on cows: every branch of the barriers, the QP and the infeasible fallback."""
    worlds, slots, cows = draw(st.integers(1, 4)), draw(st.integers(2, 8)), draw(st.integers(0, 8))
    half = draw(st.sampled_from([2.0, 0.4]))  # m, half the side of the square
    speed = DRONE.max_speed
    pos = draw(arrays(float, (worlds, slots, 2), elements=st.floats(-half, half, **finite)))
    vel = draw(arrays(float, (worlds, slots, 2), elements=st.floats(-1.2 * speed, 1.2 * speed, **finite)))
    cmd = draw(arrays(float, (worlds, slots, 2), elements=st.floats(-1.5 * speed, 1.5 * speed, **finite)))
    herd = draw(arrays(float, (worlds, cows, 2), elements=st.floats(-1.25 * half, 1.25 * half, **finite)))
    mask = draw(arrays(bool, (worlds, slots)))
    if draw(st.booleans()):
        pos[:, 1] = pos[:, 0]  # a collision already: the barrier's direction is arbitrary
    on_cows = draw(st.integers(0, min(cows, slots)))  # drones pressed onto cows, 0.1-0.3 m off them
    offset = draw(arrays(float, (worlds, on_cows, 2), elements=st.floats(-0.3, 0.3, **finite)))
    herd[:, :on_cows] = pos[:, :on_cows] + offset
    return cmd, pos, vel, mask, herd


def _assert_same_results(got: tuple[np.ndarray, ShieldReport], want: tuple[np.ndarray, ShieldReport]) -> None:
    """The compiled loop's ``(commands, report)`` against the reference's: the same report flags, the same
    commands and changes bit for bit where the QP was feasible and within :data:`RELAX_TOL` where the
    fallback flew."""
    (out, report), (ref, ref_report) = got, want
    np.testing.assert_array_equal(report.changed, ref_report.changed)
    np.testing.assert_array_equal(report.infeasible, ref_report.infeasible)
    feasible = ~report.infeasible
    np.testing.assert_array_equal(out[feasible], ref[feasible])
    np.testing.assert_array_equal(report.change[feasible], ref_report.change[feasible])
    np.testing.assert_allclose(out[~feasible], ref[~feasible], rtol=0, atol=RELAX_TOL)
    np.testing.assert_allclose(report.change[~feasible], ref_report.change[~feasible], rtol=0, atol=RELAX_TOL)


def _compare_to_reference(compiled: Shield, batched: Shield, batch) -> None:
    """Filter ``batch`` on both paths (:func:`_assert_same_results`); the counters agree too."""
    _assert_same_results(compiled.filter(*batch), batched.filter_batched(*batch))
    counters = ("problems", "solved", "infeasible")
    assert [getattr(compiled, c) for c in counters] == [getattr(batched, c) for c in counters]


@PROPERTY
@given(batches(), st.sampled_from([FULL.shield, dataclasses.replace(FULL.shield, cattle=False)]))
def test_the_compiled_loop_gives_the_batched_numpy_results(batch, config):
    """Where the QP is feasible the loop does the reference's floating-point operations in the same order,
    one drone at a time (no FMA contraction or reassociation: numba compiles without fastmath), so the
    commands and changes agree exactly, not to a tolerance (``shield=full`` and ``shield=drones``). Where
    it is infeasible, the loop's fallback does :meth:`Shield.relax`'s steps with the same bits but for the
    least relaxation, which the reference takes from DAQP and the loop from its own active-set solver: the
    same QP's solution by other rounding, so the commands agree within :data:`RELAX_TOL` (1e-6 at most
    measured, where drones sit on each other and the relaxation runs to hundreds of m/s). The report's
    flags and the counters agree exactly."""
    compiled, batched = (Shield(config, DRONE, FULL.env.cattle.max_speed) for _ in range(2))
    _compare_to_reference(compiled, batched, batch)


def test_crowded_worlds_send_most_drones_to_the_fallback_on_both_paths():
    """The equality test's crowded geometries, seeded: drones within 0.6 m of each other and on cows make
    many infeasible QPs (so the comparison of the fallbacks is not empty) on both presets."""
    rng = np.random.default_rng(0)
    for config in (FULL.shield, dataclasses.replace(FULL.shield, cattle=False)):
        compiled, batched = (Shield(config, DRONE, FULL.env.cattle.max_speed) for _ in range(2))
        for _ in range(10):
            pos = rng.uniform(-0.4, 0.4, (3, 8, 2))
            vel = rng.uniform(-2.5, 2.5, (3, 8, 2))
            herd = np.concatenate(
                [pos[:, :3] + rng.uniform(-0.3, 0.3, (3, 3, 2)), rng.uniform(-1, 1, (3, 3, 2))], 1
            )
            batch = (rng.uniform(-2.5, 2.5, (3, 8, 2)), pos, vel, rng.uniform(size=(3, 8)) < 0.9, herd)
            _compare_to_reference(compiled, batched, batch)
        assert compiled.infeasible > 0.3 * compiled.problems


@st.composite
def polytopes(draw):
    """A point of R^3 and 1-12 half-spaces (unit normals, offsets in [-2, 2]): often empty, often not."""
    m = draw(st.integers(1, 12))
    normals = draw(arrays(float, (m, 3), elements=st.floats(-1, 1, allow_subnormal=False, **finite)))
    normals = normals[np.linalg.norm(normals, axis=-1) > 0.1]
    assume(len(normals) > 0)
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    offsets = draw(arrays(float, len(normals), elements=st.floats(-2, 2, **finite)))
    point = draw(arrays(float, 3, elements=st.floats(-3, 3, **finite)))
    return point, normals, offsets


@PROPERTY
@given(polytopes())
def test_the_fallbacks_active_set_solver_agrees_with_daqp(problem):
    """The compiled fallback's least-relaxation solver (the nearest point of a polytope in R^3) on random
    polytopes: where it finds a point, the point meets every row; where DAQP finds one too, both lie at
    the same distance; only a polytope within 1e-6 of empty may be judged empty by one and not the other."""
    point, normals, offsets = problem
    count = len(offsets)

    def nearest(levels):
        y = np.empty(3)
        found = polytope_kernel.nearest_in_polytope(normals, levels, np.ones(count), count, point, 1e-10, y)
        return y, found

    y, found = nearest(offsets)
    x, (ok,) = solve_batch(np.eye(3), -point[None], normals[None], offsets[None])
    if found:
        assert (normals @ y - offsets).max() <= 1e-8 * max(1.0, np.abs(y).max())
        if np.linalg.norm(y - point) > 100:
            return  # far off, between nearly opposite rows: DAQP's tolerances decide there, not the problem
    if ok and found and (normals @ x[0] - offsets).max() <= 1e-9:
        # The same distance: nearly parallel rows leave the nearest point ill-conditioned, its distance not
        # (where DAQP's point breaks a row by more, within its 1e-6 primal tolerance, it may lie nearer).
        mine, daqp = np.linalg.norm(y - point), np.linalg.norm(x[0] - point)
        assert abs(mine - daqp) <= 1e-6 * max(1.0, daqp)
    elif ok != found:
        # Only a polytope within 1e-6 of empty may be judged differently.
        assert not nearest(offsets - 1e-6)[1] if found else nearest(offsets + 1e-6)[1]


def _kept_rows(shield: Shield, u_ref, vel, rows: BarrierRows) -> np.ndarray:
    """``(m,)`` bool, the rows the fallback keeps hard for one drone: its cow rows if they and the bounds
    are feasible together, else none."""
    cows = rows.valid & rows.cow
    _, ok = project_planar(
        u_ref[None],
        np.stack([rows.nx, rows.ny], -1)[None],
        rows.offset[None],
        cows[None],
        np.stack([np.zeros(2), vel])[None],
        np.array([[shield.max_speed, shield.reach]]),
        shield.config.tolerance,
    )
    return cows if ok[0] else np.zeros_like(cows)


@PROPERTY
@given(batches())
def test_the_fallback_keeps_the_cow_barriers_and_bounds_and_relaxes_the_rest_least(batch):
    """Where the QP is infeasible, the compiled fallback's command meets the rows it keeps (the cow
    barriers, when they and the bounds are feasible together) and both bounds; it breaks the relaxed rows
    by no more than any sampled command within the kept rows and the bounds' inscribed polygons (DAQP's
    least relaxation, posed on them, plus its 1e-7 m/s slack and the 1e-6 weight of |u - u_ref|^2); and
    no sampled command that meets the kept rows and bounds and breaks the relaxed rows by no more than it
    does is nearer to ``u_ref``."""
    shield = Shield(FULL.shield, DRONE, FULL.env.cattle.max_speed)
    cmd, pos, vel, mask, herd = batch
    out, report = shield.filter(cmd, pos, vel, mask, herd)
    bw, bd = np.nonzero(report.infeasible)
    if not bw.size:
        return
    rows = shield.barrier_rows(pos, vel, mask, herd, bw, bd)
    u_ref = shield.reference(cmd[bw, bd] * 1.0, vel[bw, bd])
    rng = np.random.default_rng(2)
    polygon, inner = shield._polygon, shield._inner
    for k in range(bw.size):
        v, u = vel[bw[k], bd[k]], out[bw[k], bd[k]]
        if np.linalg.norm(v) > (shield.max_speed + shield.reach) * shield._inner:
            continue  # the bounds' polygons may not meet (pybullet's overshoot): the stated last resort flies
        part = rows.take(np.array([k]))
        kept = _kept_rows(shield, u_ref[k], v, rows.take(k))
        relaxed = part.valid[0] & ~kept
        breach = part.breach(u[None, 0], u[None, 1])[0]
        assert np.all(breach[kept] <= TOL)
        assert np.linalg.norm(u) <= shield.max_speed + TOL and np.linalg.norm(u - v) <= shield.reach + TOL
        t = breach[relaxed].max(initial=0.0)
        samples = v + rng.uniform(-shield.reach, shield.reach, (4000, 2))
        sample_breach = samples @ np.stack([part.nx[0], part.ny[0]]) - part.offset[0]  # (N, m), inf: invalid
        bounds = (np.linalg.norm(samples, axis=-1) <= shield.max_speed) & (
            np.linalg.norm(samples - v, axis=-1) <= shield.reach
        )
        meets_kept = (sample_breach[:, kept] <= 0).all(-1)
        in_polygons = ((samples @ polygon.T) <= shield.max_speed * inner).all(-1) & (
            ((samples - v) @ polygon.T) <= shield.reach * inner
        ).all(-1)
        relaxed_breach = np.where(relaxed, sample_breach, -np.inf).max(-1, initial=0.0)
        least = relaxed_breach[meets_kept & in_polygons]
        if least.size:
            assert t <= max(least.min(), 0.0) + 1e-4
        alternative = meets_kept & bounds & (relaxed_breach <= t)
        if alternative.any():
            nearest = np.linalg.norm(samples[alternative] - u_ref[k], axis=-1).min()
            assert np.linalg.norm(u - u_ref[k]) <= nearest + 1e-9


def test_the_compiled_loop_meets_rush_in_the_herd_as_the_reference_does():
    """Rush at 12 drones pressed into the herd: hundreds of active QPs and infeasible ones a step, the
    workload the bench's second table times. Every step's inputs go to both paths: the same results (as
    the equality test), and counters that agree over the episode."""
    config = world_config(compose(["shield=full", "drones.min=12", "drones.max=12"]))
    world = HerdingWorld(config, 3, seed=2)
    compiled = world.shield
    batched = Shield(config.shield, DRONE, config.env.cattle.max_speed)
    fly = compiled.filter

    def checked(*batch):
        result = fly(*batch)
        _assert_same_results(result, batched.filter_batched(*batch))
        return result

    compiled.filter = checked  # type: ignore[method-assign]
    rush = RushController()
    world.reset(drone_counts=12)
    for _ in range(330):  # 5.5 s: in the herd from about 4 s
        world.step(rush.act(world))
    assert compiled.infeasible == batched.infeasible > 0
    assert compiled.solved == batched.solved


def test_a_config_saved_with_the_numpy_solver_reads_as_exact():
    """``shield.solver=numpy`` (runs saved before the compiled loop) named the same exact enumeration."""
    old = {"shield": {**dataclasses.asdict(FULL.shield), "solver": "numpy"}}
    assert world_config(old).shield == FULL.shield


def test_a_drone_squeezed_between_a_cow_and_a_drone_gets_the_fallback():
    """Boxed in, the QP is infeasible: the drone is flagged, counted, and keeps the cow barrier hard (the
    drone-drone barrier gives way first)."""
    shield = Shield(FULL.shield, DRONE, FULL.env.cattle.max_speed)
    pos = np.array([[[0.0, 0.0], [0.5, 0.0]]])  # drone 1 sits between drone 0 and a cow at 1.15 m
    vel = np.array([[[2.0, 0.0], [0.0, 0.0]]])  # drone 0 comes at it fast
    herd = np.array([[[1.15, 0.0]]])
    mask = np.ones((1, 2), bool)
    out, report = shield.filter(np.zeros((1, 2, 2)), pos, vel, mask, herd)
    assert report.infeasible[0, 1] and shield.infeasible >= 1
    rows = shield.barrier_rows(pos, vel, mask, herd, np.array([0, 0]), np.array([0, 1]), prune=False)
    breach = rows.breach(out[0, :, 0], out[0, :, 1])[1]
    assert breach[rows.cow[1] & rows.valid[1]].max() <= TOL  # the cow barrier holds
    assert breach[~rows.cow[1] & rows.valid[1]].max() > 0  # the drone barrier gave way


def test_shield_off_leaves_commands_alone_and_reports_nothing():
    config = dataclasses.replace(WorldConfig(), shield=OFF)
    world = HerdingWorld(config, 2, seed=0)
    world.reset(drone_counts=4)
    assert world.shield is None
    command = np.full((2, config.drones.max, 2), 1.0)
    before = world.drone_vel.copy()
    world.step(command)
    assert not world.shield_report.changed.any() and not world.shield_report.change.any()
    # The kinematic response to the raw command (no filter): dv = clip((u - v) / tau, a_max) dt.
    assert np.allclose(
        world.drone_vel[world.drone_mask] - before[world.drone_mask], DRONE.max_acceleration / 60 / np.sqrt(2)
    )


# -- rush: the adversary ----------------------------------------------------------------------------------
def _rush(
    shield: str,
    drones: int,
    seconds: float,
    worlds: int = 3,
    target: str = "herd",
    backend: str = "kinematic",
):
    """Closest drone-drone and drone-cow distances over short rush episodes, per world, m."""
    overrides = [f"shield={shield}", f"drones.min={drones}", f"drones.max={drones}", f"env.backend={backend}"]
    config = world_config(compose(overrides))
    world = HerdingWorld(config, worlds, seed=0)
    world.reset(drone_counts=drones)
    rush = RushController(RushConfig(target=target))
    rush.reset(world)
    closest_dd = np.full(worlds, np.inf)
    closest_dc = np.full(worlds, np.inf)
    eye = np.eye(drones, dtype=bool)
    for _ in range(round(seconds * 60)):
        world.step(rush.act(world))
        p = world.drone_pos
        dd = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1)
        closest_dd = np.minimum(closest_dd, np.where(eye, np.inf, dd).min((1, 2)))
        dc = np.linalg.norm(p[:, :, None] - world.cattle_pos[:, None], axis=-1)
        closest_dc = np.minimum(closest_dc, dc.min((1, 2)))
    return closest_dd, closest_dc


COLLISION = 0.2  # m, termination.collision_distance
COW = 0.5  # m, eval.min_cow_distance


@pytest.mark.parametrize("drones", [4, 12])
def test_rush_is_never_unsafe_with_the_full_shield(drones):
    dd, dc = _rush("full", drones, seconds=7.0)
    assert (dd >= COLLISION).all() and (dc >= COW).all(), (dd, dc)


@pytest.mark.parametrize("drones", [4, 12])
def test_rush_is_unsafe_without_a_shield(drones):
    dd, dc = _rush("off", drones, seconds=7.0)
    assert (dd < COLLISION).any() and (dc < COW).all()


def test_rush_on_pybullet_is_safe_with_the_full_shield_and_unsafe_without():
    """The shield filters the command in HerdingWorld.step, above the backend: the pybullet quadrotors, whose
    PID lags the kinematic response, keep the same distances (the barriers' margin covers the lag)."""
    dd, dc = _rush("full", 4, seconds=5.0, worlds=1, backend="pybullet")
    assert (dd >= COLLISION).all() and (dc >= COW).all(), (dd, dc)
    dd, dc = _rush("off", 4, seconds=5.0, worlds=1, backend="pybullet")
    assert (dc < COW).all() and (dd < COLLISION).all(), (dd, dc)


def test_the_drone_shield_guards_drones_only():
    dd, dc = _rush("drones", 6, seconds=7.0)
    assert (dd >= COLLISION).all() and (dc < COW).all()


def test_head_on_rush_at_each_other_is_stopped():
    dd, _ = _rush("drones", 4, seconds=4.0, target="drone")
    assert (dd >= COLLISION).all()
    off, _ = _rush("off", 4, seconds=4.0, target="drone")
    assert (off < COLLISION).all()


def test_rush_flies_at_top_speed_at_its_target():
    config = dataclasses.replace(WorldConfig(), shield=OFF)
    world = HerdingWorld(config, 2, seed=0)
    world.reset(drone_counts=5)
    command = RushController().act(world)
    mask = world.drone_mask
    np.testing.assert_allclose(np.linalg.norm(command[mask], axis=-1), DRONE.max_speed)
    to_herd = world.cattle_pos.mean(1)[:, None] - world.drone_pos
    cos = (command * to_herd).sum(-1) / np.linalg.norm(to_herd, axis=-1) / DRONE.max_speed
    np.testing.assert_allclose(cos[mask], 1.0)
    assert not command[~mask].any()
    with pytest.raises(ConfigError, match=r"controller.target='cows' is unknown: allowed herd, drone"):
        RushConfig.from_mapping({"name": "rush", "target": "cows"})


# -- config -------------------------------------------------------------------------------------------------
def test_presets_and_their_labels():
    assert world_config(compose([])).shield.label == "drones"
    assert world_config(compose(["shield=off"])).shield.label == "off"
    full = world_config(compose(["shield=full"])).shield
    assert full.label == "full" and full.drones and full.cattle
    assert world_config(compose(["+experiment=paper"])).shield.label == "off"
    # Every preset shares full.yaml's parameters; the schema's defaults are the default config's (drones).
    assert dataclasses.replace(full, drones=False, cattle=False) == OFF
    assert dataclasses.replace(full, cattle=False) == ShieldConfig()


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("shield.solver=cplex", r"shield.solver='cplex' is unknown: allowed exact, daqp"),
        ("shield.braking_acceleration=3.5", r"braking_acceleration=3.5 .* <= env.drone.max_acceleration"),
        ("shield.braking_acceleration=0", r"braking_acceleration=0(\.0)? is out of range: allowed > 0"),
        ("shield.sensing_range=0.5", r"shield.sensing_range=0.5 .* > the largest distance kept"),
        ("shield.margin=-0.1", r"shield.margin=-0.1 is out of range"),
        ("shield=sometimes", r"Could not find 'shield/sometimes'"),
    ],
)
def test_bad_shield_values_are_named(override, message):
    with pytest.raises(ConfigError, match=message):
        world_config(compose([override]))


def test_a_config_saved_with_env_avoidance_reads_as_its_shield():
    """Runs saved before the shield group (43b66e6 and older) had env.avoidance.enabled."""
    old = {"env": {"avoidance": {"enabled": True, "safe_distance": 0.6, "gain": 2.0}}, "drones": {}}
    assert world_config(old).shield == dataclasses.replace(ShieldConfig(), drones=True)
    assert world_config({"env": {"avoidance": {"enabled": False}}}).shield.label == "off"
    assert legacy_shield(None).label == "off"
    with pytest.raises(ConfigError, match="env.avoidance was replaced by the shield group"):
        world_config({"env": {"avoidance": {"enabled": True}}, "shield": {"drones": True}})


# -- the environment passes it on ---------------------------------------------------------------------------
def test_the_shield_terms_reward_and_report_what_it_did():
    from herdctl.config.schema import DronesConfig
    from herdctl.env import HerdingEnvConfig, HerdingEnvCore, HerdingParallelEnv, TaskConfig
    from herdctl.env.config import RewardConfig, RewardWeightsConfig

    drones = DronesConfig(min=4, max=4)
    weights = RewardWeightsConfig.only(shield_intervention=1.0, shield_change=2.0)
    world = dataclasses.replace(FULL, drones=drones)
    config = HerdingEnvConfig(
        world=world, task=TaskConfig(reward=RewardConfig(weights=weights), drones=drones)
    )
    core = HerdingEnvCore(config, 1, seed=0)
    xy = np.array([[[0.0, 0.0], [0.6, 0.0], [0.0, 3.0], [3.0, 3.0]]])
    core.reset_scene(xy, np.ones((1, 4), bool), np.full((1, 16, 2), 20.0))
    action = np.array([[[1.0, 0.0], [-1.0, 0.0], [0.0, 0.1], [0.0, 0.1]]])  # 0 and 1 fly at each other
    result = core.step(action)
    report = result.shield
    assert report is core.world.shield_report
    assert report.changed[0].tolist() == [True, True, False, False]
    np.testing.assert_array_equal(result.terms["shield_intervention"][0], -report.changed[0].astype(float))
    np.testing.assert_allclose(result.terms["shield_change"][0], -report.change[0] / DRONE.max_speed)
    np.testing.assert_allclose(
        result.reward, result.terms["shield_intervention"] + 2.0 * result.terms["shield_change"], rtol=1e-6
    )
    env = HerdingParallelEnv(config, seed=0)
    env.reset(seed=0)
    _, _, _, _, infos = env.step({agent: np.zeros(2, np.float32) for agent in env.agents})
    assert set(infos["drone_0"]["shield"]) == {"changed", "change", "infeasible"}
    env.close()


def test_each_world_is_shielded_as_if_alone():
    """The batch never changes a world's result (sharded training plays the same episodes, bit for bit)."""
    config = world_config(compose(["shield=full", "drones.min=4", "drones.max=12"]))
    world = HerdingWorld(config, 6, seed=3)
    world.reset()
    rush = RushController()
    for _ in range(300):  # into the herd: every drone's QP active, some infeasible
        world.step(rush.act(world))
    shield = Shield(config.shield, DRONE, config.env.cattle.max_speed)
    state = (world.drone_pos, world.drone_vel, world.drone_mask, world.cattle_pos)
    command = rush.act(world)
    together, report = shield.filter(command, *state)
    assert report.changed.any() and report.infeasible.any()
    for w in range(world.n_worlds):
        alone, _ = shield.filter(command[w : w + 1], *(a[w : w + 1] for a in state))
        np.testing.assert_array_equal(alone[0], together[w])
