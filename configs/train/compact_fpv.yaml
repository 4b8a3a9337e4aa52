# Compact StyleVLA on FPV frames (no agent list in the prompt: vision only): CNN + frozen MiniLM command embedding + prompt numbers,
# trained on the CPU with the hybrid loss (REG + PIKC, learned w_reg). See docs/compact.md.
model: compact
export_dir: null          # set on the command line: export_dir=PATH
view: fpv
horizon: 3.0
out_dir: runs/compact_fpv
variant: reg+pikc         # or reg (ablation)
image_size: 96
style_heads: false        # one decoder head per style, the command picks the head (docs/compact.md)
style_targets: all        # style heads: each state trains every style's head (all) or its own (own)
style_other_share: 1.0    # style heads: share of the other styles' futures per step (0.1-0.25: more accurate)
modes: 1                  # K answers, the most likely one given, trained winner-takes-all (BEV closed loop: no gain)
route_features: false     # read the Route Ahead section (target speed, route): needs `export --route`
lr: 2.0e-3
w_lr: 1.0e-2
weight_decay: 1.0e-4
epochs: 20                # 1,900 steps on 500 scenarios (236 s here), 2,980 on 800 (349 s); docs/compact.md
batch_size: 128
warmup_ratio: 0.03
seed: 0
logging_steps: 20
save_steps: 500
time_limit_min: 15        # the issue's budget on a 2-core CPU; final/ is written either way
report_to: auto
keep_cache: false         # keep out_dir/cache (decoded frames) after a finished run
