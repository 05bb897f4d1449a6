"""Shared helpers of the test suite."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import mascot
from mascot._design._backstepping import AgentConstants, ControlSignals, control
from mascot._design._layout import StateLayout
from mascot._groups import _agent_field
from mascot._simulate import initial_values


def sine_ring_network() -> mascot.Network:
    """Three first-order agents ``x' = g_i u + theta_i sin(x)`` with gains of both signs on a
    ring: a small closed loop that runs in a few hundred steps."""
    reg = mascot.FunctionRegressor([lambda x: jnp.sin(x[:1])], dim=1)
    agents = [mascot.Agent(reg, gains=[(-1.0) ** i], theta=[0.4 * i]) for i in range(1, 4)]
    return mascot.Network(
        mascot.Topology.ring(3),
        agents,
        mascot.BacksteppingDesign(2.0, 0.5, 1.0),
        mascot.ReferenceGenerator([1.0]),
    )


def pack_state(layout: StateLayout, x, xi, k, zeta, theta_hat) -> jnp.ndarray:
    """One agent's flat closed-loop state ``w`` from named parts (``k`` of the adaptive steps
    only, ``theta_hat`` a list with one vector per adaptive step)."""
    w = np.zeros(layout.size)
    w[layout.x], w[layout.xi], w[layout.k], w[layout.zeta] = x, xi, k, zeta
    for l, th in zip(layout.unknown_steps, theta_hat, strict=True):
        w[layout.theta(l)] = th
    return jnp.asarray(w)


def constants(m, c, mu, rho, lam, gamma, is_root, g=None) -> AgentConstants:
    """One agent's `AgentConstants`, each per-step value broadcast to `m` steps; `g` the true
    gains (the known-gain baseline only)."""
    f = lambda v: jnp.broadcast_to(jnp.asarray(v, float), (m,))  # noqa: E731
    return AgentConstants(
        c=f(c),
        mu=f(mu),
        rho=f(rho),
        lam=f(lam),
        gamma=jnp.asarray(float(gamma)),
        is_root=jnp.asarray(float(is_root)),
        g=None if g is None else f(g),
    )


def mascot_control(
    design, regressor, *, x, xi, k, theta_hat, zeta, t, s, c, mu, rho, lam, gamma, is_root=False
) -> ControlSignals:
    """mascot's controller for one agent at one instant, from named inputs."""
    m = regressor.order
    layout = design.layout(m, regressor.dim)
    w = pack_state(layout, x, xi, k, zeta, theta_hat)
    const = constants(m, c, mu, rho, lam, gamma, is_root)
    return control(
        design, layout, regressor, const, w, jnp.asarray(float(t)), jnp.asarray(float(s))
    )


def random_state(rng: np.random.Generator, m: int, p: int, known: int = 0, scale: float = 1.0):
    """Random named inputs of one agent's controller."""
    return {
        "x": rng.normal(scale=scale, size=m),
        "xi": rng.normal(scale=scale, size=m),
        "k": rng.normal(scale=2.0, size=m - known),
        "theta_hat": [rng.normal(size=(l - 1 - known) + p) for l in range(known + 1, m + 1)],
        "zeta": rng.uniform(0.0, 1.0, size=m),
        "t": float(rng.uniform(0.0, 40.0)),
        "s": float(rng.normal(scale=2.0)),
    }


# -- scenario files -----------------------------------------------------------------------------

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
BAD_SCENARIOS = ROOT / "tests" / "bad_scenarios"


def scenario_document(name: str, **changes) -> dict:
    """The parsed document of the shipped scenario ``name`` with top-level keys replaced."""
    import tomllib

    data = tomllib.loads((SCENARIOS / f"{name}.toml").read_text(encoding="utf-8"))
    data.update(changes)
    return data


def run_cli(argv: list[str], capsys) -> tuple[int, str, str]:
    """``mascot ARGV`` in this process: (exit code, stdout, stderr)."""
    from mascot._cli import main

    capsys.readouterr()
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def example2_closed_loop(n: int = 12, seed: int = 3):
    """The closed loop of ``n`` random Example-2 agents (the scale benchmark's networks) and
    its initial state."""
    spec = mascot._cases.random_example2_spec(n, t1=1.0, seed=seed)
    sc = mascot.scenario_from_dict(spec, source="<test>")
    _, _, closed, y0 = initial_values(sc.network, np.asarray(sc.x0))
    return closed, (jnp.asarray(y0[0]),)


def plain_field(closed, t, y):
    """The closed-loop field of a one-group network as one ``vmap`` of the agents' own
    function: no rewrite of its sines and cosines, no pieces."""
    (g,), s = closed.groups, closed.inputs(t, y)
    fn = jax.vmap(lambda a, c, w, s_: _agent_field(closed.design, g.layout, a, c, w, t, s_))
    dw, u = fn(g.agents, g.const, y[0], s[0])
    return (dw,), (u,)
