# Two commands on a fresh Debian 12 machine:  make case   and   make test
# Both run `setup` first, which installs what is missing and is a no-op afterwards.

PYTHON   := .venv/bin/python
DEB_PKGS := python3-dolfinx python3-gmsh python3-mpi4py python3-petsc4py python3-slepc4py python3-venv openmpi-bin \
            libopenblas0-pthread python3-scipy paraview xvfb
CASE     ?= bending/8-10-16_dragon_skin_10_free
FIDELITY ?= fast
NP       ?= 2
SUDO     := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
# mpirun refuses to run as root unless told; harmless for other users.
export OMPI_ALLOW_RUN_AS_ROOT := 1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM := 1
export OMPI_MCA_rmaps_base_oversubscribe := 1

.PHONY: setup case test test-fast test-mpi test-cases bench compare bending validation cuff leg cases design buckling locking strategies scaling scaling-large pareto presets lint clean

setup: .venv/.setup-done

.venv/.setup-done: pyproject.toml constraints.txt
	@dpkg -s $(DEB_PKGS) >/dev/null 2>&1 || { \
	  echo "installing Debian packages: $(DEB_PKGS)"; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $(DEB_PKGS); }
	@[ -x $(PYTHON) ] || /usr/bin/python3 -m venv --system-site-packages .venv
	$(PYTHON) -m pip install -q --upgrade -c constraints.txt -e ".[dev]"
	@$(PYTHON) -c "import dolfinx, numpy; assert numpy.__version__.startswith('1.24'), numpy.__version__"
	@touch $@

case: setup
	$(PYTHON) -m fem run cases/$(CASE).toml --fidelity $(FIDELITY)

# Two pytest workers share the two cores; the tests that start mpirun themselves run after them,
# one at a time (two of them at once would put four ranks on two cores), and so do the "serial"
# ones (the ParaView render under Xvfb, which fails to open its display under load).
test: setup
	$(PYTHON) -m pytest -q -n 2 --dist worksteal --durations=25 -m "not mpi and not serial" tests
	$(PYTHON) -m pytest -q --durations=10 -m "mpi or serial" tests

test-fast: setup
	$(PYTHON) -m pytest -q -m "not slow and not mpi" tests

test-mpi: setup
	$(PYTHON) -m pytest -q -m mpi tests

# Every shipped case unchanged at its cheapest fidelity against tests/case_records.toml (~30 min),
# and the hexahedra's convergence test (~4 min).
test-cases: setup
	SPA_ALL_CASES=1 $(PYTHON) -m pytest -q tests/test_cases.py tests/test_hexahedra.py

bench: setup
	$(PYTHON) -m fem.bench --np $(NP)
	$(PYTHON) -m fem.bench_jit --np $(NP)
	$(PYTHON) -m analytic.bench
	$(PYTHON) -m studies.bench_bending --np $(NP)

compare: setup
	$(PYTHON) -m analytic.compare

# All bending results (6 free-bending and 6 block-force scenes) and the summary; then the
# analytic comparison, which reads them.
bending: setup
	$(PYTHON) -m studies.bending --fidelity $(FIDELITY) --np $(NP)
	$(PYTHON) -m analytic.compare

# The validation protocol of docs/validation.md on the experiment's inputs: predict per material
# source, calibrate one stress scale per silicone on the 8-10-16 p180 and predict the rest, the
# beam models beside the FEM, the stated inputs one at a time.  results/validation/ (about 56
# fast runs, NP scenes at a time on one rank each).
validation: setup
	$(PYTHON) -m studies.validation --fidelity $(FIDELITY) --workers $(NP)

# The compression-cuff study: cycles of one chamber and of the six-chamber cuff (Models A, B)
# for the three Yeoh silicones, reduced-vs-full, volume control, leg contact; then the two layer
# assumptions (top-layer thickness 0.5-2 mm, the base fabric tension-only or not): results/cuff/layers.*
cuff: setup
	$(PYTHON) -m studies.cuff --np $(NP)
	$(PYTHON) -m studies.cuff_layers --workers $(NP)
	$(PYTHON) -m studies.leg --np $(NP)

