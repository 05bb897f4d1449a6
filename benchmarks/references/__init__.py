"""Independent references of mascot's closed loop, written from the paper's equations.

Nothing here imports mascot: the test suite checks mascot's controller and closed loop against
these functions, and the benchmarks integrate them with SciPy and diffrax as a user without
mascot would. Modules, in data-flow order:

- `agents`: the example agents (gains, `theta`, regressors, disturbances), the plant, eq. (1),
  and the Nussbaum function `N(k) = k^2 cos k`;
- `m2`: the controller of order 2 by hand, general and known-first-gain designs;
- `symbolic`: the general design for any order, derived with SymPy;
- `network`: a network's numbers (`Problem`) and its right-hand side in NumPy or `jax.numpy`;
- `paper`: the paper's three cases from its numbers alone, and a SciPy run of each.

Conventions: `epsilon(t) = scale exp(-rate t)`; `s_i = sum_j a_ij x_{j,1}` enters only through
the reference generator's last equation `xi_m' = gamma s - sum_q lambda_q xi_q`; a root agent's
`xi' = 0`, and step 1 uses the generator's `xi_1'`.
"""
