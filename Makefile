# Two entry points: `make demo` and `make test`. Both build .venv from PyPI first.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
PKGS    := exo_msgs_py ros2_pkgs/exo_core ros2_pkgs/exo_nodes

.PHONY: venv demo test bags clean

venv: $(STAMP)

$(STAMP): requirements.txt requirements-peers.txt $(foreach p,$(PKGS),$(p)/setup.py)
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -r requirements.txt
	$(BIN)/pip install --quiet -r requirements-peers.txt
	$(BIN)/pip install --quiet --no-deps $(foreach p,$(PKGS),-e $(p))
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/exo demo --out out

# Two pytest processes: opensim 4.6 (the OpenSim peers) bundles a CasADi build that cannot
# share a process with the casadi wheel the design study uses (same soname, other symbols).
test: $(STAMP)
	$(BIN)/python -m pytest tests --ignore=tests/design
	$(BIN)/python -m pytest tests/design

bags: $(STAMP)
	$(BIN)/exo simulate-demo-bags --out bags

clean:
	rm -rf $(VENV) out
