"""mascot: design, simulate, verify and benchmark distributed adaptive consensus controllers for
networks of uncertain nonlinear strict-feedback agents.

The central algorithm is Wang, Wang, Ding & Ji, "Distributed Consensus of Nonlinear Multi-Agent
Systems With Mismatched Uncertainties and Unknown High-Frequency Gains": each agent hears only
its neighbours' outputs, builds a reference output (eq. (2)) and tracks it by adaptive
backstepping with Nussbaum gains (eqs. (3)-(11)), for any order `m`. docs/algorithm.md maps each
equation to the code (`mascot docs algorithm` prints it).

The public names, in data-flow order:

- graph: `Topology`;
- agents: `Agent`, `AbstractRegressor`, `FunctionRegressor`, `AbstractDisturbance`,
    `FunctionDisturbance`, `Sinusoid`; the paper's agents `example2_agent`, `norrbin_vessel`,
    `norrbin_parameters`, `third_order_agent`;
- reference generator (eq. (2)): `ReferenceGenerator`, `binomial_lambda`, `check_lambda`,
    `lambda_roots`;
- controller design (eqs. (3)-(11)): `BacksteppingDesign`, `AbstractNussbaum`, `SquaredCosine`,
    `SquaredSine`, `ExponentialCosine`, `AbstractEpsilon`, `ExponentialDecay`, `RationalDecay`;
- closed loop: `Network`;
- practical conditions of a run: `SampledControl`, `Channel`, `Actuator`;
- integration: `AbstractSolver`, `RosenbrockW`, `AutoSwitch`, `Multirate`, `simulate`,
    `SimulationResult`, `simulate_ensemble`, `EnsembleResult`;
- metrics: `metrics`, `Metrics`, `settling_time`;
- figures and output folders: `plot_states`, `plot_states_grid`, `plot_spread`,
    `plot_controls`, `plot_nussbaum`, `plot_topology`, `plot_ensemble_spread`, `figures_for`,
    `write_results`, `read_results`;
- scenario files (docs/scenario.md, `mascot docs scenario`): `Scenario`, `load_scenario`,
    `scenario_from_dict`, `scenario_from_text`, `check_scenario`, `CheckReport`,
    `scenario_members`, `ExpressionRegressor`, `ExpressionDisturbance`, `ExpressionEpsilon`,
    `expression_agent`, `register_agent_kind`, `register_agent_template`;
- comparing runs side by side (docs/compare.md, `mascot docs compare`): `compare`, `Comparison`;
- sweeps over scenario keys on Dask distributed (docs/sweep.md): `sweep`;
- the paper's cases: `PAPER_CASES`, `paper_scenario`, `paper_case_spec`;
- errors: `MascotError` and its subclasses `TopologyError`, `ModelError`, `DesignError`,
    `ScenarioError`, `DivergenceError`;
- `__version__`.
"""

from . import _runtime

_runtime.configure()

from ._agent import AbstractDisturbance as AbstractDisturbance
from ._agent import AbstractRegressor as AbstractRegressor
from ._agent import Agent as Agent
from ._agent import FunctionDisturbance as FunctionDisturbance
from ._agent import FunctionRegressor as FunctionRegressor
from ._agent import Sinusoid as Sinusoid
from ._cases import PAPER_CASES as PAPER_CASES
from ._cases import paper_case_spec as paper_case_spec
from ._cases import paper_scenario as paper_scenario
from ._compare import Comparison as Comparison
from ._compare import compare as compare
from ._design._constants import BacksteppingDesign as BacksteppingDesign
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
from ._figures import figures_for as figures_for
from ._graph import Topology as Topology
from ._io import read_results as read_results
from ._io import write_results as write_results
from ._library import example2_agent as example2_agent
from ._library import norrbin_parameters as norrbin_parameters
from ._library import norrbin_vessel as norrbin_vessel
from ._library import third_order_agent as third_order_agent
from ._metrics import Metrics as Metrics
from ._metrics import metrics as metrics
from ._metrics import settling_time as settling_time
from ._network import Network as Network
from ._nussbaum import AbstractNussbaum as AbstractNussbaum
from ._nussbaum import ExponentialCosine as ExponentialCosine
from ._nussbaum import SquaredCosine as SquaredCosine
from ._nussbaum import SquaredSine as SquaredSine
from ._plot import plot_controls as plot_controls
from ._plot import plot_ensemble_spread as plot_ensemble_spread
from ._plot import plot_nussbaum as plot_nussbaum
from ._plot import plot_spread as plot_spread
from ._plot import plot_states as plot_states
from ._plot import plot_states_grid as plot_states_grid
from ._plot_topology import plot_topology as plot_topology
from ._practice._options import Actuator as Actuator
from ._practice._options import Channel as Channel
from ._practice._options import SampledControl as SampledControl
from ._reference import ReferenceGenerator as ReferenceGenerator
from ._reference import binomial_lambda as binomial_lambda
from ._reference import check_lambda as check_lambda
from ._reference import lambda_roots as lambda_roots
from ._result import SimulationResult as SimulationResult
from ._scenario._agents_table import register_agent_kind as register_agent_kind
from ._scenario._check import CheckReport as CheckReport
from ._scenario._check import check_scenario as check_scenario
from ._scenario._expression_models import ExpressionDisturbance as ExpressionDisturbance
from ._scenario._expression_models import ExpressionEpsilon as ExpressionEpsilon
from ._scenario._expression_models import ExpressionRegressor as ExpressionRegressor
from ._scenario._load import load_scenario as load_scenario
from ._scenario._load import scenario_from_dict as scenario_from_dict
from ._scenario._load import scenario_from_text as scenario_from_text
from ._scenario._members import scenario_members as scenario_members
from ._scenario._models import expression_agent as expression_agent
from ._scenario._scenario import Scenario as Scenario
from ._scenario._templates import register_agent_template as register_agent_template
from ._simulate import simulate as simulate
from ._solver._base import AbstractSolver as AbstractSolver
from ._solver._multirate import Multirate as Multirate
from ._solver._rosenbrock import RosenbrockW as RosenbrockW
from ._solver._switch import AutoSwitch as AutoSwitch
from ._sweep import sweep as sweep
from ._version import __version__ as __version__
