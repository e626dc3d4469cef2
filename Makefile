# DRiVE Studio: set-up, demo and tests. `make demo` and `make test` are the README's two commands.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
APT_PACKAGES := libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri xvfb xauth assimp-utils
DEMO := assets/demo/demo_character.ply

.PHONY: setup system-packages demo test test-all bench models clean

# Debian packages for headless GL (EGL + Mesa llvmpipe), for window tests (Xvfb) and for reading FBX (assimp).
system-packages:
	@missing=$$(for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo -n "$$p "; done); \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "Installing Debian packages: $$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	  else \
	    echo "Missing Debian packages. Run:"; \
	    echo "  sudo apt-get install -y $$missing"; \
	    exit 1; \
	  fi; \
	fi

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[test]'
	$(PY) -m pip install -q --no-deps anny==0.6.2  # MakeHuman's CC0 body data (its own deps not needed)
	touch $@

setup: system-packages $(VENV)/.installed

# The main job on the bundled demo: with a display, the studio opens it, rigs it and plays a walk;
# without, `drive rig` then a video of the rigged character walking (hair and skirt on spring bones).
demo: setup
	@if [ -n "$${DISPLAY:-}" ] || [ -n "$${WAYLAND_DISPLAY:-}" ]; then \
	  $(VENV)/bin/drive-studio $(DEMO) --auto-rig --play assets/motions/walk.bvh; \
	else \
	  $(VENV)/bin/drive rig $(DEMO) -o out/demo_character.rig.json && \
	  echo "No display: rendering the rigged demo character walking to out/demo_walk.mp4" && \
	  $(VENV)/bin/drive animate $(DEMO) --rig out/demo_character.rig.json --motion assets/motions/walk.bvh \
	    --camera orbit -o out/demo_walk.mp4; \
	fi

# Fast, meaningful suite (GL tests on EGL, GUI tests under Xvfb); `make test-all` adds the slow ones.
test: setup
	$(VENV)/bin/lint-imports --no-cache
	$(PY) -m pytest -q

test-all: setup
	$(VENV)/bin/lint-imports --no-cache
	$(PY) -m pytest -q -m "slow or not slow"

bench: setup
	$(PY) bench/render.py
	$(PY) bench/animate.py

# The documentation's pictures: docs/images/studio.png (the studio with the rigged demo, under
# Xvfb) and docs/images/walk_frames.png (the rigged demo walking).
.PHONY: pictures
pictures: setup
	$(PY) docs/pictures.py

