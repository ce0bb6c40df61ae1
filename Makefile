# The two commands of the README: `make demo` and `make test`. Each sets up what it needs
# (Debian packages, a venv on Debian's python3 that sees FreeCAD, the package in editable mode)
# and is quick when that is already done.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
APT_PACKAGES := freecad-python3 freecad-common libusb-1.0-0 libgomp1 xvfb xauth
STAMP := $(VENV)/.installed

.PHONY: setup install demo test bench clean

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

# Link this checkout into FreeCAD's user Mod folder: the GUI and freecadcmd then find the
# workbench, and Init.py puts this .venv's packages (numpy, scipy, open3d, ...) on their path.
FREECAD_MOD := $(HOME)/.local/share/FreeCAD/Mod
install: setup
	@mkdir -p $(FREECAD_MOD)
	@ln -sfn $(CURDIR) $(FREECAD_MOD)/Remanu
	@echo "Remanu workbench linked: $(FREECAD_MOD)/Remanu -> $(CURDIR)"
	@# FreeCAD itself must import the workbench and every dependency (Init.py adds the .venv):
	@freecadcmd -c "import numpy, scipy, open3d, shapely, trimesh, plyfile, matplotlib, Part, Path, Points, Mesh; \
	import RemanuWorkbench.gui.objects, RemanuWorkbench.gui.importer; print('REMANU_IMPORT_OK')" 2>&1 \
	  | grep -q REMANU_IMPORT_OK \
	  || { echo "FreeCAD cannot import the Remanu workbench or its dependencies:"; \
	       freecadcmd -c "import RemanuWorkbench.gui.objects" 2>&1 | tail -5; exit 1; }
	@echo "FreeCAD imports the workbench and its dependencies"
	@# CAM (0.20) finds posts only in the macro folder, its DefaultFilePath or PathScripts/post:
	@macro=$$(freecadcmd -c "import FreeCAD; print('REMANU_MACRO=' + FreeCAD.ParamGet('User parameter:BaseApp/Preferences/Macro').GetString('MacroPath', FreeCAD.getUserMacroDir(True)))" 2>&1 \
	  | sed -n 's/^REMANU_MACRO=//p'); \
	  [ -n "$$macro" ] || { echo "cannot find FreeCAD's macro folder"; exit 1; }; \
	  mkdir -p "$$macro" && ln -sfn $(CURDIR)/RemanuWorkbench/gui/remanu_krl_post.py "$${macro%/}/remanu_krl_post.py" \
	  && echo "KRL post for CAM's post menu linked: $${macro%/}/remanu_krl_post.py"

demo: setup
	$(VENV)/bin/remanu demo --out remanu-demo

test: install
	$(PY) -m pytest -q tests

bench: setup
	$(PY) benches/bench_demo.py

clean:
	rm -rf $(VENV) remanu-demo *.egg-info
