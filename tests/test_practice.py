"""Sampled-data control, the channel and the actuator (`mascot.SampledControl`,
`mascot.Channel`, `mascot.Actuator`), checked against hand computations: the zero-order hold
and the Euler controller by a hand-written discrete recursion, the arrival schedule, the
convergence order in the sampling period, the saturation and rate bounds."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mascot
from mascot._practice._field import PracticalLoop
from mascot._simulate import initial_values

TIGHT = mascot.AutoSwitch(mascot.RosenbrockW(rtol=1e-10, atol=1e-12))


@pytest.fixture(scope="module")
def star():
    return mascot.load_scenario("scenarios/leader_star.toml")


def _run(sc, t1, ts=None, solver=TIGHT, **kw):
    return mascot.simulate(sc.network, t1, sc.x0, xi0=sc.xi0, ts=ts, solver=solver, **kw)


def test_a_neutral_actuator_gives_the_ideal_trajectories(star):
    ts = np.linspace(0.0, 2.0, 21)
    ideal = _run(star, 2.0, ts, solver=None)
    neutral = _run(star, 2.0, ts, solver=None, actuator=mascot.Actuator())
    np.testing.assert_allclose(neutral.x, ideal.x, rtol=0, atol=1e-12)
    assert neutral.stats["steps"] == ideal.stats["steps"]


@pytest.mark.parametrize("discretisation", ["hold", "euler"])
def test_sampled_control_converges_to_the_continuous_loop_at_first_order(star, discretisation):
    ts = np.linspace(0.0, 2.0, 11)
    ideal = _run(star, 2.0, ts)
    periods = np.array([0.005, 0.0025, 0.00125, 0.000625])
    errors = []
    for h in periods:
        r = _run(star, 2.0, ts, control=mascot.SampledControl(float(h), discretisation))
        errors.append(np.max(np.abs(r.x - ideal.x)))
    slope = np.polyfit(np.log(periods), np.log(errors), 1)[0]
    assert 0.9 < slope < 1.1, (errors, slope)
    assert errors[-1] < 2e-2


def _one_leader_one_follower(g=(1.0, -0.8)):
    reg = mascot.FunctionRegressor([lambda x: 0.0 * x[:1]], dim=1)
    agents = [mascot.Agent(reg, gains=[gi], theta=[0.0]) for gi in g]
    design = mascot.BacksteppingDesign(2.0, 0.5, 1.0)
    return mascot.Network(
        mascot.Topology.from_edges([[1, 2]]), agents, design, mascot.ReferenceGenerator([1.5])
    )


def test_the_euler_controller_is_the_hand_written_recursion():
    """x' = g u, no uncertainty: between samples the plant moves exactly by h g u_k, and the
    controller's states take forward-Euler steps of eqs. (2)-(6) with the sampled values."""
    net = _one_leader_one_follower()
    h, steps = 0.01, 100
    x0 = np.array([[0.7], [-0.4]])
    ts = h * np.arange(steps + 1)
    r = mascot.simulate(
        net, ts[-1], x0, ts=ts, solver=TIGHT, control=mascot.SampledControl(h, "euler")
    )
    gamma, g = r.gammas, np.array([1.0, -0.8])
    lam, c, mu = 1.5, 2.0, 0.5
    x = x0[:, 0].copy()
    xi = np.array([gamma[0], x0[1, 0]])  # the root's xi is its constant
    k = np.zeros(2)
    zeta = np.zeros(2)
    expect = [x.copy()]
    for step in range(steps):
        t = step * h
        s = np.array([0.0, x[0]])  # agent 2 hears agent 1 (a_21 = 1)
        xi_dot = np.array([0.0, gamma[1] * s[1] - lam * xi[1]])
        z = x - xi
        robust = np.tanh(z / np.exp(-0.05 * t))
        v = c * z + zeta * robust - xi_dot
        u = k**2 * np.cos(k) * v
        xi, k, zeta = xi + h * xi_dot, k + h * v * z, zeta + h * mu * z * robust
        x = x + h * g * u
        expect.append(x.copy())
    np.testing.assert_allclose(r.x[:, :, 0], np.array(expect), rtol=1e-9, atol=1e-11)


