# Fresh machine: `make demo` (set up + run the main job) and `make test` (set up + run the tests).
PYTHON ?= python3.11
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export PYTHONUNBUFFERED := 1

.PHONY: venv install test demo bench clean

$(VENV)/.deps: requirements.txt requirements-test.txt
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -r requirements.txt -r requirements-test.txt
	touch $@

venv: $(VENV)/.deps

# Plain (non-editable) install: gives the complete ament layout under $(VENV) (see README).
install: venv
	$(PIP) install -q --no-deps --no-build-isolation --force-reinstall .

test: install
	$(PY) -m pytest -q tests

demo: install
	$(VENV)/bin/skill_critic_demo

clean:
	rm -rf build install log runs *.egg-info
