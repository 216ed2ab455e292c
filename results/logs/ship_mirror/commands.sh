#!/bin/bash
# How the mirrored ST2-ORL checkpoints were shipped (learning_notes.md section 18) and every table of the
# shipped `st2orl` made again with them. One torch thread each; logs beside this file.
set -e
export OMP_NUM_THREADS=1
python scripts/ship.py runs/mirror/st2orl_tau07_mirror_complex_s2 st2orl   # validation 0.960 at update 25,000
python scripts/ship.py runs/mirror/st2orl_tau07_mirror_simple_s2 st2orl    # validation 0.990 at update 15,000
for S in complex simple; do
  st2orl sim2sim --ladder --episodes 500 --workers 2 --policy st2orl --scenario $S --json results/ladder_st2orl_$S.json
  st2orl deploy --policy st2orl --scenario $S --perception laser --episodes 500 --workers 2 --json results/rung7/st2orl_$S.json
done
for S in simple complex; do
  st2orl evaluate --policy st2orl --scenario $S --perception laser --episodes 500 --json results/laser2d/st2orl_$S.json
  st2orl evaluate --policy st2orl --scenario $S --episodes 500 --perception tracker --max-range 3.5 --miss-prob 0.1 --json results/lds_2d/st2orl_$S.json
  st2orl evaluate --policy st2orl --scenario $S --phase val --episodes 300 --json results/mixed/val/st2orl_${S}_shipped_val300.json
  for M in orca sfm; do
    st2orl evaluate --policy st2orl --scenario $S --human-model $M --episodes 500 --json results/human_models/st2orl_${S}_${M}.json
    st2orl evaluate --policy st2orl --scenario $S --human-model $M --robot-visible --episodes 500 --json results/human_models/st2orl_${S}_${M}_visible.json
  done
done
for K in 4 5 6 8 10 12; do st2orl evaluate --policy st2orl --scenario simple --humans 12 --phase val --episodes 500 --nearest $K --json results/nearest_k/st2orl_simple_h12_k$K.json; done
for K in 6 7 9 12 14 18; do st2orl evaluate --policy st2orl --scenario complex --humans 18 --phase val --episodes 500 --nearest $K --json results/nearest_k/st2orl_complex_h18_k$K.json; done
# crowd sizes: the script skips the cells a JSON has, so the st2orl cells were removed first
for f in crowd_sizes crowd_sizes_nearest crowd_sizes_val crowd_sizes_val_nearest; do
  python -c "import json;p='results/$f.json';d=json.load(open(p));[r.pop('st2orl',None) for r in d['results'].values()];json.dump(d,open(p,'w'),indent=2)"
done
python scripts/research/crowd_sizes.py --policies st2orl --json results/crowd_sizes.json
python scripts/research/crowd_sizes.py --nearest --policies st2orl --json results/crowd_sizes_nearest.json
for n in "" _nearest; do
  fl=""; [ -n "$n" ] && fl=--nearest
  python scripts/research/crowd_sizes.py --phase val --sizes 12 --scenarios simple --policies st2orl $fl --json results/crowd_sizes_val$n.json
  python scripts/research/crowd_sizes.py --phase val --sizes 18 --scenarios complex --policies st2orl $fl --json results/crowd_sizes_val$n.json
done
python scripts/research/crowd_sizes.py --figure docs/figures/crowd_sizes.png
python scripts/research/crowd_sizes.py --nearest --json results/crowd_sizes_nearest.json --figure docs/figures/crowd_sizes_nearest.png
python scripts/research/sensor_causes.py --rows laser --episodes 200 --policies st2orl   # merges into laser_causes.json
# these three write whole files: st2orl's rows were written to /tmp and spliced into the committed JSONs
python scripts/research/onnx_parity.py --episodes 500 --policies st2orl --json /tmp/onnx_st2orl.json
for S in simple complex; do
  python scripts/research/tracker_sweep.py --field confirm --values 1 2 3 --scenario $S --episodes 200 --policies st2orl --json /tmp/confirm_$S.json
  python scripts/research/tracker_sweep.py --field occluded_coast --values 0 4 8 16 --scenario $S --episodes 200 --policies st2orl --json /tmp/coast_$S.json
done
st2orl render --policy orca bc iql st2orl --scenario simple --case 42 --out docs/figures/simple_case42.png
st2orl render --policy orca bc iql st2orl --scenario complex --case 109 --out docs/figures/complex_case109.png
st2orl plot policy/checkpoints/st2orl_complex.log.jsonl --out docs/figures/curves_st2orl_complex.png
python scripts/report/report.py