def test_the_command_is_held_between_samples_and_changes_only_at_them(star):
    h = 0.02
    ts = np.linspace(0.0, 1.0, 201)  # four output times per sample
    r = _run(star, 1.0, ts, control=mascot.SampledControl(h))
    u_c = r.to_xarray()["u_c"].values
    sample = np.floor(ts / h + 1e-9).astype(int)
    for k in np.unique(sample):
        inside = u_c[sample == k]
        assert np.all(inside == inside[0]), f"u_c changed inside sample {k}"
    changes = np.flatnonzero(np.any(np.diff(u_c, axis=0) != 0, axis=1))
    assert set(sample[changes + 1]) <= set(range(1, 51))
    assert changes.size >= 40  # the hold is not vacuous: the command moves at the samples


def _channel_field(channel, seed=0):
    net = _one_leader_one_follower()
    net = mascot.Network(
        mascot.Topology.from_edges([[1, 2], [1, 3], [2, 3]]),
        [net.agents[0], net.agents[1], net.agents[1]],
        net.design,
        net.reference,
    )
    _, _, closed, y0 = initial_values(net, np.array([[0.3], [0.1], [-0.2]]))
    field = PracticalLoop(net, closed, channel=channel, seed=seed)
    y = field.initial_state(tuple(np.asarray(a) for a in y0))
    return net, field, y


def _drive(field, y, signal, t_end):
    """Jump the channel at each of its events up to `t_end` with the outputs `signal(t)`; the
    held values per edge after each event."""
    ev = jax.device_put(field.initial_events(0.0, y))
    jump = jax.jit(lambda t, y, ev: field.jump(t, y, ev))
    nxt = jax.jit(lambda ev: field.next_event(ev))
    times, held = [], []
    t = float(nxt(ev))
    while t <= t_end:
        w = np.asarray(y[0]).copy()
        w[:, 0] = signal(t)
        _, ev = jump(jnp.asarray(t), (jnp.asarray(w),), ev)
        times.append(t)
        held.append(np.asarray(ev.received))
        t = float(nxt(ev))
    return np.array(times), np.array(held), ev


def _signal(t):
    return np.array([np.sin(3 * t), 1 + t, np.cos(t)])


def test_the_held_values_follow_the_hand_computed_arrival_schedule():
    period, delay = 0.1, 0.25
    channel = mascot.Channel(period, delay=delay, edge_delays=[[2, 3, 0.05]], quantum=0.01)
    net, field, y = _channel_field(channel)
    senders = np.asarray(net.topology.senders)
    receivers = np.asarray(net.topology.receivers)
    delays = np.where((senders == 1) & (receivers == 2), 0.05, delay)
    times, held, _ = _drive(field, y, _signal, 1.0)
    y0 = np.array([0.3, 0.1, -0.2])
    for t, values in zip(times, held, strict=True):
        for e, (j, d) in enumerate(zip(senders, delays, strict=True)):
            # the last message k with k P + d <= t (a message at a sampling instant is read)
            k = np.floor((t - d) / period + 1e-9)
            want = y0[j] if k < 0 else np.round(_signal(k * period)[j] / 0.01) * 0.01
            assert values[e] == pytest.approx(want, abs=1e-12), (t, e)
    # every send instant and every arrival instant is an event, and nothing else is
    expected = sorted(
        {round(k * period, 9) for k in range(11)}
        | {
            round(k * period + d, 9)
            for d in set(delays)
            for k in range(11)
            if k * period + d <= 1.0
        }
    )
    np.testing.assert_allclose(times, expected, atol=1e-12)


