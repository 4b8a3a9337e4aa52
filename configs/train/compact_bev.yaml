# Compact StyleVLA on BEV frames: CNN + frozen MiniLM command embedding + prompt numbers,
# trained on the CPU with the hybrid loss (REG + PIKC, learned w_reg). See docs/compact.md.
model: compact
export_dir: null          # set on the command line: export_dir=PATH
view: bev
horizon: 3.0
out_dir: runs/compact_bev
variant: reg+pikc         # or reg (ablation)
image_size: 96
image_crop: null          # e.g. [0.175, 0.0, 0.825, 0.65]: the road ahead only (measured: no gain)
cruise_gate: true         # exact velocity keeping where the gate says so (docs/compact.md)
mirror_prob: 0.0          # left-right mirror augmentation (measured: no gain on Score)
style_heads: false        # one decoder head per style, the command picks the head (docs/compact.md)
style_targets: all        # style heads: each state trains every style's head (all) or its own (own)
style_other_share: 1.0    # style heads: share of the other styles' futures per step (0.1-0.25: more accurate)
lead_features: false      # the nearest agent in the corridor ahead as 6 more inputs (closed loop: no gain)
modes: 1                  # K answers, the most likely one given, trained winner-takes-all (closed loop: no gain)
brake_repeat: 1           # draw answers braking harder than brake_decel this often per epoch (closed loop: no gain)
route_features: false     # read the Route Ahead section (target speed, route): needs `export --route`
brake_decel: 2.0
clearance_weight: 0.0     # BEV: intrusion into the listed cars ahead moved on at constant velocity (docs/compact.md)
clearance_headway_s: 0.0  # with it: the headway behind those cars it also keeps free (the CV planner's --prediction-headway)
lr: 2.0e-3
w_lr: 1.0e-2
weight_decay: 1.0e-4
epochs: 20                # 1,900 steps on 500 scenarios (271 s here), 2,980 on 800 (398 s); 45 no better (docs/compact.md)
batch_size: 128
warmup_ratio: 0.03
seed: 0
logging_steps: 20
save_steps: 500
time_limit_min: 15        # the issue's budget on a 2-core CPU; final/ is written either way
report_to: auto
keep_cache: false         # keep out_dir/cache (decoded frames) after a finished run
