# Set-up and entry points. `make demo` and `make test` are the README's two commands.
PY := .venv/bin/python
# The ROS 2 distribution of the PyPI wheels: kilted (the default) or jazzy (LTS). .venv holds one
# at a time: `make venv ROS_DISTRO=jazzy` rebuilds it for Jazzy, and later make commands without
# ROS_DISTRO on their command line keep what .venv was built for (an environment variable
# ROS_DISTRO, set by a sourced ROS 2 install, is not read).
DISTROS := kilted jazzy
ifneq ($(origin ROS_DISTRO),command line)
ROS_DISTRO := $(or $(shell cat .venv/.ros_distro 2>/dev/null),kilted)
endif
ifeq ($(filter $(ROS_DISTRO),$(DISTROS)),)
$(error ROS_DISTRO=$(ROS_DISTRO) is not supported; allowed: $(DISTROS))
endif
CONSTRAINTS := $(if $(filter jazzy,$(ROS_DISTRO)),constraints-jazzy.txt,constraints.txt)
VENV_STAMP := .venv/.stamp-$(ROS_DISTRO)
COLCON_STAMP := ros2_ws/install/.stamp-$(ROS_DISTRO)
ROS_SRC := $(shell find ros2_ws/src -name '*.py' -o -name 'package.xml' -o -name 'setup.cfg')

.PHONY: venv demo test test-ros lint bench clean ros2cli browser

venv: $(VENV_STAMP) $(COLCON_STAMP)

$(VENV_STAMP): requirements.txt requirements-$(ROS_DISTRO).txt $(CONSTRAINTS) \
		ros2_ws/src/uav_wet/setup.py ros2_ws/src/uav_wet_ros/setup.py
	@if [ -d .venv ] && [ "$$(cat .venv/.ros_distro 2>/dev/null || echo kilted)" != $(ROS_DISTRO) ]; then \
	    echo "make venv: .venv is for another ROS 2 distribution; rebuilding it for $(ROS_DISTRO)"; \
	    rm -rf .venv .ros2cli ros2_ws/build ros2_ws/install ros2_ws/log; fi
	python3 -m venv .venv
	.venv/bin/pip install --quiet --disable-pip-version-check -r requirements.txt \
	    -r requirements-$(ROS_DISTRO).txt -c $(CONSTRAINTS)
	.venv/bin/pip install --quiet --disable-pip-version-check --no-deps \
	    -e ros2_ws/src/uav_wet -e ros2_ws/src/uav_wet_ros
	echo $(ROS_DISTRO) > .venv/.ros_distro
	touch $@

# colcon builds the ament_python packages (executables land in install/<pkg>/lib/<pkg>/).
$(COLCON_STAMP): $(VENV_STAMP) $(ROS_SRC)
	cd ros2_ws && ../.venv/bin/colcon build --symlink-install \
	    --event-handlers console_direct- > ../.venv/colcon.log 2>&1 \
	    || (cat ../.venv/colcon.log; exit 1)
	touch $@

demo: venv
	$(PY) -m uav_wet.cli demo --out demo_out

test: venv
	$(PY) -m ruff check .
	$(PY) -m pytest -q

# The ROS 2 tests alone (markers ros and ros_cli): what CI runs on the second distribution.
test-ros: venv
	$(PY) -m pytest -q -m ros

# The upstream ros2 CLI and launch system (not on PyPI) over .venv, for the ros_cli tests and for
# `ros2 run|launch|topic|param ...` by hand: `make ros2cli`, then `. .ros2cli/env.sh`. A ROS 2
# install has its own `ros2`; ROS2CLI_SRC is the folder of the shipped upstream sources.
ROS2CLI_SRC ?= ../shared/tools/ros2cli
ros2cli: venv
	$(ROS2CLI_SRC)/build.sh .ros2cli .

lint: venv
	$(PY) -m ruff check .

bench: venv
	$(PY) -m uav_wet.cli bench sim --json

clean:
	rm -rf .venv .ros2cli ros2_ws/build ros2_ws/install ros2_ws/log demo_out

# Debian's Chromium for the browser tests of the live view (playwright drives it; it downloads no
# browser). Without it those tests skip and say why. Needs root (or sudo) and Debian's packages.
browser:
	@if [ -x /usr/bin/chromium ]; then echo "chromium: $$(/usr/bin/chromium --version 2>/dev/null)"; else \
	    SUDO=$$([ "$$(id -u)" = 0 ] || echo sudo); \
	    $$SUDO apt-get install -y -qq --no-install-recommends chromium >/dev/null 2>&1 || \
	    ($$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq --no-install-recommends chromium); fi
