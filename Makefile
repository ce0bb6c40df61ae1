# The two commands of the README: `make demo` and `make test`. Each sets up what it needs
# (Debian packages, a venv on Debian's python3 that sees FreeCAD, the package in editable mode)
# and is quick when that is already done.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
APT_PACKAGES := freecad-python3 freecad-common libusb-1.0-0 libgomp1 xvfb xauth
STAMP := $(VENV)/.installed

.PHONY: setup install freecad1 demo test bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	fi
	@[ -x $(PY) ] || /usr/bin/python3 -m venv --system-site-packages $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	@touch $(STAMP)

# Link this checkout into FreeCAD's user Mod folder (FreeCAD names it: ~/.local/share/FreeCAD/Mod for
# 0.20 and 1.0, .../FreeCAD/v1-1/Mod for 1.1): the GUI and freecadcmd then find the workbench, and
# Init.py puts this checkout's venv for FreeCAD's Python (numpy, scipy, open3d, ...) on their path.
FREECADCMD := freecadcmd
install: setup
	@userdata=$$($(FREECADCMD) -c "import FreeCAD; print('REMANU_USERDATA=' + FreeCAD.getUserAppDataDir())" 2>&1 \
	  | sed -n 's/^REMANU_USERDATA=//p'); \
	  [ -n "$$userdata" ] || { echo "cannot ask $(FREECADCMD) for its user data folder"; exit 1; }; \
	  mkdir -p "$${userdata%/}/Mod" && ln -sfn $(CURDIR) "$${userdata%/}/Mod/Remanu" \
	  && echo "Remanu workbench linked: $${userdata%/}/Mod/Remanu -> $(CURDIR)"
	@# FreeCAD itself must import the workbench and every dependency (Init.py adds the venv):
	@$(FREECADCMD) -c "import numpy, scipy, open3d, shapely, trimesh, plyfile, matplotlib, fcl, lark, Part, Path, Points, Mesh; \
	import RemanuWorkbench.gui.objects, RemanuWorkbench.gui.importer; print('REMANU_IMPORT_OK')" 2>&1 \
	  | grep -q REMANU_IMPORT_OK \
	  || { echo "FreeCAD cannot import the Remanu workbench or its dependencies:"; \
	       $(FREECADCMD) -c "import RemanuWorkbench.gui.objects" 2>&1 | tail -5; exit 1; }
	@echo "FreeCAD imports the workbench and its dependencies"
	@# CAM finds posts in its macro folder (besides its DefaultFilePath and its own post folder):
	@macro=$$($(FREECADCMD) -c "import FreeCAD; print('REMANU_MACRO=' + FreeCAD.ParamGet('User parameter:BaseApp/Preferences/Macro').GetString('MacroPath', FreeCAD.getUserMacroDir(True)))" 2>&1 \
	  | sed -n 's/^REMANU_MACRO=//p'); \
	  [ -n "$$macro" ] || { echo "cannot find FreeCAD's macro folder"; exit 1; }; \
	  mkdir -p "$$macro" && ln -sfn $(CURDIR)/RemanuWorkbench/gui/remanu_krl_post.py "$${macro%/}/remanu_krl_post.py" \
	  && echo "KRL post for CAM's post menu linked: $${macro%/}/remanu_krl_post.py"

# FreeCAD 1.0 beside the machine's 0.20: a Debian 13 root (tests/freecad1/root.sh, kept in .freecad1/,
# reused), with the workbench installed inside it by this Makefile's own install target.
FREECAD1 := tests/freecad1/root.sh
freecad1:
	@$(FREECAD1) build
	@$(FREECAD1) run make -s -C $(CURDIR) install VENV=.venv-freecad1

demo: setup
	$(VENV)/bin/remanu demo --out remanu-demo

# The suite in two streams on the machine's cores: the tests in the FreeCAD 1.0 root (marked freecad1;
# their time is the root's FreeCAD processes), after building the root, beside all the others.
FREECAD1_LOG := .freecad1/tests.log
test: install
	@mkdir -p .freecad1; \
	( $(MAKE) -s freecad1 && $(PY) -m pytest -q -p no:cacheprovider -m freecad1 tests ) > $(FREECAD1_LOG) 2>&1 & root=$$!; \
	$(PY) -m pytest -q -m "not freecad1" tests; others=$$?; \
	wait $$root; in_root=$$?; \
	echo "--- FreeCAD 1.0 root (make freecad1, then pytest -m freecad1), from $(FREECAD1_LOG):"; \
	grep -v "WARNING: Location\|^ *$$" $(FREECAD1_LOG) | tail -60; \
	echo "--- exit status: the others $$others, in the FreeCAD 1.0 root $$in_root"; \
	exit $$(( others != 0 || in_root != 0 ))

bench: setup
	$(PY) benches/bench_demo.py

clean:
	rm -rf $(VENV) .venv-freecad1 remanu-demo *.egg-info
	@echo "the FreeCAD 1.0 root stays in .freecad1 (remove it by hand: rm -rf .freecad1)"