def test_lost_messages_leave_the_held_value_and_are_drawn_from_the_seed():
    channel = mascot.Channel(0.01, delay=0.02, loss=0.3)
    _, field, y = _channel_field(channel, seed=7)
    times, held, ev = _drive(field, y, _signal, 3.0)
    delivered, lost = np.asarray(ev.delivered), np.asarray(ev.lost)
    arrived = np.asarray(ev.arrive)
    np.testing.assert_array_equal(delivered + lost, arrived)
    rate = lost.sum() / arrived.sum()
    n = arrived.sum()
    assert abs(rate - 0.3) < 4 * np.sqrt(0.3 * 0.7 / n), rate
    # a value only ever changes to a newly sent one: between changes it is held
    assert np.all(np.sum(np.diff(held, axis=0) != 0, axis=0) <= delivered)
    again = _drive(*_channel_field(channel, seed=7)[1:], _signal, 3.0)[2]
    np.testing.assert_array_equal(np.asarray(again.lost), lost)
    other = _drive(*_channel_field(channel, seed=8)[1:], _signal, 3.0)[2]
    assert not np.array_equal(np.asarray(other.lost), lost)


def test_a_noisy_channel_adds_gaussian_noise_at_the_receiver():
    channel = mascot.Channel(0.01, noise=0.1)
    _, field, y = _channel_field(channel)
    times, held, _ = _drive(field, y, lambda t: np.zeros(3), 20.0)
    noise = held[1:].ravel()
    assert abs(np.mean(noise)) < 4 * 0.1 / np.sqrt(noise.size)
    assert np.std(noise) == pytest.approx(0.1, rel=0.05)


def test_the_limit_holds_at_every_step_and_the_servo_rate_on_the_grid(star):
    limit, rate = 2.0, 4.0
    r = _run(
        star,
        3.0,
        np.linspace(0, 3, 601),
        solver=None,
        control=mascot.SampledControl(0.01),
        actuator=mascot.Actuator(limit=limit, rate=rate, time_constant=0.05),
    )
    assert r.complete, r.message
    assert np.all(r.peak_u <= limit)  # over every accepted step
    ds = r.to_xarray()
    u, u_c = ds["u"].values, ds["u_c"].values
    assert np.max(np.abs(u_c)) > limit  # the limit is active
    du = np.abs(np.diff(u, axis=0)) / np.diff(r.ts)[:, None]
    assert np.max(du) <= rate * (1 + 1e-6)
    assert np.max(du) > 0.9 * rate  # and so is the rate limit
    m = mascot.metrics(r)
    assert max(m.saturation_time) > 0


def test_a_clipping_actuator_bounds_every_step(star):
    r = _run(star, 3.0, solver=None, actuator=mascot.Actuator(limit=1.5), throw=False)
    assert np.all(r.peak_u <= 1.5)
    assert np.isclose(np.max(r.peak_u), 1.5)


def test_energy_is_the_integral_of_u_squared(star):
    r = _run(star, 2.0, np.linspace(0, 2, 4001), control=mascot.SampledControl(0.02))
    u = r.to_xarray()["u"].values
    # u is piecewise constant with jumps at the samples: the left Riemann sum on a grid that
    # contains every sample is exact up to the grid's own jumps at the samples
    dt = np.diff(r.ts)
    riemann = np.sum(u[:-1] ** 2 * dt[:, None], axis=0)
    np.testing.assert_allclose(r.energy, riemann, rtol=1e-9)


def test_messages_are_counted():
    sc = mascot.load_scenario("scenarios/leader_star.toml")
    r = mascot.simulate(
        sc.network,
        2.0,
        sc.x0,
        xi0=sc.xi0,
        channel=mascot.Channel(0.05, delay=0.12, loss=0.2),
        seed=3,
    )
    msg = mascot.metrics(r).messages
    sends = 41  # t = 0, 0.05, ..., 2.0
    assert msg["sent"] == sends * sc.network.topology.num_edges
    assert msg["sent"] == msg["lost"] + msg["delivered"] + msg["in_flight"]
    # in flight at the end: the messages sent after 2.0 - 0.12
    assert msg["in_flight"] == 3 * sc.network.topology.num_edges
    assert msg["sent_per_agent"][0] == sends * 5
    assert msg["values_per_second_per_agent"][0] == pytest.approx(sends * 5 / 2.0)


