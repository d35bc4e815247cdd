# The README's two commands: `make demo` (set up, run the main job) and `make test` (set up, run the tests).
# Needs only Python 3.10+, pip and make. Everything goes into $(VENV).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

# DDS stays on loopback, in a domain of its own, in every process that starts ROS from here.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_LOCALHOST_ONLY := 1
export ROS_DOMAIN_ID ?= 57
export AMENT_PREFIX_PATH := $(abspath $(VENV))

.PHONY: setup demo test bench clean

setup: $(STAMP)

$(STAMP): setup.py setup.cfg package.xml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[ros,test,plot]'
	touch $@

demo: $(STAMP)
	$(BIN)/excavator demo

test: $(STAMP)
	$(BIN)/python -m pytest -q test

bench: $(STAMP)
	$(BIN)/excavator bench

clean:
	rm -rf $(VENV) build install log *.egg-info
