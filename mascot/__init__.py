"""mascot: design, simulate, verify and benchmark distributed adaptive consensus controllers for
networks of uncertain nonlinear strict-feedback agents.

The central algorithm is Wang, Wang, Ding & Ji, "Distributed Consensus of Nonlinear Multi-Agent
Systems With Mismatched Uncertainties and Unknown High-Frequency Gains": each agent hears only
its neighbours' outputs, builds a reference output (eq. (2)) and tracks it by adaptive
backstepping with Nussbaum gains (eqs. (3)-(9)), for any order ``m``.

Data flow: graph -> agents -> reference generator -> controller design -> closed loop ->
integrate -> metrics -> plots.
"""

import jax as _jax

from . import _xla

_xla.configure()
_jax.config.update("jax_enable_x64", True)

from ._agent import AbstractDisturbance as AbstractDisturbance
from ._agent import AbstractRegressor as AbstractRegressor
from ._agent import Agent as Agent
from ._agent import FunctionDisturbance as FunctionDisturbance
from ._agent import FunctionRegressor as FunctionRegressor
from ._agent import Sinusoid as Sinusoid
from ._cases import PAPER_CASES as PAPER_CASES
from ._cases import paper_case_spec as paper_case_spec
from ._cases import paper_scenario as paper_scenario
from ._design._backstepping import BacksteppingDesign as BacksteppingDesign
from ._design._backstepping import ControlSignals as ControlSignals
from ._design._backstepping import control as control
from ._design._layout import StateLayout as StateLayout
from ._ensemble import EnsembleResult as EnsembleResult
from ._ensemble import simulate_ensemble as simulate_ensemble
from ._epsilon import AbstractEpsilon as AbstractEpsilon
from ._epsilon import ExponentialDecay as ExponentialDecay
from ._epsilon import RationalDecay as RationalDecay
from ._errors import DesignError as DesignError
from ._errors import DivergenceError as DivergenceError
from ._errors import MascotError as MascotError
from ._errors import ModelError as ModelError
from ._errors import ScenarioError as ScenarioError
from ._errors import TopologyError as TopologyError
from ._graph import Topology as Topology
from ._graph_generators import complete as complete
from ._graph_generators import path as path
from ._graph_generators import random_spanning_digraph as random_spanning_digraph
from ._graph_generators import ring as ring
from ._graph_generators import star as star
from ._io import read_results as read_results
from ._io import write_results as write_results
from ._library import example2_agent as example2_agent
from ._library import norrbin_parameters as norrbin_parameters
from ._library import norrbin_vessel as norrbin_vessel
from ._library import third_order_agent as third_order_agent
from ._metrics import metrics as metrics
from ._metrics import settling_time as settling_time
from ._network import ClosedLoop as ClosedLoop
from ._network import Network as Network
from ._nussbaum import AbstractNussbaum as AbstractNussbaum
from ._nussbaum import ExponentialCosine as ExponentialCosine
from ._nussbaum import SquaredCosine as SquaredCosine
from ._nussbaum import SquaredSine as SquaredSine
from ._plot import figures_for as figures_for
from ._plot import plot_controls as plot_controls
from ._plot import plot_ensemble_spread as plot_ensemble_spread
from ._plot import plot_nussbaum as plot_nussbaum
from ._plot import plot_spread as plot_spread
from ._plot import plot_states as plot_states
from ._plot import plot_states_grid as plot_states_grid
from ._plot import plot_topology as plot_topology
from ._reference import ReferenceGenerator as ReferenceGenerator
from ._reference import binomial_lambda as binomial_lambda
from ._reference import check_lambda as check_lambda
from ._reference import lambda_roots as lambda_roots
from ._result import SimulationResult as SimulationResult
from ._scenario._check import CheckReport as CheckReport
from ._scenario._check import check_scenario as check_scenario
from ._scenario._members import scenario_members as scenario_members
from ._scenario._models import ExpressionDisturbance as ExpressionDisturbance
from ._scenario._models import ExpressionEpsilon as ExpressionEpsilon
from ._scenario._models import ExpressionRegressor as ExpressionRegressor
from ._scenario._models import expression_agent as expression_agent
from ._scenario._scenario import Scenario as Scenario
from ._scenario._spec import load_scenario as load_scenario
from ._scenario._spec import scenario_from_dict as scenario_from_dict
from ._scenario._spec import scenario_from_text as scenario_from_text
from ._scenario._spec import spec_to_toml as spec_to_toml
from ._scenario._templates import example_names as example_names
from ._scenario._templates import example_text as example_text
from ._simulate import simulate as simulate
from ._solver._base import AbstractSolver as AbstractSolver
from ._solver._multirate import Multirate as Multirate
from ._solver._rosenbrock import RosenbrockW as RosenbrockW
from ._solver._switch import AutoSwitch as AutoSwitch
from ._version import __version__ as __version__