def test_runs_are_reproducible_from_the_seed(star):
    kw = dict(
        channel=mascot.Channel(0.02, delay=0.02, loss=0.1, noise=0.01),
        control=mascot.SampledControl(0.01, noise=0.01),
    )
    a = _run(star, 1.0, solver=None, seed=5, **kw)
    b = _run(star, 1.0, solver=None, seed=5, **kw)
    c = _run(star, 1.0, solver=None, seed=6, **kw)
    assert all(np.array_equal(p, q) for p, q in zip(a.states, b.states, strict=True))
    assert not np.array_equal(a.x, c.x)


def test_bad_options_are_refused_in_one_line(star):
    with pytest.raises(mascot.MascotError, match="Multirate does not run control"):
        _run(star, 1.0, solver=mascot.Multirate(), control=mascot.SampledControl(0.01))
    with pytest.raises(mascot.MascotError, match="control must be a mascot.SampledControl"):
        _run(star, 1.0, control=0.01)
    with pytest.raises(mascot.MascotError, match="edge_delays\\[0\\]: 3 -> 2 is not an edge"):
        _run(star, 1.0, channel=mascot.Channel(0.01, edge_delays=[[3, 2, 0.1]]))
    with pytest.raises(mascot.MascotError, match="seed must be an integer in"):
        _run(star, 1.0, channel=mascot.Channel(0.01), seed=-1)
    with pytest.raises(mascot.MascotError, match="period: must be > 0"):
        mascot.SampledControl(0.0)
    with pytest.raises(mascot.MascotError, match="loss: must be in \\[0, 1\\)"):
        mascot.Channel(0.01, loss=1.0)
    with pytest.raises(mascot.MascotError, match="period: missing: delays, losses"):
        mascot.Channel(delay=0.02)
    with pytest.raises(mascot.MascotError, match="rate: needs time_constant"):
        mascot.Actuator(rate=1.0)