# The cuff wrapped on a leg: the skin's pressure under one chamber, and under Model B's six
# inflated in sequence and Model A's together (results/cuff/leg_summary.json, leg_*.png;
# docs/cuff.md; about 35 min on 2 cores).  Part of make cuff.
leg: setup
	$(PYTHON) -m studies.leg --np $(NP)

# The fiber-wall placement sweep (studies/specs/fiber_wall.toml; 84 fast runs, NP at a time):
# results/design/summary.json, front.png, analytic_vs_fem.png; docs/design.md.
design: setup
	$(PYTHON) -m studies.design --workers $(NP)

# Lateral buckling under block force, the six configurations: the bifurcation by the half model's
# antisymmetric tangent eigenvalues (results/buckling/summary.json); --full continues past it on
# the full model seeded with that mode (python -m studies.buckling --full [--only LABEL]).
buckling: setup
	$(PYTHON) -m studies.buckling --workers $(NP)

# What kappa/mu (1e2, 1e3, 1e4) does to P2 and to the mixed P2/P1: the tube against its radial
# solution, the actuator's p180: results/locking/ and results/locking_mixed/ (about 26 min).
locking: setup
	$(PYTHON) -m studies.sweep studies/specs/locking.toml --workers $(NP)
	$(PYTHON) -m studies.sweep studies/specs/locking_mixed.toml --workers $(NP)

# What each solution strategy (arc length, volume control, the viscous regularization, the
# eigenvalue monitor) costs against plain load stepping on the same scene, one invocation:
# results/strategies/summary.json, summary.md (about 15 min; docs/stability.md).
strategies: setup
	$(PYTHON) -m studies.strategies

# The linear solvers against problem size and ranks (MUMPS and GAMG; tube, actuator, cuff chamber),
# the crossover, memory per DOF and the projections to a converged cuff and a 1e7-DOF actuator:
# results/scaling/ (about 8 min; docs/cluster.md).  Then which physics keeps GAMG from converging on
# the actuator and the cuff (fibers, kappa/mu, the coarse space): gamg_diagnosis.md (about 4 min).
# Then BDDC on those tangents against subdomains and mesh size, and against MUMPS to 2e5 DOFs, and both
# solvers' memory against ranks (the fits linear = "auto" projects with): bddc.md (about 9 min).
scaling: setup
	$(PYTHON) -m studies.scaling --np $(NP)
	$(PYTHON) -m studies.gamg_diagnosis --np $(NP)
	$(PYTHON) -m studies.bddc_study

# Not in `scaling`: BDDC and MUMPS on the thin-layer tangents beyond 2e5 DOFs, as large as 24 GiB holds
# (the actuator to 3.7e5, the cuff chamber to 8.7e5 DOFs), and where their time fits cross: bddc_large.md
# (about 15 min, 19 GiB at the largest row; docs/cluster.md).
scaling-large: setup
	$(PYTHON) -m studies.bddc_study --large
	$(PYTHON) -m studies.scaling --project-only

# The speed-accuracy trade per scene family: a converged reference (three nested refinements through
# the thin layers, Richardson) and a ladder of fidelities against it, wall time and error:
# results/pareto/<family>.json, <family>.png, summary.md (docs/fidelity.md); then the block force's
# error by parts of the grid, whose three levels show no order: bending_block_parts.json, .md.
pareto: setup
	$(PYTHON) -m studies.pareto --np $(NP)
	$(PYTHON) -m studies.term_orders --np $(NP) --family bending_block

# The bending scenes' fast preset (the graded grid and the solver now) against the fast before it
# (its ungraded grid and solver), on all twelve bending cases in one invocation:
# results/pareto/bending_presets.md (about 26 min; docs/fidelity.md).
presets: setup
	$(PYTHON) -m studies.presets --np $(NP)

# Every shipped case unchanged at its cheapest fidelity, one key number each: results/cases/.
cases: setup
	$(PYTHON) -m studies.cases --workers $(NP)

lint: setup
	$(PYTHON) -m ruff check .

clean:
	rm -rf results/*/ results/*.json .pytest_cache
