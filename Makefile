# StyleVLA: `make demo` and `make test` work on a fresh machine (they create .venv first).
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEMO_DIR ?= data/demo

# Debian packages: Mesa's EGL/GL for headless rendering (moderngl on llvmpipe); Chromium and its
# driver for the browser tests of stylevla view (Playwright is pointed at /usr/bin/chromium).
DEBIAN_PKGS := libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri chromium chromium-driver

.PHONY: demo test bench lint format clean venv system-deps

venv: $(STAMP)

system-deps:
	@missing=$$(for p in $(DEBIAN_PKGS); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages: $$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

$(STAMP): pyproject.toml | system-deps
	@command -v $(PYTHON) >/dev/null || { echo "need $(PYTHON) on PATH"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[all,dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/stylevla build bundled synthetic:12:0 --out $(DEMO_DIR) --workers 2
	$(BIN)/stylevla stats $(DEMO_DIR)
	$(BIN)/stylevla render $(DEMO_DIR) --views bev,fpv --workers 2
	$(BIN)/stylevla export $(DEMO_DIR) --out $(DEMO_DIR)/export_bev --view bev
	$(BIN)/stylevla export $(DEMO_DIR) --out $(DEMO_DIR)/export_fpv --view fpv
	mkdir -p $(DEMO_DIR)/examples
	for v in bev fpv; do ls $(DEMO_DIR)/renders/$$v/*.png | awk 'NR % 300 == 1' | head -4 | \
	  while read f; do cp "$$f" $(DEMO_DIR)/examples/$$v-$$(basename "$$f"); done; done
	@echo "example frames: $(DEMO_DIR)/examples/"
	for m in ground-truth constant-velocity constant-acceleration ctra oracle rollout-style; do \
	  $(BIN)/stylevla eval $(DEMO_DIR)/export_bev --split test --model baseline:$$m --out $(DEMO_DIR)/runs/$$m || exit 1; done
	$(BIN)/stylevla train --config configs/train/tiny_bev.yaml export_dir=$(DEMO_DIR)/export_bev out_dir=$(DEMO_DIR)/train_tiny
	$(BIN)/stylevla eval $(DEMO_DIR)/export_bev --split test --max-tokens 160 --out $(DEMO_DIR)/runs/tiny-vlm \
	  --model hf:$(DEMO_DIR)/train_tiny/tiny_model:$(DEMO_DIR)/train_tiny/final
	$(BIN)/stylevla export $(DEMO_DIR) --out $(DEMO_DIR)/export_bev_heldout --view bev --held-out-commands
	$(BIN)/stylevla train --config configs/train/compact_bev.yaml export_dir=$(DEMO_DIR)/export_bev \
	  out_dir=$(DEMO_DIR)/train_compact epochs=30 batch_size=64
	$(BIN)/stylevla eval $(DEMO_DIR)/export_bev --split test --model compact:$(DEMO_DIR)/train_compact \
	  --out $(DEMO_DIR)/runs/compact
	$(BIN)/stylevla eval $(DEMO_DIR)/export_bev_heldout --split test --model compact:$(DEMO_DIR)/train_compact \
	  --out $(DEMO_DIR)/runs/compact-heldout-commands
	$(BIN)/stylevla eval $(DEMO_DIR)/export_fpv --split test --model compact:pretrained \
	  --out $(DEMO_DIR)/runs/compact-pretrained
	$(BIN)/stylevla report $(DEMO_DIR)/runs/ground-truth $(DEMO_DIR)/runs/constant-velocity \
	  $(DEMO_DIR)/runs/constant-acceleration $(DEMO_DIR)/runs/ctra $(DEMO_DIR)/runs/oracle \
	  $(DEMO_DIR)/runs/rollout-style $(DEMO_DIR)/runs/tiny-vlm \
	  $(DEMO_DIR)/runs/compact $(DEMO_DIR)/runs/compact-heldout-commands \
	  $(DEMO_DIR)/runs/compact-pretrained --out $(DEMO_DIR)/report
	@echo "look at the folders (then open http://127.0.0.1:8050/ in a browser; docs/view.md):"
	@echo "  $(BIN)/stylevla view $(DEMO_DIR) $(DEMO_DIR)/runs/ctra $(DEMO_DIR)/runs/oracle $(DEMO_DIR)/runs/compact $(DEMO_DIR)/runs/tiny-vlm"

test: $(STAMP)
	$(BIN)/pytest -q

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_planner.py
	$(BIN)/python benchmarks/bench_occlusion.py
	$(BIN)/python benchmarks/bench_build.py
	$(BIN)/python benchmarks/bench_bev.py
	$(BIN)/python benchmarks/bench_fpv.py
	$(BIN)/python benchmarks/bench_metrics.py
	$(BIN)/python benchmarks/bench_serve.py
	$(BIN)/python benchmarks/train_step.py
	$(BIN)/python benchmarks/bench_compact.py
	$(BIN)/python benchmarks/gpu_qlora.py

lint: $(STAMP)
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/ruff check src tests benchmarks

format: $(STAMP)
	$(BIN)/ruff format src tests benchmarks
	$(BIN)/ruff check --fix src tests benchmarks

clean:
	rm -rf $(VENV) data/demo .pytest_cache