def test_an_ensemble_member_is_the_single_run_with_its_seed(star):
    rng = np.random.default_rng(0)
    x0s = np.stack([star.x0 + 0.2 * rng.normal(size=star.x0.shape) for _ in range(3)])
    kw = dict(
        control=mascot.SampledControl(0.01),
        channel=mascot.Channel(0.02, delay=0.03, loss=0.1, noise=1e-3),
        actuator=mascot.Actuator(limit=3.0),
    )
    ens = mascot.simulate_ensemble(star.network, 1.0, x0s, xi0=x0s, seed=[5, 6, 7], **kw)
    assert "u_c" in ens.to_xarray()
    for b, member in enumerate(ens.members):
        single = mascot.simulate(star.network, 1.0, x0s[b], xi0=x0s[b], seed=5 + b, **kw)
        assert member.stats["steps"] == single.stats["steps"]
        np.testing.assert_allclose(member.x, single.x, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(member.events.lost, single.events.lost)
    with pytest.raises(mascot.MascotError, match="seed must be an integer or 3 integers"):
        mascot.simulate_ensemble(star.network, 1.0, x0s, seed=[1, 2], **kw)


def test_a_sweep_point_runs_under_its_tables():
    """A sweep's task runs its points with their scenario's tables: a point without members
    is the `mascot run` of its scenario."""
    import tomllib
    from pathlib import Path

    from mascot._sweep._task import run_task

    doc = tomllib.loads(Path("scenarios/leader_star.toml").read_text())
    doc["t1"] = 1.0
    doc["channel"] = {"period": 0.02, "delay": 0.04, "loss": 0.2}
    doc["control"] = {"period": 0.01}
    out = run_task([0], [doc], members=None, seed=0, metrics=("final_spread",), source="s")
    (point,) = out["points"]
    assert point["failed"] is None, point
    sc = mascot.scenario_from_dict(doc)
    run = sc.simulate()
    assert point["final_spread"] == [pytest.approx(mascot.metrics(run).final_spread, rel=1e-12)]


def test_the_controls_figure_shows_the_command_dashed(star):
    r = _run(star, 0.5, solver=None, actuator=mascot.Actuator(limit=1.5))
    ds = r.to_xarray()
    fig = mascot.plot_controls(ds)
    top = fig.axes[0]
    dashed = [line for line in top.get_lines() if line.get_label() == "_commanded"]
    assert len(dashed) == star.network.n
    np.testing.assert_array_equal(dashed[0].get_ydata(), ds["u_c"].sel(agent=1).values)
    # on the applied input's scale: the axes are those of the figure without the command
    plain = mascot.plot_controls(ds.drop_vars("u_c"))
    assert top.get_ylim() == plain.axes[0].get_ylim()
    assert float(np.max(np.abs(ds["u_c"].values))) > max(abs(v) for v in top.get_ylim())


def test_the_ode_state_count_includes_the_held_values():
    from mascot._scenario._output_table import ode_states

    sc = mascot.load_scenario("scenarios/example2_network.toml")
    _, _, closed, y0 = initial_values(sc.network, sc.x0, xi0=sc.xi0)
    field = PracticalLoop(sc.network, closed, control=sc.control, channel=sc.channel)
    states = field.initial_state(tuple(np.asarray(a) for a in y0))
    dims = np.array([a.dim for a in sc.network.agents])
    counted = ode_states(sc.network.m, dims, sc.network.design, sc.control, sc.channel, None)
    assert counted == sum(a.size for a in states) == 5 * (11 + 4)


@pytest.mark.parametrize("discretisation", ["hold", "euler"])
def test_anti_windup_stops_the_adaptation_while_the_command_exceeds_the_limit(star, discretisation):
    """With a sampled controller the command is held, so the condition is constant over each
    sample: k, zeta and theta_hat do not move over a sample whose command exceeds the limit
    (`hold`), or do not take the Euler step of a sample whose command exceeds it (`euler`),
    while the reference generator goes on."""
    h, limit = 0.02, 1.0
    ts = np.linspace(0.0, 1.0, 201)  # four output times per sample
    kw = dict(control=mascot.SampledControl(h, discretisation))
    r = _run(star, 1.0, ts, actuator=mascot.Actuator(limit=limit, anti_windup=True), **kw)
    ds = r.to_xarray()
    k, u_c, xi = ds["k"].values[:, :, 0], ds["u_c"].values, ds["xi"].values[:, :, 0]
    sample = np.floor(ts / h + 1e-9).astype(int)
    over = np.abs(u_c) > limit
    frozen = moved = 0
    for j in np.unique(sample)[:-1]:
        rows = np.flatnonzero(sample == j)
        nxt = np.flatnonzero(sample == j + 1)[0]
        for i in range(1, star.network.n):  # the followers (the leader's xi is constant)
            # hold: the command held over [t_j, t_j+1); euler: the step taken at t_j+1
            if over[rows[0] if discretisation == "hold" else nxt, i]:
                assert k[nxt, i] == k[rows[0], i], (j, i)  # the adaptation stopped
                frozen += 1
                moved += xi[nxt, i] != xi[rows[0], i]
    assert frozen > 5 and moved == frozen  # the hold is not vacuous; xi goes on
    plain = _run(star, 1.0, ts, actuator=mascot.Actuator(limit=limit), **kw)
    assert not np.array_equal(plain.x, r.x)
    with pytest.raises(mascot.MascotError, match="anti_windup: needs limit"):
        mascot.Actuator(anti_windup=True)
