# The two commands of the README:
#   make demo   set up (.venv, pinned packages, muc_msgs, muc_ros) and run the main job
#   make test   run the test suite (unit + graph tiers) in that venv
#   make test-unit   the unit tier only (no processes, no DDS): the quick check while editing
VENV ?= .venv
PY := $(VENV)/bin/python
# test processes (pytest-xdist): graph tests spend much of their time waiting on DDS and cameras
# running in real time, so two workers keep both cores of a 2-core machine busy; TEST_JOBS=0 runs serially
TEST_JOBS ?= 2
PYTEST := $(PY) -m pytest -n $(TEST_JOBS) --dist worksteal

.PHONY: demo setup test test-unit test-slow bench clean

demo: setup
	$(VENV)/bin/muc-ros demo

setup:
	bash scripts/setup.sh --with-landmarks

test:
	@test -x $(PY) || { echo "no $(VENV): run 'make demo' (or 'make setup') first" >&2; exit 2; }
	$(PYTEST)

test-unit:
	@test -x $(PY) || { echo "no $(VENV): run 'make demo' (or 'make setup') first" >&2; exit 2; }
	$(PYTEST) -m "not slow and not graph"

test-slow:
	$(PY) -m pytest -m slow

bench:
	$(VENV)/bin/muc-ros bench

clean:
	rm -rf build muc_demo