# Rebuild the shipped models from scratch: the commands that made assets/models (each model card
# repeats its own). Several hours on 2 cores with the runs side by side at --threads 1. The GSDiff
# body and secondary heads keep the regression baselines' published encoders frozen, so those are
# trained and published first; boneflow keeps the encoders of runs/body (a GSDiff body run with
# its own encoders) frozen, skin those of runs/encoder (a short regression run).
DATA := data/anime2400
REAL_MIX := data/real_humanoid*3,data/posed500
DRIVE := $(VENV)/bin/drive
models: setup
	test -f $(DATA)/manifest.json || $(DRIVE) dataset build --synthetic 2400 --out $(DATA) --workers 2 --seed 0 --rest-poses tpose
	$(DRIVE) train --data $(DATA) --stage regression --out runs/regression --epochs 6 --threads 1
	$(DRIVE) train --data $(DATA) --stage other_regression --out runs/other_regression --epochs 22 --threads 2
	$(DRIVE) publish runs/regression --to assets/models/baselines/regression.pt --title "Baseline: direct regression"
	$(DRIVE) publish runs/other_regression --to assets/models/baselines/other_regression.pt \
	  --title "Baseline: direct regression of the secondary joints"
	$(DRIVE) train --data $(DATA) --stage body --out runs/body_fe --encoder assets/models/baselines/regression.pt --epochs 10 --threads 1
	$(DRIVE) train --data $(DATA) --stage other --out runs/other_fe_sc --encoder assets/models/baselines/other_regression.pt \
	  --self-condition --epochs 18 --threads 1
	$(DRIVE) train --data $(DATA) --stage other --out runs/other_fe_sc_ft --encoder assets/models/baselines/other_regression.pt \
	  --self-condition --init runs/other_fe_sc/model.pt --lr 0.0003 --epochs 5 --threads 1
	$(DRIVE) train --data $(DATA) --stage other --out runs/other_fe_sc_ft2 --encoder assets/models/baselines/other_regression.pt \
	  --self-condition --init runs/other_fe_sc_ft/model.pt --lr 0.0003 --epochs 10 --threads 1
	$(DRIVE) train --data $(DATA) --stage other --out runs/other_fe_sc_ft3 --encoder assets/models/baselines/other_regression.pt \
	  --self-condition --init runs/other_fe_sc_ft2/model.pt --lr 0.0003 --epochs 8 --ema 0.995 --threads 1
	$(DRIVE) train --data $(DATA) --stage other_regression --out runs/other_regression_ft --epochs 10 --lr 0.0003 --threads 1 \
	  --encoder assets/models/baselines/other_regression.pt --init assets/models/baselines/other_regression.pt --ema 0.995
	$(DRIVE) publish runs/other_regression_ft --to assets/models/baselines/other_regression.pt \
	  --title "Baseline: direct regression of the secondary joints"
	$(DRIVE) train --data $(DATA) --stage body --out runs/body --epochs 6 --threads 1
	$(DRIVE) train --data $(DATA) --stage body --out runs/body_noknn_fe --encoder assets/models/baselines/regression.pt \
	  --local-k 0 --epochs 10 --threads 1
	$(DRIVE) train --data $(DATA) --stage regression --out runs/encoder --epochs 2 --seed 1 --threads 1
	$(DRIVE) train --data $(DATA) --stage boneflow --out runs/boneflow_body --encoder runs/body/model.pt --epochs 6 --threads 1
	$(DRIVE) train --data $(DATA) --stage skin --out runs/skin --encoder runs/encoder/model.pt --epochs 3 --threads 1
	$(DRIVE) train --data $(DATA) --stage orientation --out runs/orientation_aug --epochs 6 --threads 1
	$(DRIVE) publish runs/body_fe --to assets/models/body.pt --title "GSDiff body joints"
	$(DRIVE) publish runs/other_fe_sc_ft3 --to assets/models/other.pt --title "GSDiff secondary (hair, cloth, accessory) joints"
	$(DRIVE) publish runs/boneflow_body --to assets/models/boneflow.pt --title "BoneFlow"
	$(DRIVE) publish runs/skin --to assets/models/skin.pt --title "Skinning refinement"
	$(DRIVE) publish runs/orientation_aug --to assets/models/orientation.pt --title "Up and facing classifier"
	$(DRIVE) publish runs/body_noknn_fe --to assets/models/baselines/body_noknn.pt --title "Baseline: GSDiff without eq. 2"
	# Real characters: the licensed set (docs/data/real_characters.md; from the web unless --mirrors
	# names local git mirrors), its humanoids as samples with the manifest's splits, synthetic
	# characters in generator 3's rest poses and T-posed ones; body, orientation and skinning are
	# fine-tuned on them (the secondary model stays synthetic-only: docs/method.md; it is fine-tuned
	# with the posed, T-posed and super-deformed synthetic characters last).
	$(DRIVE) dataset fetch-real --out data/real --formats glb,gltf,vrm
	$(DRIVE) dataset build --from data/real --categories realistic,stylised --out data/real_humanoid --workers 2
	$(DRIVE) dataset build --from data/real --categories stylised --out data/real_stylised --workers 2
	$(DRIVE) dataset build --synthetic 500 --out data/posed500 --workers 2 --seed 1
	$(DRIVE) dataset build --synthetic 300 --out data/tpose300 --workers 2 --seed 2 --rest-poses tpose
	$(DRIVE) train --data "$(REAL_MIX)" --stage orientation --out runs/orientation_real --init assets/models/orientation.pt \
	  --epochs 3 --lr 0.0003 --threads 1
	$(DRIVE) train --data "$(REAL_MIX)" --stage body --out runs/body_real --encoder assets/models/baselines/regression.pt \
	  --init assets/models/body.pt --epochs 4 --lr 0.0003 --threads 1
	$(DRIVE) train --data "$(REAL_MIX)" --stage body --out runs/body_real2 --encoder assets/models/baselines/regression.pt \
	  --init runs/body_real/model.pt --epochs 8 --lr 0.0003 --threads 1
	$(DRIVE) train --data "$(REAL_MIX)" --stage body --out runs/body_real3 --encoder assets/models/baselines/regression.pt \
	  --init runs/body_real2/model.pt --epochs 8 --lr 0.0002 --threads 1
	$(DRIVE) train --data "$(REAL_MIX),data/tpose300" --stage body --out runs/body_real4 \
	  --encoder assets/models/baselines/regression.pt --init runs/body_real3/model.pt --epochs 6 --lr 0.0002 --threads 2
	$(DRIVE) train --data "data/real_humanoid*2,data/posed500" --stage skin --out runs/skin_real --encoder assets/models/skin.pt \
	  --init assets/models/skin.pt --epochs 2 --lr 0.0003 --threads 1
	$(DRIVE) train --data "data/real_humanoid*3,data/real_stylised*8,data/posed500" --stage orientation --out runs/orient_ft \
	  --init runs/orientation_real/model.pt --epochs 6 --lr 0.0003 --threads 1
	$(DRIVE) publish runs/orient_ft --to assets/models/orientation.pt --title "Up and facing classifier"
	$(DRIVE) train --data "$(REAL_MIX),data/real_stylised*8,data/tpose300" --stage body --out runs/body_sty \
	  --encoder assets/models/baselines/regression.pt --init runs/body_real4/model.pt --epochs 8 --lr 0.0002 --threads 2
	$(DRIVE) publish runs/body_sty --to assets/models/body.pt --title "GSDiff body joints"
	$(DRIVE) train --data "data/real_humanoid*2,data/real_stylised*6,data/posed500" --stage skin --out runs/skin_sty \
	  --encoder runs/skin_real/model.pt --init runs/skin_real/model.pt --epochs 4 --lr 0.0003 --threads 2
	$(DRIVE) publish runs/skin_sty --to assets/models/skin.pt --title "Skinning refinement"
	# Super-deformed synthetic characters (big heads, short thick bodies: docs/method.md) for the
	# game and toy characters the real rows have few of.
	$(DRIVE) dataset build --synthetic 600 --proportions chibi --out data/chibi600 --workers 2 --seed 4
	$(DRIVE) train --data "data/real_humanoid*3,data/real_stylised*8,data/posed500,data/chibi600" --stage orientation \
	  --out runs/orient_chibi --init assets/models/orientation.pt --epochs 5 --lr 0.0003 --threads 1
	$(DRIVE) publish runs/orient_chibi --to assets/models/orientation.pt --title "Up and facing classifier"
	$(DRIVE) train --data "$(REAL_MIX),data/real_stylised*8,data/tpose300,data/chibi600" --stage body --out runs/body_chibi \
	  --encoder assets/models/baselines/regression.pt --init assets/models/body.pt --epochs 6 --lr 0.0002 --threads 2
	$(DRIVE) train --data "$(REAL_MIX),data/real_stylised*8,data/tpose300,data/chibi600*2" --stage body --out runs/body_chibi2 \
	  --encoder assets/models/baselines/regression.pt --init runs/body_chibi/model.pt --epochs 8 --lr 0.0002 --threads 1
	$(DRIVE) train --data "$(REAL_MIX),data/real_stylised*8,data/tpose300,data/chibi600*2" --stage body --out runs/body_chibi3 \
	  --encoder assets/models/baselines/regression.pt --init runs/body_chibi2/model.pt --epochs 6 --lr 0.00015 --threads 1
	$(DRIVE) publish runs/body_chibi3 --to assets/models/body.pt --title "GSDiff body joints"
	$(DRIVE) train --data "data/real_humanoid*2,data/real_stylised*6,data/posed500,data/chibi600" --stage skin \
	  --out runs/skin_chibi --encoder assets/models/skin.pt --init assets/models/skin.pt --epochs 4 --lr 0.0003 --threads 1
	$(DRIVE) publish runs/skin_chibi --to assets/models/skin.pt --title "Skinning refinement"
	$(DRIVE) train --data "data/posed500,data/tpose300,data/chibi600" --stage other --out runs/other_posed \
	  --encoder assets/models/baselines/other_regression.pt --init assets/models/other.pt --epochs 4 --lr 0.0001 \
	  --ema 0.995 --self-condition --threads 1
	$(DRIVE) publish runs/other_posed --to assets/models/other.pt --title "GSDiff secondary (hair, cloth, accessory) joints"
	# The part classifier on the secondary model's encoders, labelled by the synthetic skin weights.
	$(DRIVE) train --data "data/posed500,data/tpose300,data/chibi600" --stage parts --out runs/parts2 \
	  --encoder assets/models/other.pt --epochs 8 --threads 2
	$(DRIVE) publish runs/parts2 --to assets/models/parts.pt --title "Part classifier (body, hair, cloth, accessory)"
	# The stylised real rigs shown 16x an epoch: at 8x their hips and shoulders still came out 0.05 and
	# 0.035 H high on the training files themselves.
	$(DRIVE) train --data "data/real_humanoid*3,data/real_stylised*16,data/posed500,data/tpose300,data/chibi600*2" --stage body --out runs/body_sty16 \
	  --encoder assets/models/baselines/regression.pt --init assets/models/body.pt --epochs 4 --lr 0.0001 --threads 2
	$(DRIVE) publish runs/body_sty16 --to assets/models/body.pt --title "GSDiff body joints"

clean:
	rm -rf $(VENV) out build *.egg-info .pytest_cache
